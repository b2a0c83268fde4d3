"""Poses, quaternions and frame conversions.

Conventions (docs/ARCHITECTURE.md): world ENU (x east, y north, z up), body FLU (x forward, y left, z up),
camera optical (x right, y down, z forward). A transform `T_<to>_<from>` is a 4x4 homogeneous matrix
with `p_to = T_to_from @ p_from`. Quaternions are (w, x, y, z), Hamilton convention, and
`q_<to>_<from>` rotates vectors of `<from>` into `<to>` (as `R_<to>_<from>` does).

ENU <-> NED (the autopilot's frames) lives here and only here; nothing outside `vehicle/mavlink_vehicle.py`
should need it.

    >>> from dronevla_cli.geometry import yaw_enu_to_ned
    >>> round(yaw_enu_to_ned(1.5707963267948966), 6)   # facing north: ENU 90 deg = NED 0 deg
    0.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from dronevla_cli.config import MissionSpec, RoomSpec, WorldSpec

# The fence's top is this far under the ceiling, whatever the walls' margin: every backend flies it.
FENCE_CEILING_M = 0.5
# The vehicle's stop, as the fence and the person guard assume it (mission/separation.py uses the same):
# the sim controller's cascade (velocity loop 1/vel_p_xy = 0.2 s plus attitude loop 1/att_p_rp = 0.1 s), and
# braking at half of what the tilt limit allows (g tan 25 deg = 4.6 m/s^2): the rest is margin.
VEHICLE_RESPONSE_S = 0.3
BRAKE_M_S2 = 2.3

_SQRT_HALF = math.sqrt(0.5)

# q_ned_enu: a rotation of pi about the (x + y) axis swaps x and y and flips z (MAVROS NED_ENU_Q).
_Q_NED_ENU = np.array([0.0, _SQRT_HALF, _SQRT_HALF, 0.0])
# q_flu_frd: a rotation of pi about x flips y and z (MAVROS AIRCRAFT_BASELINK_Q).
_Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])


# --------------------------------------------------------------------------------------------------
# Angles
# --------------------------------------------------------------------------------------------------


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle (rad, scalar or array) into (-pi, pi]."""
    a_arr = np.asarray(a, dtype=float)
    # ceil puts +pi at +pi and -pi at +pi, which gives the half-open interval (-pi, pi].
    wrapped = a_arr - 2.0 * np.pi * np.ceil((a_arr - np.pi) / (2.0 * np.pi))
    return float(wrapped) if wrapped.ndim == 0 else wrapped


# --------------------------------------------------------------------------------------------------
# Quaternions (w, x, y, z); functions broadcast over leading dimensions unless noted
# --------------------------------------------------------------------------------------------------


def quat_multiply(q1: ArrayLike, q2: ArrayLike) -> np.ndarray:
    """Hamilton product q1 * q2 (apply q2 first, then q1)."""
    a = np.asarray(q1, dtype=float)
    b = np.asarray(q2, dtype=float)
    if a.shape == (4,) and b.shape == (4,):  # one product: Python floats, the same sums to the bit
        w1, x1, y1, z1 = a.tolist()
        w2, x2, y2, z2 = b.tolist()
        return np.array([
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ])  # fmt: skip
    w1, x1, y1, z1 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    w2, x2, y2, z2 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> np.ndarray:
    """Conjugate (the inverse, for a unit quaternion)."""
    out = np.array(q, dtype=float)
    out[..., 1:] *= -1.0
    return out


def quat_normalize(q: ArrayLike) -> np.ndarray:
    """Unit quaternion in the same direction."""
    q_arr = np.asarray(q, dtype=float)
    return q_arr / np.linalg.norm(q_arr, axis=-1, keepdims=True)


