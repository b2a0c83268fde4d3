"""A real mission log as Foxglove reads it: the SDK's schemas decode every view channel (with Google's
protobuf, not our reader), the frame tree follows the pose, the scene holds what the 3D panel should
show, and every JSON message validates against its channel's field-level schema."""

from __future__ import annotations

import functools
import json
from importlib.resources import files

import foxglove.messages as fm
import jsonschema
import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from dronevla_cli.geometry import camera_mount_transform, quat_to_rotmat
from dronevla_cli.record import topics as tp
from dronevla_cli.record.reader import read_log as _read_log

SDK_TYPES = {tp.TF: fm.FrameTransforms, tp.CALIBRATION: fm.CameraCalibration, tp.SCENE: fm.SceneUpdate,
             tp.ANNOTATIONS: fm.ImageAnnotations, tp.LOG: fm.Log, tp.DEPTH: fm.RawImage,
             tp.SEGMENTATION: fm.RawImage, tp.POSE: fm.PoseInFrame, tp.RGB: fm.CompressedImage}  # fmt: skip


@functools.cache
def read_log(path):
    """The log read once for the whole module (our reader; the views are checked with Google's below)."""
    return _read_log(path)


def _sdk_class(sdk_type):
    """A protobuf message class built from the SDK's schema (its FileDescriptorSet)."""
    schema = sdk_type.get_schema()
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


@pytest.fixture(scope="module")
def channels(flight_log):
    """topic -> (schema name, schema bytes, [(log_time, message decoded with the SDK's schema)])."""
    classes = {t: _sdk_class(k) for t, k in SDK_TYPES.items()}
    out: dict = {}
    with open(flight_log, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=list(SDK_TYPES)):
            entry = out.setdefault(channel.topic, (schema.name, schema.data, []))
            entry[2].append((message.log_time, classes[channel.topic].FromString(message.data)))
    return out


def test_view_channels_carry_the_sdks_schemas(channels):
    for topic, sdk_type in SDK_TYPES.items():
        name, data, msgs = channels[topic]
        assert (name, data) == (sdk_type.get_schema().name, sdk_type.get_schema().data), topic
        assert msgs, topic


def test_frame_transforms_every_tick_follow_the_pose(flight_log, channels):
    log = read_log(flight_log)
    poses = log.poses(tp.POSE)
    tfs = channels[tp.TF][2]
    assert len(tfs) == len(poses)
    platform = log.metadata["platform"]
    mount = platform["camera"]["mount"]
    T_cam = camera_mount_transform(mount["offset_m"], np.radians(mount["pitch_down_deg"]))  # noqa: N806
    tree = {"base_link": "world", "camera": "base_link", "gripper": "base_link"}
    for (t, p, q), (log_time, msg) in zip(poses[::200], tfs[::200], strict=True):
        assert log_time == log.start_epoch_ns + round(t * 1e9)  # the pose's own tick
        by_child = {tf.child_frame_id: tf for tf in msg.transforms}
        assert {c: by_child[c].parent_frame_id for c in by_child} == tree
        b = by_child["base_link"]
        assert [b.translation.x, b.translation.y, b.translation.z] == pytest.approx(p.tolist(), abs=1e-9)
        r = b.rotation
        assert abs(np.dot([r.w, r.x, r.y, r.z], q)) == pytest.approx(1.0, abs=1e-9)
        c = by_child["camera"]
        assert [c.translation.x, c.translation.y, c.translation.z] == pytest.approx(mount["offset_m"])
        R = quat_to_rotmat([c.rotation.w, c.rotation.x, c.rotation.y, c.rotation.z])  # noqa: N806
        assert np.allclose(R, T_cam[:3, :3], atol=1e-9)
        g = by_child["gripper"].translation
        assert [g.x, g.y, g.z] == pytest.approx(platform["gripper"]["offset_m"])


def test_camera_calibration_names_the_images_frame(flight_log, channels):
    log = read_log(flight_log)
    info = log.messages[tp.CAMERA_INFO][0][1]
    cal = channels[tp.CALIBRATION][2][0][1]
    image = channels[tp.RGB][2][0][1]
    assert cal.frame_id == image.frame_id == "camera"
    assert list(cal.K) == pytest.approx([info["fx"], 0, info["cx"], 0, info["fy"], info["cy"], 0, 0, 1])
    assert (cal.width, cal.height) == (info["width"], info["height"])
    assert len(channels[tp.CALIBRATION][2]) == len(log.messages[tp.CAMERA_INFO])


