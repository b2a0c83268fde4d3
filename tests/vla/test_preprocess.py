"""The camera-to-model transforms: the student's view is the exact block mean of the model image."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.vla.preprocess import block_mean


@pytest.mark.parametrize("k", [2, 4])
def test_block_mean_is_exact(k):
    rng = np.random.default_rng(k)
    for image in (rng.integers(0, 256, (224, 224, 3), dtype=np.uint8), np.full((224, 224, 3), 255, np.uint8),
                  rng.integers(250, 256, (224, 224, 3), dtype=np.uint8)):  # fmt: skip
        ref = image.reshape(224 // k, k, 224 // k, k, 3).astype(np.float64).mean(axis=(1, 3))
        view = block_mean(image, k)
        assert view.dtype == np.float32 and view.shape == (224 // k, 224 // k, 3)
        np.testing.assert_array_equal(view, ref)  # bit for bit: no rounding to uint8, no float drift


def test_block_mean_writes_into_the_buffer_it_is_given():
    image = np.random.default_rng(0).integers(0, 256, (224, 224, 3), dtype=np.uint8)
    out = np.zeros((1, 112, 112, 3), np.float32)
    assert block_mean(image, 2, out=out[0]) is not None
    np.testing.assert_array_equal(out[0], block_mean(image, 2))


def test_block_mean_refuses_what_it_cannot_do_exactly():
    image = np.zeros((224, 224, 3), np.uint8)
    with pytest.raises(ValueError, match="power of two"):
        block_mean(image, 3)
    with pytest.raises(ValueError, match="uint8"):
        block_mean(image.astype(np.float32), 2)
