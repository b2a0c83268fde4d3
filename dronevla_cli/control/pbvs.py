"""Position-based visual servoing (paper, "Visual Servoing Control"): coarse approach from 3D estimates.

The target comes from the perception pipeline's world-frame estimates (object or handover pose);
the law is a saturated proportional one on position and heading, in the world frame.

    >>> import numpy as np
    >>> v, r = pbvs_velocity(np.zeros(3), 0.0, np.array([2.0, 0.0, 0.0]), 0.0)
    >>> v.tolist(), r
    ([0.5, 0.0, 0.0], 0.0)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dronevla_cli.geometry import wrap_angle


def saturate_norm(v: np.ndarray, max_norm: float) -> np.ndarray:
    """Scale `v` down to `max_norm` if it is longer, keeping its direction."""
    n = float(np.linalg.norm(v))
    return v * (max_norm / n) if n > max_norm else v


def pbvs_velocity(
    p_world: ArrayLike,
    yaw: float,
    p_target: ArrayLike,
    yaw_target: float,
    gain: float = 1.0,
    yaw_gain: float = 1.5,
    max_speed_m_s: float = 0.5,
    max_yaw_rate: float = 0.8,
) -> tuple[np.ndarray, float]:
    """(v_world (3,) m/s, yaw_rate rad/s) driving the vehicle to the target position and heading.

    v = gain * (p_target - p), scaled down as a whole to `max_speed_m_s` so the vehicle still
    flies straight at the target when saturated (clipping per axis would bend the path); the yaw
    error is taken the short way round and the rate clipped to `max_yaw_rate`.
    """
    err = np.asarray(p_target, dtype=float) - np.asarray(p_world, dtype=float)
    v_world = saturate_norm(gain * err, max_speed_m_s)
    yaw_err = float(wrap_angle(yaw_target - yaw))
    yaw_rate = max(-max_yaw_rate, min(max_yaw_rate, yaw_gain * yaw_err))
    return v_world, float(yaw_rate)
