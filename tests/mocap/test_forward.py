"""The ODOMETRY forwarder and the room transform, checked on the bytes pymavlink packs and parses."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dronevla_cli.geometry import quat_from_yaw, yaw_from_quat
from dronevla_cli.mocap.forward import OdometryForwarder
from dronevla_cli.mocap.frames import RoomTransform
from dronevla_cli.mocap.motioncapture_source import MocapError, MotionCaptureReader, body_pose


class _Wire:
    """A MAVLink encoder whose packets are parsed back, as the autopilot would see them."""

    def __init__(self):
        self.out = mavlink.MAVLink(None, srcSystem=255, srcComponent=197)
        self.parser = mavlink.MAVLink(None)
        self.got = []

    def send(self, msg) -> None:
        buf = msg.pack(self.out)
        self.got.extend(self.parser.parse_buffer(buf) or [])


def test_room_transform_round_trip_and_yaw():
    room = RoomTransform(yaw_rad=math.radians(90), t_world_room=(1.0, 2.0, 0.0))
    p_world, q_world = room.to_world([1.0, 0.0, 1.5], quat_from_yaw(0.0))
    assert np.allclose(p_world, [1.0, 3.0, 1.5])  # room +x is world +y after a 90 deg yaw
    assert yaw_from_quat(q_world) == pytest.approx(math.pi / 2)
    p_room, q_room = room.to_room(p_world, q_world)
    assert np.allclose(p_room, [1.0, 0.0, 1.5]) and np.allclose(q_room, [1, 0, 0, 0])


def test_odometry_frames_covariance_and_ned_at_the_boundary():
    wire = _Wire()
    fwd = OdometryForwarder(wire, rate_hz=50, pos_std_m=0.002, ang_std_rad=0.01)
    yaw_enu = math.radians(30)
    for k in range(3):  # moving east at 1 m/s, facing 30 deg left of east
        t = 0.01 * k
        fwd.offer(t, [1.0 + t, 2.0, 1.5], quat_from_yaw(yaw_enu))
    assert fwd.service(0.02)
    (m,) = wire.got
    assert m.get_type() == "ODOMETRY" and m.frame_id == mavlink.MAV_FRAME_LOCAL_FRD
    assert m.child_frame_id == mavlink.MAV_FRAME_BODY_FRD
    assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.02, -1.5))  # ENU (1.02, 2, 1.5) -> NED
    w, x, y, z = m.q
    yaw_ned = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert yaw_ned == pytest.approx(math.radians(60), abs=1e-6)  # 30 deg ENU = heading 60 deg
    # East is 30 deg right of the nose (heading 60): body FRD (cos 30, sin 30, 0) times the filtered speed,
    # 1 - (2/3)^2 after two 10 ms steps with a 20 ms time constant.
    speed = 1 - (2 / 3) ** 2
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    assert (m.vx, m.vy, m.vz) == pytest.approx((c * speed, s * speed, 0.0), abs=1e-6)
    assert m.pose_covariance[0] == pytest.approx(4e-6) and m.pose_covariance[20] == pytest.approx(1e-4)
    assert m.time_usec == 20000 and m.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_MOCAP


def test_steady_rate_stale_pose_never_sent_and_reset_counter_after_a_gap():
    wire = _Wire()
    fwd = OdometryForwarder(wire, rate_hz=50, stale_after_s=0.2)
    sent = 0
    for k in range(100):  # 1 s of 100 Hz poses, serviced at 1 kHz
        fwd.offer(0.01 * k, [0, 0, 1], [1, 0, 0, 0])
        for j in range(10):
            sent += fwd.service(0.01 * k + 0.001 * j)
    assert sent == 50  # 50 Hz, not one per pose or per call
    assert not fwd.service(1.5)  # the newest pose is 0.51 s old: silence, not a frozen drone
    fwd.offer(2.0, [0.3, 0, 1], [1, 0, 0, 0])  # back after the gap
    assert fwd.service(2.0)
    assert wire.got[-1].reset_counter == 1 and wire.got[0].reset_counter == 0
    assert fwd.stats.resets == 1


def test_motioncapture_reader_errors_are_clear():
    with pytest.raises(MocapError, match="unknown mocap system 'kinect'"):
        MotionCaptureReader("kinect", "127.0.0.1", "drone")
    with pytest.raises(MocapError, match="not open"):
        MotionCaptureReader("vicon", "127.0.0.1", "drone").next_pose()
    wand = SimpleNamespace(position=np.zeros(3), rotation=SimpleNamespace(w=1.0, x=0.0, y=0.0, z=0.0))
    p, q = body_pose({"drone": wand}, "drone", "vicon")
    assert np.allclose(q, [1, 0, 0, 0])
    with pytest.raises(MocapError, match=r"body 'drone' is not tracked by vicon \(tracked now: wand\)"):
        body_pose({"wand": wand}, "drone", "vicon")


def test_motioncapture_connect_times_out_with_a_message():
    """The real library, no Vicon on the host: it blocks in connect (GIL held); we give up on time."""
    reader = MotionCaptureReader("vicon", "127.0.0.1", "drone", connect_timeout_s=2.0)
    with pytest.raises(MocapError, match="no answer from vicon at 127.0.0.1 within 2 s"):
        reader.open()
    assert reader._proc is None  # the child was killed