def test_the_scene_holds_room_table_drone_objects_person_and_paths(flight_log, channels):
    log = read_log(flight_log)
    updates = [m for _, m in channels[tp.SCENE][2]]
    ids = {e.id for u in updates for e in u.entities}
    assert {"room", "table", "drone", "capture_zone", "person"} <= ids
    assert {f"object/{o['name']}" for o in log.metadata["world"]["objects"]} <= ids
    legs = {m["leg"] for _, m in log.messages[tp.PLANNED_PATH]}
    assert {f"planned_path/{leg}" for leg in legs} <= ids
    first = {e.id: e for e in updates[0].entities}
    assert first["capture_zone"].frame_id == "gripper" and first["capture_zone"].frame_locked
    assert first["drone"].frame_id == "base_link"
    # The flown path, in pieces that join, is every logged position in order.
    pieces = [e for u in updates for e in u.entities if e.id.startswith("flown_path/")]
    pts = [pieces[0].lines[0].points[0]] + [p for e in pieces for p in e.lines[0].points[1:]]
    flown = np.array([[p.x, p.y, p.z] for p in pts])
    logged = np.array([p for _, p, _ in log.poses(tp.POSE)])
    assert np.allclose(flown, logged)
    # Objects where the truth put them, with the world's sizes.
    objects = log.messages[tp.TRUTH_OBJECTS][0][1]["objects"]
    cup = next(e for u in updates for e in u.entities if e.id == "object/red_cup")
    cyl = cup.cylinders[0]
    assert [cyl.pose.position.x, cyl.pose.position.y] == pytest.approx(objects["red_cup"][:2], abs=1e-6)
    assert cyl.size.z == pytest.approx(0.1) and cyl.size.x == pytest.approx(0.07)


def test_annotations_depth_and_log(flight_log, channels):
    log = read_log(flight_log)
    dets = log.messages[tp.DETECTIONS]
    ann = channels[tp.ANNOTATIONS][2]
    assert len(ann) == len(dets)
    k = next(i for i, (_, m) in enumerate(dets) if m["detections"])
    box = dets[k][1]["detections"][0]["box_xyxy"]
    pts = ann[k][1].points[0].points
    assert [pts[0].x, pts[0].y, pts[2].x, pts[2].y] == pytest.approx(box)
    depth = channels[tp.DEPTH][2][0][1]
    assert depth.encoding == "16UC1" and depth.step == 2 * depth.width
    mm = np.frombuffer(depth.data, dtype="<u2").reshape(depth.height, depth.width)
    assert np.array_equal((mm * 0.001).astype(np.float32), log.messages[tp.DEPTH][0][1].decode())
    logs = [m for _, m in channels[tp.LOG][2]]
    assert len(logs) == len(log.messages[tp.STATE]) + len(log.messages[tp.EVENT])
    assert any(m.message.startswith("preflight -> takeoff") for m in logs)


def test_every_json_message_validates_against_its_channels_schema(flight_log):
    validators = {}
    n = 0
    with open(flight_log, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != "json":
                continue
            if channel.topic not in validators:
                validators[channel.topic] = jsonschema.Draft202012Validator(json.loads(schema.data))
            validators[channel.topic].validate(json.loads(message.data))
            n += 1
    assert n > 10_000
    specific = {t for t, v in validators.items() if v.schema.get("properties")}
    assert {tp.TELEMETRY, tp.SETPOINT, tp.CAMERA_INFO, tp.DETECTIONS, tp.PLANNED_PATH, tp.STATE} <= specific
    # The schemas are strict where it matters: a wrong field type is caught.
    with pytest.raises(jsonschema.ValidationError):
        validators[tp.TELEMETRY].validate({"p_world": "here", "state": "takeoff"})
    with pytest.raises(jsonschema.ValidationError):
        validators[tp.SETPOINT].validate({"mode": "thrust"})


def test_the_layout_shows_topics_the_log_has(flight_log):
    layout = json.loads(files("dronevla_cli.record").joinpath("foxglove_layout.json").read_text())
    log = read_log(flight_log)
    named = set(layout["configById"]["3D!dronevla"]["topics"])
    for panel in layout["configById"].values():
        mode = panel.get("imageMode", {})
        named |= {mode.get("imageTopic"), mode.get("calibrationTopic"), *mode.get("annotations", {})} - {None}
        named |= {panel[k] for k in ("topicToRender", "topicPath") if k in panel}
        named |= {p["value"].split(".")[0] for p in panel.get("paths", [])}
    assert named <= set(log.topics())
