"""Turn a planned polyline into a stream of position setpoints with velocity feed-forward.

Each segment is flown with a trapezoidal speed profile that starts and ends at rest, so the
carrot never asks the drone to turn a corner at speed: tracking error stays small at the cost of a
short pause at each (rare, after smoothing) corner.
"""

from __future__ import annotations

import math

import numpy as np

from dronevla_cli.types import Path, Setpoint


def _trapezoid(length_m: float, v_max: float, a_max: float, t: float) -> tuple[float, float]:
    """Distance and speed at time t along a rest-to-rest trapezoidal profile over `length_m`."""
    t_acc = v_max / a_max
    d_acc = 0.5 * a_max * t_acc**2
    if 2 * d_acc > length_m:  # triangular profile
        t_acc = math.sqrt(length_m / a_max)
        v_max = a_max * t_acc
        d_acc = 0.5 * length_m
    t_cruise = (length_m - 2 * d_acc) / v_max
    if t <= 0:
        return 0.0, 0.0
    if t < t_acc:
        return 0.5 * a_max * t**2, a_max * t
    if t < t_acc + t_cruise:
        return d_acc + v_max * (t - t_acc), v_max
    td = t - t_acc - t_cruise
    if td < t_acc:
        return d_acc + v_max * t_cruise + v_max * td - 0.5 * a_max * td**2, v_max - a_max * td
    return length_m, 0.0


def _profile_duration(length_m: float, v_max: float, a_max: float) -> float:
    t_acc = v_max / a_max
    if a_max * t_acc**2 > length_m:
        return 2 * math.sqrt(length_m / a_max)
    return 2 * t_acc + (length_m - a_max * t_acc**2) / v_max


class PathFollower:
    """Setpoints along `path` from `t0`: position, feed-forward velocity, heading along the segment."""

    def __init__(
        self,
        path: Path,
        t0: float,
        speed_m_s: float,
        accel_m_s2: float = 0.6,
        final_yaw_rad: float | None = None,
    ):
        self.path = path
        self.t0 = t0
        self.speed = speed_m_s
        self.accel = accel_m_s2
        pts = np.asarray(path.waypoints, dtype=float)
        self._segments = [(pts[i], pts[i + 1]) for i in range(len(pts) - 1)
                          if np.linalg.norm(pts[i + 1] - pts[i]) > 1e-6]  # fmt: skip
        self._durations = [_profile_duration(float(np.linalg.norm(b - a)), speed_m_s, accel_m_s2)
                           for a, b in self._segments]  # fmt: skip
        self.duration_s = float(sum(self._durations))
        self.final_yaw = final_yaw_rad
        self._end = pts[-1]

    def heading_of_segment(self, index: int) -> float:
        a, b = self._segments[index]
        return math.atan2(b[1] - a[1], b[0] - a[0])

    def setpoint(self, t: float) -> Setpoint:
        """The carrot at time t (holds the final point once the path is done)."""
        dt = t - self.t0
        for i, ((a, b), dur) in enumerate(zip(self._segments, self._durations, strict=True)):
            if dt <= dur:
                seg = b - a
                length = float(np.linalg.norm(seg))
                d, v = _trapezoid(length, self.speed, self.accel, dt)
                u = seg / length
                return Setpoint(p_world=a + u * d, yaw_rad=self.heading_of_segment(i), v_world=u * v)
            dt -= dur
        yaw = self.final_yaw
        if yaw is None:
            yaw = self.heading_of_segment(len(self._segments) - 1) if self._segments else 0.0
        return Setpoint(p_world=self._end.copy(), yaw_rad=yaw)

    def finished(self, t: float) -> bool:
        return t - self.t0 >= self.duration_s
