"""The OpenVINO bfloat16 grasp frame: decides as float32 on real approach frames, is tied to its
checkpoint, runs any batch, and is what `auto` picks on a CPU with bfloat16 units."""

import numpy as np
import pytest

from dronevla_cli.vla.int8 import Int8ModelError
from tests.vla.approach_cases import APPROACH_CASES

CASES = APPROACH_CASES


@pytest.fixture(scope="module")
def ov_policy():
    from dronevla_cli.vla.policy import TinyVLAGraspPolicy

    return TinyVLAGraspPolicy(runtime="openvino-bf16")


def test_openvino_bf16_decides_as_float32_on_approach_frames(approach_scene, shipped_policy, ov_policy):
    from dronevla_cli.vla.runtime import bf16_units

    # What the CPU plugin runs: bfloat16 where the CPU has the units, else float32 (AVX2 only).
    assert ov_policy._frame.precision == ("bf16" if bf16_units() else "f32")
    for target, along, prompt, expected in CASES:
        frame, _ = approach_scene.frame_at(target, along)
        a, b = shipped_policy.act(frame, prompt), ov_policy.act(frame, prompt)
        assert b.command == a.command == expected, (target, along, prompt)
        assert abs(a.details["vla_p_close"] - b.details["vla_p_close"]) < 0.02


def test_any_batch_gives_the_logits_of_one_frame_at_a_time(ov_policy, shipped_policy):
    import torch

    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (3, 224, 224, 3), dtype=np.uint8)  # the graph takes camera pixels
    latent = rng.standard_normal((3, 256)).astype(np.float32)
    batch = ov_policy._frame(images, latent)
    single = np.concatenate([ov_policy._frame(images[i : i + 1], latent[i : i + 1]) for i in range(3)])
    model = shipped_policy.model
    x = torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0)
    with torch.inference_mode():
        ref = model.head(model.vision(x), torch.from_numpy(latent)).numpy()
    assert batch.shape == (3, 2)
    np.testing.assert_allclose(batch, single, atol=1e-3)
    # bfloat16 keeps 8 bits of mantissa: logits of a few units differ from float32 by ~0.01 (measured 0.008).
    assert np.abs(batch - ref).max() < 0.05
    # The flight path (latent bound once, image shared) gives the batch's P(close), prompt after prompt.
    for i in (0, 1, 1, 2, 0):
        p = ov_policy._frame.p_close(images[i], latent[i])
        assert abs(p - 1.0 / (1.0 + np.exp(batch[i, 0] - batch[i, 1]))) < 1e-3
    # The request keeps no hold on the caller's image: a batch-1 call after p_close must not write
    # into it (a tensor sharing its memory did: the next call copied its own frame there).
    mine = images[2].copy()
    ov_policy._frame.p_close(mine, latent[2])
    before = mine.copy()
    ov_policy._frame(images[:1], latent[:1])
    np.testing.assert_array_equal(mine, before)


def test_fast_frame_module_is_the_frame_function_in_float32(shipped_policy, monkeypatch):
    """The exported rewrite (uint8 input, batch-first attention, class token only in the last layer)
    computes what the checkpoint's vision + head compute: equal within float32 rounding."""
    import torch

    from dronevla_cli.vla.int8 import frame_module
    from dronevla_cli.vla.openvino_frame import fast_frame_module

    model = shipped_policy.model
    rng = np.random.default_rng(3)
    images = rng.integers(0, 256, (2, 224, 224, 3), dtype=np.uint8)
    latent = torch.randn(2, 256, generator=torch.Generator().manual_seed(0))
    x = torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0)
    with torch.inference_mode():
        ref = frame_module(model)(x, latent)
        fast = fast_frame_module(model)(torch.from_numpy(images), latent)
    assert float((fast - ref).abs().max()) < 1e-4  # measured 5e-7
    from dronevla_cli.vla import openvino_frame

    # A fault the comparison must catch: attention without its 1 / sqrt(d_head) scale.
    monkeypatch.setattr(openvino_frame.math, "sqrt", lambda d: 1.0)
    with torch.inference_mode():
        broken = fast_frame_module(model)(torch.from_numpy(images), latent)
    assert float((broken - ref).abs().max()) > 1e-2


def test_auto_picks_openvino_with_bfloat16_units_and_not_for_another_checkpoint(
    tmp_path, shipped_policy, monkeypatch
):
    from dronevla_cli.vla import runtime as rt
    from dronevla_cli.vla.checkpoint import save_checkpoint
    from dronevla_cli.vla.openvino_frame import SHIPPED_FLOAT_FRAME, check_float_frame

    monkeypatch.setattr(rt, "cpu_flags", lambda: {"avx512f", "amx_bf16", "amx_tile"})
    runtime, why = rt.resolve_runtime("auto")
    assert runtime == "openvino-bf16" and "amx_bf16" in why
    monkeypatch.setattr(rt, "cpu_flags", lambda: {"avx512f", "avx512_bf16"})  # AVX-512 BF16 alone counts
    assert rt.resolve_runtime("auto")[0] == "openvino-bf16"
    other = save_checkpoint(shipped_policy.model, tmp_path / "other.safetensors")
    runtime, why = rt.resolve_runtime("auto", other)
    assert runtime == "torch" and "was not quantised from" in why  # neither frame model is of `other`
    with pytest.raises(Int8ModelError, match="was not made from .*build_float_frame"):
        check_float_frame(SHIPPED_FLOAT_FRAME, other)
    with pytest.raises(Int8ModelError, match="no float32 frame graph"):
        check_float_frame(tmp_path / "missing.onnx", other)


def test_build_float_frame_stamps_the_checkpoint(tmp_path, shipped_policy):
    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT
    from dronevla_cli.vla.int8 import checkpoint_digest
    from dronevla_cli.vla.openvino_frame import build_float_frame, check_float_frame

    digest = checkpoint_digest(SHIPPED_CHECKPOINT)
    path = build_float_frame(shipped_policy.model, tmp_path / "frame.onnx", digest)
    assert check_float_frame(path, SHIPPED_CHECKPOINT) == path