def quat_to_rotmat(q: ArrayLike) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of a (not necessarily unit) quaternion."""
    q_arr = np.asarray(q, dtype=float)
    if q_arr.shape == (4,):  # one rotation (the hot case): Python floats, the same sums to the bit
        return _one_rotmat(*q_arr.tolist())
    w, x, y, z = np.moveaxis(quat_normalize(q_arr), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def _one_rotmat(w: float, x: float, y: float, z: float) -> np.ndarray:
    n = math.sqrt(w * w + x * x + y * y + z * z)  # np.linalg.norm's sum, in its order
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def rotmat_to_quat(R: ArrayLike) -> np.ndarray:  # noqa: N803 - R is the conventional name
    """Unit quaternion (w >= 0) of one 3x3 rotation matrix (Shepperd's method, stable near pi)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    # Divide by the largest of the four candidate components to avoid cancellation.
    if tr > max(m[0, 0], m[1, 1], m[2, 2]):
        s = 2.0 * math.sqrt(1.0 + tr)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
        q = np.array([(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s])
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + m[1, 1] - m[0, 0] - m[2, 2], 0.0))
        q = np.array([(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(max(1.0 + m[2, 2] - m[0, 0] - m[1, 1], 0.0))
        q = np.array([(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s])
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def quat_from_yaw(yaw_rad: float) -> np.ndarray:
    """Quaternion of a rotation by yaw about +z."""
    return np.array([math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad)])


def yaw_from_quat(q: ArrayLike) -> float:
    """Yaw (rad, about +z, ZYX convention) of a quaternion."""
    w, x, y, z = quat_normalize(q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_rotate(q: ArrayLike, v: ArrayLike) -> np.ndarray:
    """Rotate vector(s) (..., 3) by quaternion q."""
    return np.asarray(v, dtype=float) @ quat_to_rotmat(q).T


# --------------------------------------------------------------------------------------------------
# Euler angles (ZYX: R = Rz(yaw) @ Ry(pitch) @ Rx(roll))
# --------------------------------------------------------------------------------------------------


def rotmat_from_rpy(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Rotation matrix from roll, pitch, yaw (ZYX intrinsic: yaw first, then pitch, then roll)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rpy_from_rotmat(R: ArrayLike) -> tuple[float, float, float]:  # noqa: N803
    """(roll, pitch, yaw) in rad of a rotation matrix, ZYX; pitch in [-pi/2, pi/2]."""
    m = np.asarray(R, dtype=float)
    pitch = math.asin(float(np.clip(-m[2, 0], -1.0, 1.0)))
    if abs(m[2, 0]) < 1.0 - 1e-9:
        roll = math.atan2(m[2, 1], m[2, 2])
        yaw = math.atan2(m[1, 0], m[0, 0])
    else:
        # Gimbal lock: only roll - yaw (or roll + yaw) is defined; put it all in yaw.
        roll = 0.0
        yaw = math.atan2(-m[0, 1], m[1, 1])
    return roll, pitch, yaw


# --------------------------------------------------------------------------------------------------
# Homogeneous transforms
# --------------------------------------------------------------------------------------------------


def make_transform(R: ArrayLike, t: ArrayLike) -> np.ndarray:  # noqa: N803
    """4x4 transform from a 3x3 rotation and a translation (3,)."""
    T = np.eye(4)  # noqa: N806
    T[:3, :3] = np.asarray(R, dtype=float)
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def transform_from_pose(p: ArrayLike, q: ArrayLike) -> np.ndarray:
    """4x4 transform from a position (3,) and quaternion (w, x, y, z): e.g. T_world_body."""
    return make_transform(quat_to_rotmat(q), p)


def invert_transform(T: ArrayLike) -> np.ndarray:  # noqa: N803
    """Inverse of a rigid transform, using R^T rather than a general matrix inverse."""
    m = np.asarray(T, dtype=float)
    R_t = m[:3, :3].T  # noqa: N806
    return make_transform(R_t, -R_t @ m[:3, 3])


def transform_points(T: ArrayLike, pts: ArrayLike) -> np.ndarray:  # noqa: N803
    """Apply a 4x4 transform to points (3,) or (N, 3); returns the same shape."""
    m = np.asarray(T, dtype=float)
    p = np.asarray(pts, dtype=float)
    return p @ m[:3, :3].T + m[:3, 3]


def camera_mount_transform(offset_m: ArrayLike, pitch_down_rad: float) -> np.ndarray:
    """T_body_cam of a forward-looking optical camera at `offset_m` (body FLU), pitched down.

    With no pitch the optical z is body forward, optical x is body -y (right) and optical y is
    body -z (down); a positive `pitch_down_rad` tilts the optical axis below the horizon.
    """
    # Columns are the optical axes expressed in FLU: x_cam = -y_body, y_cam = -z_body, z_cam = x_body.
    R_level = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # noqa: N806
    # A positive rotation about body +y (left) turns +x towards -z, i.e. nose down.
    R_pitch = rotmat_from_rpy(0.0, pitch_down_rad, 0.0)  # noqa: N806
    return make_transform(R_pitch @ R_level, offset_m)


# --------------------------------------------------------------------------------------------------
# ENU <-> NED (world) and FLU <-> FRD (body)
# --------------------------------------------------------------------------------------------------


def enu_to_ned(v: ArrayLike) -> np.ndarray:
    """Position or velocity vector(s) (..., 3) from ENU to NED: (e, n, u) -> (n, e, -u)."""
    a = np.asarray(v, dtype=float)
    if a.ndim == 1:  # one vector: the MAVLink boundary converts several per control tick
        return np.array([a[1], a[0], -a[2]])
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


def ned_to_enu(v: ArrayLike) -> np.ndarray:
    """Position or velocity vector(s) (..., 3) from NED to ENU: (n, e, d) -> (e, n, -d)."""
    # The swap is its own inverse; the separate name keeps call sites readable.
    return enu_to_ned(v)


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    """Heading from ENU (0 = east, counter-clockwise) to NED (0 = north, clockwise), in (-pi, pi]."""
    return float(wrap_angle(0.5 * np.pi - yaw_enu_rad))


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """Heading from NED (0 = north, clockwise) to ENU (0 = east, counter-clockwise), in (-pi, pi]."""
    return float(wrap_angle(0.5 * np.pi - yaw_ned_rad))


def quat_enu_flu_to_ned_frd(q_enu_flu: ArrayLike) -> np.ndarray:
    """Attitude q_world_body from ENU/FLU (ROS) to NED/FRD (PX4, ArduPilot), as MAVROS does.

    q_ned_frd = q_ned_enu * q_enu_flu * q_flu_frd. Done with quaternion products rather than via
    matrices so a continuous attitude stream stays sign-continuous.
    """
    return quat_multiply(quat_multiply(_Q_NED_ENU, np.asarray(q_enu_flu, dtype=float)), _Q_FLU_FRD)


def quat_ned_frd_to_enu_flu(q_ned_frd: ArrayLike) -> np.ndarray:
    """Attitude q_world_body from NED/FRD (autopilot) to ENU/FLU (ROS); inverse of the above."""
    q_enu_ned = quat_conjugate(_Q_NED_ENU)
    q_frd_flu = quat_conjugate(_Q_FLU_FRD)
    return quat_multiply(quat_multiply(q_enu_ned, np.asarray(q_ned_frd, dtype=float)), q_frd_flu)


def distance_to_rectangle(
    xy: tuple[float, float], center: tuple[float, float], size: tuple[float, float]
) -> float:
    """Horizontal distance (m) from a point to an axis-aligned rectangle (0 inside it)."""
    dx = max(abs(xy[0] - center[0]) - 0.5 * size[0], 0.0)
    dy = max(abs(xy[1] - center[1]) - 0.5 * size[1], 0.0)
    return math.hypot(dx, dy)


@dataclass(frozen=True)
class Geofence:
    """An axis-aligned box (m, world ENU) the vehicle is kept inside."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_max: float
    z_min: float = 0.2

    @staticmethod
    def from_room(room: RoomSpec, margin_m: float) -> Geofence:
        """The room (centred on the origin) shrunk by `margin_m` on every side, its top FENCE_CEILING_M
        under the ceiling."""
        hx, hy = 0.5 * room.size_m[0] - margin_m, 0.5 * room.size_m[1] - margin_m
        return Geofence(-hx, hx, -hy, hy, room.height_m - FENCE_CEILING_M)

    @staticmethod
    def from_world(world: WorldSpec, mission: MissionSpec) -> Geofence:
        """The fence a mission flies in: the world's room less the mission's `safety.geofence_margin_m`."""
        return Geofence.from_room(world.room, mission.safety.geofence_margin_m)

    @property
    def xy_box(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max), m."""
        return self.x_min, self.x_max, self.y_min, self.y_max

    def contains_xy(self, p_xy: ArrayLike, inset_m: float = 0.0) -> bool:
        """Whether the horizontal point is inside the fence shrunk by `inset_m` (False for NaN)."""
        x, y = (float(v) for v in np.asarray(p_xy, dtype=float)[:2])
        return (self.x_min + inset_m <= x <= self.x_max - inset_m) and (
            self.y_min + inset_m <= y <= self.y_max - inset_m
        )

    def room_along_m(self, p_xy: ArrayLike, u_xy: ArrayLike) -> float:
        """How far the horizontal ray from `p_xy` along unit `u_xy` stays inside the fence (0 outside)."""
        p, u = np.asarray(p_xy, dtype=float)[:2], np.asarray(u_xy, dtype=float)[:2]
        if not self.contains_xy(p):
            return 0.0
        room = math.inf
        for i, (lo, hi) in enumerate(((self.x_min, self.x_max), (self.y_min, self.y_max))):
            if u[i] > 1e-9:
                room = min(room, (hi - p[i]) / u[i])
            elif u[i] < -1e-9:
                room = min(room, (lo - p[i]) / u[i])
        return float(room)

    @staticmethod
    def of(box: Geofence | tuple[float, float, float, float, float]) -> Geofence:
        return box if isinstance(box, Geofence) else Geofence(*(float(v) for v in box))

    def contains(self, p_world: np.ndarray) -> bool:
        x, y, z = (float(v) for v in p_world)
        return (
            self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max and self.z_min <= z <= self.z_max
        )

    def clamp(self, p_world: np.ndarray) -> tuple[np.ndarray, bool]:
        """The nearest point inside the box, and whether it differs from `p_world`."""
        p = np.asarray(p_world, dtype=float)
        q = np.clip(p, [self.x_min, self.y_min, self.z_min], [self.x_max, self.y_max, self.z_max])
        return q, bool(np.any(q != p))

    def limit_velocity(
        self,
        p_world: np.ndarray,
        v_world: np.ndarray,
        tolerance_m: float = 0.05,
        brake_m_s2: float | None = None,
        response_s: float = 0.0,
    ) -> tuple[np.ndarray, bool]:
        """`v_world` without the components that would carry a vehicle at (within `tolerance_m`) or past a
        face further out, and whether any was changed. With `brake_m_s2`, a component toward a face is also
        cut to what still stops short of it: v response_s + v^2 / (2 brake_m_s2) = the distance left (a
        velocity command only stopped at the face overshoots it by its braking distance: seed 1011's
        back-off at 1.5 m/s put a rotor on the wall)."""
        v = np.array(v_world, dtype=float)
        lo = (self.x_min, self.y_min, self.z_min)
        hi = (self.x_max, self.y_max, self.z_max)
        clamped = False
        for i in range(3):
            if v[i] == 0.0:
                continue
            room_m = (hi[i] - p_world[i] if v[i] > 0.0 else p_world[i] - lo[i]) - tolerance_m
            if room_m <= 0.0:
                v[i] = 0.0
                clamped = True
            elif brake_m_s2 is not None:
                a, t_r = brake_m_s2, response_s
                v_stop = a * (-t_r + math.sqrt(t_r * t_r + 2.0 * room_m / a))
                if abs(v[i]) > v_stop:
                    v[i] = math.copysign(v_stop, v[i])
                    clamped = True
        return v, clamped
