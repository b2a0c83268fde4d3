"""Frame timing for real cameras: device timestamps onto our Clock, and the vehicle pose at a frame's time.

    mapper = DeviceClockMapper()
    t = mapper.to_clock(device_t_s=frame_ms / 1e3, arrival_t=clock.now())
    poses = PoseHistory(); poses.add(tel.t, tel.p_world, tel.q_world_body)
    T_world_body = poses.at(t)      # interpolated; None outside the history

A frame's image is exposed before it arrives: its pose is the vehicle's at the device timestamp,
not at the moment we read it (at 1 m/s, 50 ms of transport is 5 cm of error in every view).
"""

from __future__ import annotations

import bisect
from collections import deque

import numpy as np
from numpy.typing import ArrayLike

from dronevla_cli.geometry import quat_normalize, transform_from_pose


class DeviceClockMapper:
    """Maps a device's timestamps onto our clock by the smallest seen (arrival - device) offset.

    Transport only ever delays a frame, so over a window of frames the smallest difference between
    its arrival on our clock and its device time is the offset with the least latency in it; the
    window (`window` frames) lets the estimate follow a slow drift between the two clocks.
    """

    def __init__(self, window: int = 300) -> None:
        self._offsets: deque[float] = deque(maxlen=window)

    def to_clock(self, device_t_s: float, arrival_t: float) -> float:
        """Our-clock time (s) of a frame stamped `device_t_s` by the device, read at `arrival_t`."""
        self._offsets.append(arrival_t - device_t_s)
        return device_t_s + min(self._offsets)

    @property
    def offset_s(self) -> float | None:
        """The current offset estimate (our clock minus device clock), or None before any frame."""
        return min(self._offsets) if self._offsets else None


def slerp(q0: ArrayLike, q1: ArrayLike, a: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (w, x, y, z), the short way round."""
    q0, q1 = quat_normalize(q0), quat_normalize(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly parallel: linear interpolation is exact enough and stable
        return quat_normalize(q0 + a * (q1 - q0))
    theta = np.arccos(dot)
    return (np.sin((1.0 - a) * theta) * q0 + np.sin(a * theta) * q1) / np.sin(theta)


class PoseHistory:
    """Recent vehicle poses (t, p_world, q_world_body), interpolated at a camera frame's time."""

    def __init__(self, max_age_s: float = 2.0, max_extrapolation_s: float = 0.05) -> None:
        self.max_age_s = max_age_s
        self.max_extrapolation_s = max_extrapolation_s
        self._t: list[float] = []
        self._p: list[np.ndarray] = []
        self._q: list[np.ndarray] = []

    def add(self, t: float, p_world: ArrayLike, q_world_body: ArrayLike) -> None:
        """Add a telemetry sample; samples must come in time order (an older one is ignored)."""
        if self._t and t <= self._t[-1]:
            return
        self._t.append(float(t))
        self._p.append(np.asarray(p_world, dtype=float).reshape(3))
        self._q.append(quat_normalize(q_world_body))
        while self._t and self._t[0] < t - self.max_age_s:
            del self._t[0], self._p[0], self._q[0]

    def at(self, t: float) -> np.ndarray | None:
        """T_world_body (4, 4) at time `t`; the newest pose up to `max_extrapolation_s` past it, else None."""
        if not self._t:
            return None
        if t >= self._t[-1]:
            return (
                transform_from_pose(self._p[-1], self._q[-1])
                if t - self._t[-1] <= self.max_extrapolation_s
                else None
            )
        if t < self._t[0]:
            return None
        i = bisect.bisect_right(self._t, t)
        t0, t1 = self._t[i - 1], self._t[i]
        a = (t - t0) / (t1 - t0)
        p = (1.0 - a) * self._p[i - 1] + a * self._p[i]
        return transform_from_pose(p, slerp(self._q[i - 1], self._q[i], a))
