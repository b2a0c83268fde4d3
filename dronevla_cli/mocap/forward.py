"""Mocap poses to the autopilot's EKF as external navigation: MAVLink ODOMETRY at a steady rate.

    fwd = OdometryForwarder(send=conn.mav, room=RoomTransform(), rate_hz=50)
    fwd.offer(t_capture_s, p_room, q_room_body)     # each new pose from the mocap (its capture time)
    fwd.service(now_s)                              # often: sends when one is due and the pose is fresh

What goes out, per ArduPilot's "Non-GPS Position Estimation" (ODOMETRY is the preferred message) and
PX4's external-vision input: frame_id MAV_FRAME_LOCAL_FRD (the world, north-east-down here), child
MAV_FRAME_BODY_FRD, position NED, attitude of body FRD in NED, velocity in body FRD (ArduPilot rotates it
by the attitude), pose and velocity covariance (variances on the diagonal of the upper triangle), and a
reset counter that goes up when the stream comes back after a gap, so the EKF resets to the new position
instead of fusing a jump. The timestamp is the pose's capture time (µs): the autopilot corrects the clock
offset and the fixed latency (VISO_DELAY_MS / EKF2_EV_DELAY) itself. A pose older than `stale_after_s`
is never sent: a stalled mocap must look like silence to the EKF, not like a drone that stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dronevla_cli.geometry import quat_conjugate, quat_rotate
from dronevla_cli.mocap.frames import RoomTransform, pose_to_ned_frd

# Upper-triangle indices of the diagonal of a 6x6 covariance (x, y, z, roll, pitch, yaw).
_DIAG = (0, 6, 11, 15, 18, 20)
VEL_FILTER_TAU_S = 0.02  # finite-difference velocity, low-passed (mocap gives no velocity)


@dataclass
class ForwardStats:
    sent: int = 0
    resets: int = 0
    last_sent_s: float | None = None
    last_pose_s: float | None = None


class OdometryForwarder:
    """Turns time-stamped room-frame poses into ODOMETRY messages on `mav` (a pymavlink MAVLink object)."""

    def __init__(self, mav, room: RoomTransform | None = None, rate_hz: float = 50.0,
                 pos_std_m: float = 0.002, ang_std_rad: float = 0.01, vel_std_m_s: float = 0.05,
                 stale_after_s: float = 0.2):  # fmt: skip
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.mav = mav
        self.room = room or RoomTransform()
        self.period_s = 1.0 / rate_hz
        self.stale_after_s = float(stale_after_s)
        self.pose_cov = [0.0] * 21
        self.vel_cov = [0.0] * 21
        for i, var in zip(_DIAG, (pos_std_m**2,) * 3 + (ang_std_rad**2,) * 3, strict=True):
            self.pose_cov[i] = var
        for i in _DIAG:
            self.vel_cov[i] = vel_std_m_s**2
        self.stats = ForwardStats()
        self._pose: tuple[float, np.ndarray, np.ndarray] | None = None  # t, p_world, q_world_body
        self._v_world = np.zeros(3)
        self._next_send_s: float | None = None

    def offer(self, t_s: float, p_room, q_room_body) -> None:
        """A new pose from the mocap, taken at `t_s` (the source's clock, seconds)."""
        p_world, q_world = self.room.to_world(p_room, q_room_body)
        last = self._pose
        if last is not None and t_s <= last[0]:
            return  # an old or repeated frame
        if last is None or t_s - last[0] > self.stale_after_s:
            if last is not None:  # back after a gap: a new segment for the EKF
                self.stats.resets += 1
            self._v_world = np.zeros(3)
        else:
            dt = t_s - last[0]
            alpha = dt / (dt + VEL_FILTER_TAU_S)
            self._v_world = (1 - alpha) * self._v_world + alpha * (p_world - last[1]) / dt
        self._pose = (float(t_s), p_world, q_world)
        self.stats.last_pose_s = float(t_s)

    def fresh(self, now_s: float) -> bool:
        return self._pose is not None and now_s - self._pose[0] <= self.stale_after_s

    def service(self, now_s: float) -> bool:
        """Send one ODOMETRY if one is due and the newest pose is fresh; True if it sent."""
        if self._next_send_s is not None and now_s < self._next_send_s:
            return False
        if not self.fresh(now_s):
            return False
        # Steady rate: the next slot one period on, never a burst to catch up after a pause.
        slot = self._next_send_s if self._next_send_s is not None else now_s
        self._next_send_s = max(slot + self.period_s, now_s)
        self.mav.send(self.message())
        self.stats.sent += 1
        self.stats.last_sent_s = now_s
        return True

    def message(self):
        """The ODOMETRY for the newest pose (frames converted here, at the MAVLink boundary only)."""
        t_s, p_world, q_world = self._pose
        p_ned, q_ned_frd = pose_to_ned_frd(p_world, q_world)
        v_frd = quat_rotate(quat_conjugate(q_ned_frd), np.array([self._v_world[1], self._v_world[0],
                                                                  -self._v_world[2]]))  # fmt: skip
        return mavlink.MAVLink_odometry_message(
            int(t_s * 1e6), mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_BODY_FRD,
            *(float(x) for x in p_ned), [float(x) for x in q_ned_frd], *(float(x) for x in v_frd),
            math.nan, math.nan, math.nan, self.pose_cov, self.vel_cov, self.stats.resets % 256,
            mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100,
        )  # fmt: skip
