"""The one image transform between the camera and TinyVLA, shared by dataset generation and inference.

    img = to_model_image(frame.rgb)     # (224, 224, 3) uint8: centre square crop, then area resize
    view = block_mean(img, 2)           # (112, 112, 3) float32: the student's view, exact 2 x 2 means

A 320 x 240 frame loses 40 columns each side (the gripper and the target stay in the middle), then
shrinks to 224 x 224. Dataset frames are stored after this step, so training and flight see the same
pixels.
"""

from __future__ import annotations

import cv2
import numpy as np


def to_model_image(rgb: np.ndarray, size: int = 224) -> np.ndarray:
    """Centre square crop of an (H, W, 3) uint8 image, resized to (size, size, 3) uint8."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) RGB image, got shape {rgb.shape}")
    h, w = rgb.shape[:2]
    s = min(h, w)
    y0, x0 = (h - s) // 2, (w - s) // 2
    crop = np.ascontiguousarray(rgb[y0 : y0 + s, x0 : x0 + s])
    if s == size:
        return crop
    interp = cv2.INTER_AREA if s > size else cv2.INTER_LINEAR
    return cv2.resize(crop, (size, size), interpolation=interp)


def block_mean(image: np.ndarray, k: int, out: np.ndarray | None = None) -> np.ndarray:
    """The means of the k x k pixel blocks of an (H, W, 3) uint8 image: (H / k, W / k, 3) float32 in
    pixel units (0..255), written to `out` if given (e.g. an inference request's own input tensor).

    Exact (k a power of two up to 16: every mean is a multiple of 1 / k^2, which float32 holds): the
    pixels times k^2 as uint16 make OpenCV's integer area resize return each block's sum without
    rounding. About 60 us for 224 -> 112 on one core, where a float resize took 110 us and the same
    pooling inside the student's graph (a planar to blocked reorder and an average pool) 300 us.
    """
    h, w = image.shape[:2]
    if image.dtype != np.uint8 or k not in (1, 2, 4, 8, 16) or h % k or w % k:
        raise ValueError(f"expected a uint8 image whose sides divide by k (a power of two <= 16), got "
                         f"{image.dtype} {image.shape}, k={k}")  # fmt: skip
    scaled = np.left_shift(image, 2 * (k.bit_length() - 1), dtype=np.uint16)  # pixel * k^2 <= 65280
    sums = cv2.resize(scaled, (w // k, h // k), interpolation=cv2.INTER_AREA)
    if out is None:
        out = np.empty(sums.shape, np.float32)
    return np.multiply(sums, np.float32(1.0 / (k * k)), out=out)
