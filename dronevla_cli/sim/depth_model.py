"""Where a stereo depth camera has no depth: the shadow beside near edges, and dark surfaces.

    holes = stereo_shadow(z_m, fx_px=216.0, baseline_m=0.05)      # (H, W) bool
    depth_m[holes | dark_holes(rgb, 20, 0.5, rng)] = 0.0

An active stereo camera (the RealSense D435) reports depth in its left imager's view. Background just
left of a nearer edge is hidden from the right imager, so it has no match and no depth: a band whose
width is the disparity step between the two surfaces, fx * baseline * (1/z_near - 1/z_far) pixels
(Intel's "Depth Post-Processing for Intel RealSense D400 Depth Cameras": the invalid band left of
objects). Near-black surfaces reflect too little of the projector's pattern for a match.
"""

from __future__ import annotations

import numpy as np

MAX_SHADOW_PX = 24  # wider bands need a nearer edge than the camera's 0.1 m minimum range at this size


def stereo_shadow(z_m: np.ndarray, fx_px: float, baseline_m: float,
                  max_px: int = MAX_SHADOW_PX) -> np.ndarray:  # fmt: skip
    """(H, W) bool: pixels a right imager `baseline_m` to the right cannot see (no depth there).

    Pixel (v, u) at disparity d(u) = fx * B / z is hidden when some pixel k columns to its right is
    nearer by at least k pixels of disparity: max_k (d(u+k) - k) >= d(u), a sliding maximum of
    d(v) - v over the next `max_px` columns. `z_m` <= 0 is no reading (treated as far).

    The same pixels as testing each k in float32 (`stereo_shadow_reference`): pixels within a small
    tolerance of the threshold, where float32 rounding decides, are tested that way."""
    zt = np.ascontiguousarray(z_m.T)  # columns as rows: the shifts below slice contiguous memory
    with np.errstate(divide="ignore"):
        dt = np.float32(fx_px * baseline_m) / zt
    dt[~(zt > 0.0)] = 0.0
    w = dt.shape[0]
    k_max = min(max_px, w - 1)
    hidden_t = np.zeros(dt.shape, dtype=bool)
    if k_max < 1:
        return hidden_t.T
    cols = np.arange(w, dtype=np.float32)[:, None]
    margin = _window_max((dt - cols)[1:], k_max) + cols[:-1] - dt[:-1]  # ~ max_k (d(u+k) - d(u) - k)
    tol = np.float32(1e-3)  # far above float32's error on these sums (disparities < 200, columns < 4096)
    hidden_t[:-1] = margin >= tol
    near = np.abs(margin) < tol
    if near.any():
        us, vs = np.nonzero(near)
        k = np.arange(1, k_max + 1)
        right = us[:, None] + k  # (n, k_max) the columns to the right of each such pixel
        ok = right < w
        step = dt[np.minimum(right, w - 1), vs[:, None]] - dt[us, vs][:, None]  # float32, as defined
        hidden_t[us, vs] = (ok & (step >= k)).any(axis=1)
    return hidden_t.T


def _window_max(x: np.ndarray, k: int) -> np.ndarray:
    """out[i] = max(x[i : i + k]) along axis 0 (rows past the end count as -inf), by doubling windows."""
    n = x.shape[0]
    c = np.full((n + k, x.shape[1]), -np.inf, dtype=np.float32)
    c[:n] = x
    width = 1
    while 2 * width <= k:
        c = np.maximum(c[:-width], c[width:])
        width *= 2
    if width < k:
        c = np.maximum(c[: width - k], c[k - width :])
    return c[:n]


def stereo_shadow_reference(z_m: np.ndarray, fx_px: float, baseline_m: float,
                            max_px: int = MAX_SHADOW_PX) -> np.ndarray:  # fmt: skip
    """`stereo_shadow` written as its definition, one shift k at a time (the tests compare the two)."""
    with np.errstate(divide="ignore"):
        d = np.where(z_m > 0.0, (fx_px * baseline_m) / np.where(z_m > 0.0, z_m, 1.0), 0.0).astype(np.float32)
    hidden = np.zeros(d.shape, dtype=bool)
    w = d.shape[1]
    for k in range(1, min(max_px, w - 1) + 1):
        hidden[:, : w - k] |= d[:, k:] - d[:, : w - k] >= k
    return hidden


def dark_holes(rgb: np.ndarray, level: float, rate: float, rng: np.random.Generator) -> np.ndarray:
    """(H, W) bool: pixels darker than `level` (grey 0-255) that lose their depth, each with chance `rate`."""
    grey = rgb.astype(np.float32) @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    dark = grey < level
    if not dark.any():
        return dark
    return dark & (rng.random(dark.shape, dtype=np.float32) < rate)
