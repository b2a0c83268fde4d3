"""Lens distortion as librealsense models it: Brown-Conrady and its variants, projection and deprojection.

    >>> from dronevla_cli.types import CameraIntrinsics
    >>> K = CameraIntrinsics(640, 480, 600.0, 600.0, 320.0, 240.0, "brown_conrady", (0.1, 0.0, 0.0, 0.0, 0.0))
    >>> p = deproject_pixel(project_point([0.3, -0.2, 2.0], K), 2.0, K)
    >>> [round(float(c), 6) for c in p]
    [0.3, -0.2, 2.0]

The formulas follow librealsense's `rs2_project_point_to_pixel` / `rs2_deproject_pixel_to_point`
(include/librealsense2/rsutil.h): coefficients (k1, k2, p1, p2, k3); deprojection undoes a
distortion by the same 10 fixed-point iterations, so our numbers match the SDK's for the same
intrinsics. A D4xx colour stream reports "brown_conrady" (or "inverse_brown_conrady" on older
firmware), its depth stream "brown_conrady" with zero coefficients.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dronevla_cli.types import CameraIntrinsics

MODELS = ("none", "brown_conrady", "inverse_brown_conrady", "modified_brown_conrady")
_ITERATIONS = 10  # librealsense: "10 iterations determined empirically"


class DistortionError(ValueError):
    """A lens model we cannot (or librealsense would not) apply in this direction."""


def _check(intrinsics: CameraIntrinsics) -> str:
    model = intrinsics.distortion
    if model not in MODELS:
        raise DistortionError(f"unknown distortion model {model!r}; known: {', '.join(MODELS)}")
    return model


def deproject_pixel(uv: ArrayLike, depth_m: ArrayLike, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Camera-frame point(s) (..., 3) of pixel(s) `uv` (..., 2) at optical-axis depth `depth_m`.

    Same semantics as `rs2_deproject_pixel_to_point`; a "modified_brown_conrady" image is
    forward-distorted and cannot be deprojected (librealsense asserts the same).
    """
    model = _check(intrinsics)
    uv = np.asarray(uv, dtype=float)
    x0 = (uv[..., 0] - intrinsics.cx) / intrinsics.fx
    y0 = (uv[..., 1] - intrinsics.cy) / intrinsics.fy
    k1, k2, p1, p2, k3 = (float(c) for c in intrinsics.coeffs)
    x, y = x0, y0
    if model == "modified_brown_conrady":
        raise DistortionError("a modified_brown_conrady image is forward-distorted and cannot be deprojected")
    if model in ("brown_conrady", "inverse_brown_conrady"):
        for _ in range(_ITERATIONS):
            r2 = x * x + y * y
            icdist = 1.0 / (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2)
            # The inverse model evaluates the tangential term at the radially re-distorted point.
            xq, yq = (x / icdist, y / icdist) if model == "inverse_brown_conrady" else (x, y)
            dx = 2.0 * p1 * xq * yq + p2 * (r2 + 2.0 * xq * xq)
            dy = 2.0 * p2 * xq * yq + p1 * (r2 + 2.0 * yq * yq)
            x = (x0 - dx) * icdist
            y = (y0 - dy) * icdist
    z = np.asarray(depth_m, dtype=float)
    x, y, z = np.broadcast_arrays(x * z, y * z, z)
    return np.stack([x, y, z], axis=-1)


def project_point(p_cam: ArrayLike, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Pixel(s) (..., 2) of camera-frame point(s) (..., 3), as `rs2_project_point_to_pixel`.

    Points at or behind the camera give NaN.
    """
    model = _check(intrinsics)
    p = np.asarray(p_cam, dtype=float)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        z_safe = np.where(z > 0.0, z, np.nan)
        x, y = p[..., 0] / z_safe, p[..., 1] / z_safe
    k1, k2, p1, p2, k3 = (float(c) for c in intrinsics.coeffs)
    r2 = x * x + y * y
    f = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
    if model in ("modified_brown_conrady", "inverse_brown_conrady"):
        # Tangential distortion applied to the radially distorted point.
        x, y = x * f, y * f
        x, y = x + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x), y + 2.0 * p2 * x * y + p1 * (r2 + 2.0 * y * y)
    elif model == "brown_conrady":
        x, y = (
            x * f + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * f + 2.0 * p2 * x * y + p1 * (r2 + 2.0 * y * y),
        )
    return np.stack([x * intrinsics.fx + intrinsics.cx, y * intrinsics.fy + intrinsics.cy], axis=-1)
