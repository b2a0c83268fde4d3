"""The one image transform between the camera and TinyVLA, shared by dataset generation and inference.

    img = to_model_image(frame.rgb)     # (224, 224, 3) uint8: centre square crop, then area resize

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
