"""Image-based visual servoing (paper, "Visual Servoing Control"): fine alignment on 2D features.

The error is e = s - s* on point features (e.g. box corners, or shoulders and hips). The classic
point interaction matrix L (Chaumette & Hutchinson 2006) maps the camera twist (v_c, w_c), in the
camera frame, to feature velocities in normalised image coordinates.

Controlled degrees of freedom: a multirotor cannot roll or pitch its camera at will (tilting is how
it accelerates), so only four are used: the world-frame translation velocity v_world (3) and the yaw
rate about world +z. The camera twist they produce is v_c = R_cam_world v_world and
w_c = R_cam_world [0, 0, yaw_rate], so L is reduced to the 2N x 4 matrix
J = [L_v R_cam_world | L_w R_cam_world e_z] and the command is u = -gain J^+ e. The yaw axis is
taken through the camera centre; the real one through the body centre adds a small sideways motion
of the camera (offset x yaw rate) that the loop corrects as an ordinary error.

    >>> # v_world, yaw_rate = ibvs_velocity(s_px, s_star_px, depths_m, frame.intrinsics, frame.T_world_cam)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dronevla_cli.types import CameraIntrinsics


def ibvs_error_px(s_px: ArrayLike, s_star_px: ArrayLike) -> np.ndarray:
    """Feature error e = s - s* in pixels, (N, 2)."""
    return np.asarray(s_px, dtype=float).reshape(-1, 2) - np.asarray(s_star_px, dtype=float).reshape(-1, 2)


def normalized_coords(s_px: ArrayLike, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Pixel features (N, 2) in normalised image coordinates ((u - cx) / fx, (v - cy) / fy)."""
    s = np.asarray(s_px, dtype=float).reshape(-1, 2)
    return np.stack([(s[:, 0] - intrinsics.cx) / intrinsics.fx, (s[:, 1] - intrinsics.cy) / intrinsics.fy], 1)


def interaction_matrix(xy: np.ndarray, depths_m: ArrayLike) -> np.ndarray:
    """Stacked point interaction matrix (2N, 6) for normalised features (N, 2) at depths Z (N,).

    Rows map the camera twist (vx, vy, vz, wx, wy, wz), camera frame, to (x_dot, y_dot).
    """
    x, y = xy[:, 0], xy[:, 1]
    inv_z = 1.0 / np.asarray(depths_m, dtype=float).reshape(-1)
    zero = np.zeros_like(x)
    row_x = np.stack([-inv_z, zero, x * inv_z, x * y, -(1.0 + x * x), y], axis=1)
    row_y = np.stack([zero, -inv_z, y * inv_z, 1.0 + y * y, -x * y, -x], axis=1)
    return np.stack([row_x, row_y], axis=1).reshape(-1, 6)


def ibvs_velocity(
    s_px: ArrayLike,
    s_star_px: ArrayLike,
    depths_m: ArrayLike,
    intrinsics: CameraIntrinsics,
    T_world_cam: np.ndarray,  # noqa: N803 - transform naming convention
    gain: float = 0.5,
    max_speed_m_s: float = 0.3,
    use_yaw: bool = True,
    max_yaw_rate: float = 0.5,
) -> tuple[np.ndarray, float]:
    """(v_world (3,) m/s, yaw_rate rad/s) that drive features s (N, 2) px towards s* (N, 2) px.

    `depths_m` are the current optical-axis depths of the features (from the depth image). With
    `use_yaw=False` only translation is commanded and the yaw rate is 0. The command is scaled down
    as a whole when the speed or yaw rate would exceed its limit, so the features still move
    straight towards s* (the linearised error keeps decaying, only more slowly).
    """
    s = np.asarray(s_px, dtype=float).reshape(-1, 2)
    z = np.asarray(depths_m, dtype=float).reshape(-1)
    if len(z) != len(s) or not np.all(np.isfinite(z) & (z > 0.0)):
        raise ValueError(f"ibvs_velocity needs one positive finite depth per feature, got {z.tolist()}")
    xy = normalized_coords(s, intrinsics)
    e = (xy - normalized_coords(s_star_px, intrinsics)).reshape(-1)
    L = interaction_matrix(xy, z)  # noqa: N806
    R_cam_world = np.asarray(T_world_cam, dtype=float)[:3, :3].T  # noqa: N806
    columns = [L[:, :3] @ R_cam_world]
    if use_yaw:
        columns.append((L[:, 3:] @ R_cam_world[:, 2]).reshape(-1, 1))
    J = np.hstack(columns)  # noqa: N806
    u = -gain * (np.linalg.pinv(J) @ e)
    v_world, yaw_rate = u[:3], (float(u[3]) if use_yaw else 0.0)
    speed = float(np.linalg.norm(v_world))
    scale = 1.0
    if speed > max_speed_m_s:
        scale = max_speed_m_s / speed
    if abs(yaw_rate) * scale > max_yaw_rate:
        scale = max_yaw_rate / abs(yaw_rate)
    return v_world * scale, yaw_rate * scale
