"""`logs export --rosbag2`: a real mission log as a ROS 2 bag, read back with rosbags' AnyReader."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.geometry import camera_mount_transform, transform_from_pose
from dronevla_cli.record.replay import open_log
from dronevla_cli.record.topics import VIEWS

runner = CliRunner()


@pytest.fixture(scope="module")
def bag(flight_log, tmp_path_factory):
    out = tmp_path_factory.mktemp("bag") / "mission"
    r = runner.invoke(app, ["logs", "export", str(flight_log), "--rosbag2", str(out), "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.stdout)


def _read(out, topics):
    got: dict[str, list] = {t: [] for t in topics}
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        counts = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        conns = [c for c in reader.connections if c.topic in topics]
        for c, stamp_ns, raw in reader.messages(connections=conns) if conns else ():
            got[c.topic].append((stamp_ns, reader.deserialize(raw, c.msgtype)))
    return counts, got


def test_every_topic_of_the_log_is_in_the_bag_with_its_count(flight_log, bag):
    out, report = bag
    log = open_log(flight_log)
    counts, _ = _read(out, [])
    want = {t: len(log.messages[t]) for t in log.topics() if t not in VIEWS}
    assert "/scene" in log.topics() and "/scene" not in counts  # Foxglove's own views stay out
    assert {t: n for t, (_, n) in counts.items() if t in want} == want
    n_pose = want["/vehicle/pose"]
    assert counts["/tf"] == ("tf2_msgs/msg/TFMessage", n_pose) and counts["/tf_static"][1] == 1
    assert counts["/vehicle/path"] == ("nav_msgs/msg/Path", 1)
    assert {t: v["count"] for t, v in report["topics"].items()} == {t: n for t, (_, n) in counts.items()}
    types = {t: ty for t, (ty, _) in counts.items()}
    assert types["/camera/rgb"] == "sensor_msgs/msg/CompressedImage"
    assert types["/camera/info"] == "sensor_msgs/msg/CameraInfo"
    assert types["/vehicle/pose"] == "geometry_msgs/msg/PoseStamped"
    assert types["/planning/path"] == "nav_msgs/msg/Path"
    assert types["/truth/objects"] == "visualization_msgs/msg/MarkerArray"
    assert types["/mission/state"] == "rcl_interfaces/msg/Log"
    assert types["/camera/depth"] == "sensor_msgs/msg/Image"


def test_the_messages_carry_the_logged_values(flight_log, bag):
    out, _ = bag
    log = open_log(flight_log)
    topics = ["/vehicle/pose", "/tf", "/tf_static", "/camera/rgb", "/camera/info", "/camera/depth",
              "/planning/path", "/mission/state", "/truth/objects"]  # fmt: skip
    _, got = _read(out, topics)
    (t0, p0, _), (stamp, pose) = log.poses("/vehicle/pose")[100], got["/vehicle/pose"][100]
    assert stamp == log.start_epoch_ns + round(t0 * 1e9)
    pos = pose.pose.position
    assert [pos.x, pos.y, pos.z] == pytest.approx(p0.tolist(), abs=1e-12)
    tf = got["/tf"][100][1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("world", "base_link")
    assert tf.transform.translation.z == pytest.approx(p0[2])
    static = {s.child_frame_id: s.transform.translation for s in got["/tf_static"][0][1].transforms}
    mount = log.metadata["platform"]["camera"]["mount"]["offset_m"]
    assert [static["camera"].x, static["camera"].y, static["camera"].z] == pytest.approx(mount)
    assert bytes(got["/camera/rgb"][5][1].data) == log.messages["/camera/rgb"][5][1].data  # the logged JPEG
    info, logged = got["/camera/info"][5][1], log.messages["/camera/info"][5][1]
    assert (info.k[0], info.k[2], info.header.frame_id) == (logged["fx"], logged["cx"], "camera")
    depth, logged_depth = got["/camera/depth"][3][1], log.messages["/camera/depth"][3][1].decode()
    mm = np.frombuffer(bytes(depth.data), dtype="<u2").reshape(depth.height, depth.width)
    assert depth.encoding == "16UC1" and np.array_equal(mm, np.rint(logged_depth * 1000).astype(np.uint16))
    path = got["/planning/path"][0][1]
    want = log.messages["/planning/path"][0][1]["waypoints"]
    xyz = [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in path.poses]
    assert np.allclose(xyz, want, atol=1e-12)
    first = log.messages["/mission/state"][1][1]
    assert got["/mission/state"][1][1].msg == f"{first['from']} -> {first['to']} ({first['event']})"
    markers = got["/truth/objects"][0][1].markers
    objects = log.messages["/truth/objects"][0][1]["objects"]
    red = next(m for m in markers if m.text == "red_cup")
    assert [red.pose.position.x, red.pose.position.y] == pytest.approx(objects["red_cup"][:2])
    assert red.type == red.CYLINDER and red.scale.z == pytest.approx(0.1)
    # The camera's static transform composed with the pose is the logged camera pose.
    t_info = log.messages["/camera/info"][5][0]
    pose_at = min(log.poses("/vehicle/pose"), key=lambda x: abs(x[0] - t_info))
    cam = transform_from_pose(pose_at[1], pose_at[2]) @ camera_mount_transform(mount, np.radians(15.0))
    assert cam[:3, 3] == pytest.approx(np.asarray(logged["T_world_cam"])[:3, 3], abs=0.02)


def test_bad_export_requests_are_one_message_and_exit_2(flight_log, bag, tmp_path):
    out, _ = bag
    r = runner.invoke(app, ["logs", "export", str(flight_log), "--rosbag2", str(out)])
    assert r.exit_code == 2 and "already exists" in r.output
    r = runner.invoke(app, ["logs", "export", str(tmp_path / "nope.mcap"), "--rosbag2", str(tmp_path / "b")])
    assert r.exit_code == 2 and "no such file" in r.output
    r = runner.invoke(app, ["logs", "export", str(flight_log)])
    assert r.exit_code == 2 and "exactly one of" in r.output
