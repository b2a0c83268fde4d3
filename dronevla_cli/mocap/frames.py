"""The mocap room's frame mapped to the mission's world frame (both z up), and the MAVLink boundary's NED/FRD.

    room = RoomTransform(yaw_rad=0.5, t_world_room=(1.0, -2.0, 0.0))
    p_world, q_world_body = room.to_world(p_room, q_room_body)

Everything inside the project is ENU world / FLU body; only `pose_to_ned_frd` turns a pose into what the
autopilot's ODOMETRY wants (position NED, attitude of body FRD in NED).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dronevla_cli.geometry import (
    enu_to_ned,
    quat_enu_flu_to_ned_frd,
    quat_from_yaw,
    quat_multiply,
    quat_rotate,
)


@dataclass(frozen=True)
class RoomTransform:
    """world <- room: a yaw about z and a translation (a mocap room's z is up; calibrate the rest away)."""

    yaw_rad: float = 0.0
    t_world_room: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def to_world(self, p_room, q_room_body) -> tuple[np.ndarray, np.ndarray]:
        q = quat_from_yaw(self.yaw_rad)
        p_world = quat_rotate(q, np.asarray(p_room, dtype=float)) + np.asarray(self.t_world_room, dtype=float)
        return p_world, quat_multiply(q, np.asarray(q_room_body, dtype=float))

    def to_room(self, p_world, q_world_body) -> tuple[np.ndarray, np.ndarray]:
        """The inverse (the simulated mocap produces room-frame poses from the world's truth)."""
        q_inv = quat_from_yaw(-self.yaw_rad)
        d_world = np.asarray(p_world, dtype=float) - np.asarray(self.t_world_room, dtype=float)
        p_room = quat_rotate(q_inv, d_world)
        return p_room, quat_multiply(q_inv, np.asarray(q_world_body, dtype=float))


def pose_to_ned_frd(p_world, q_world_body) -> tuple[np.ndarray, np.ndarray]:
    """(position NED, quaternion w x y z of body FRD in NED) from an ENU/FLU pose."""
    return enu_to_ned(np.asarray(p_world, dtype=float)), quat_enu_flu_to_ned_frd(q_world_body)
