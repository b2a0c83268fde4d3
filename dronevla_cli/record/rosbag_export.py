"""A mission log as a ROS 2 bag (rosbag2, MCAP storage, CDR), written with rosbags' Writer.

    dronevla logs export logs/<mission>.mcap --rosbag2 out/bag
    ros2 bag info out/bag

Every topic of the log is in the bag, under its own name, as the standard message type that fits it
(but Foxglove's views, `topics.VIEWS`: the bag has the ROS equivalents):
- `/camera/rgb`, `/camera/rgb_grasp`: sensor_msgs/CompressedImage (the logged JPEG / PNG bytes);
  `/camera/depth*`: sensor_msgs/Image 16UC1 in millimetres; `/truth/segmentation`: sensor_msgs/Image mono16;
- `/camera/info`: sensor_msgs/CameraInfo (frame `camera`, the optical frame);
- `/vehicle/pose`: geometry_msgs/PoseStamped, and per pose `/tf` (tf2_msgs/TFMessage world -> base_link);
  `/tf_static` once: base_link -> camera and base_link -> gripper from the logged platform;
- `/planning/path`: nav_msgs/Path; `/vehicle/path` (added): the flown path, once at the end;
- `/truth/objects`, `/truth/person_keypoints`, `/perception/human`: visualization_msgs/MarkerArray;
- `/mission/state`, `/mission/event`: rcl_interfaces/Log;
- every other (JSON) topic: std_msgs/String holding the logged JSON object.
Stamps are wall-clock nanoseconds, as in the log (`start_epoch_ns + t`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dronevla_cli.geometry import rotmat_to_quat, transform_from_pose
from dronevla_cli.record.frames import BASE_FRAME, CAMERA_FRAME, WORLD_FRAME, mount_transforms
from dronevla_cli.record.reader import ImageMessage, MissionLog
from dronevla_cli.record.topics import VIEWS

COMPRESSED = "sensor_msgs/msg/CompressedImage"
JSON_STRING = "std_msgs/msg/String"
LOG_TOPICS = ("/mission/state", "/mission/event")
MARKER_TOPICS = ("/truth/objects", "/truth/person_keypoints", "/perception/human")
FLOWN_PATH_TOPIC = "/vehicle/path"


class ExportError(ValueError):
    """A log cannot be exported, or the output cannot be written."""


class _Msgs:
    """Builds ROS 2 messages of one typestore (ROS 2 Humble's standard definitions)."""

    def __init__(self, start_epoch_ns: int):
        from rosbags.typesys import Stores, get_typestore

        self.store = get_typestore(Stores.ROS2_HUMBLE)
        self.T = self.store.types  # noqa: N806 - message classes by type name
        self.start_ns = start_epoch_ns

    def ns(self, t: float) -> int:
        return self.start_ns + round(t * 1e9)

    def stamp(self, t: float):
        sec, nsec = divmod(self.ns(t), 1_000_000_000)
        return self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def header(self, t: float, frame_id: str):
        return self.T["std_msgs/msg/Header"](stamp=self.stamp(t), frame_id=frame_id)

    def pose(self, p, q_wxyz):
        T = self.T  # noqa: N806
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](x=float(q_wxyz[1]), y=float(q_wxyz[2]),
                                                          z=float(q_wxyz[3]), w=float(q_wxyz[0])),
        )  # fmt: skip

    def transform(self, t: float, parent: str, child: str, T_parent_child: np.ndarray):  # noqa: N803
        T = self.T  # noqa: N806
        p, q = T_parent_child[:3, 3], rotmat_to_quat(T_parent_child[:3, :3])
        tf = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            rotation=self.pose(p, q).orientation,
        )
        return T["geometry_msgs/msg/TransformStamped"](header=self.header(t, parent), child_frame_id=child,
                                                       transform=tf)  # fmt: skip

    def path(self, t: float, points) -> Any:
        poses = [self.T["geometry_msgs/msg/PoseStamped"](header=self.header(t, WORLD_FRAME),
                                                         pose=self.pose(p, (1.0, 0.0, 0.0, 0.0)))
                 for p in points]  # fmt: skip
        return self.T["nav_msgs/msg/Path"](header=self.header(t, WORLD_FRAME), poses=poses)

    def marker(self, t: float, ns: str, i: int, kind: str, p, scale, rgba, points=(), text: str = ""):
        T = self.T  # noqa: N806
        m = T["visualization_msgs/msg/Marker"]
        no_bytes = np.zeros(0, np.uint8)
        empty = T["sensor_msgs/msg/CompressedImage"](header=self.header(t, ""), format="", data=no_bytes)
        return m(
            header=self.header(t, WORLD_FRAME), ns=ns, id=i, type=getattr(m, kind), action=m.ADD,
            pose=self.pose(p, (1.0, 0.0, 0.0, 0.0)),
            scale=T["geometry_msgs/msg/Vector3"](x=float(scale[0]), y=float(scale[1]), z=float(scale[2])),
            color=T["std_msgs/msg/ColorRGBA"](r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
            points=[T["geometry_msgs/msg/Point"](x=float(a), y=float(b), z=float(c)) for a, b, c in points],
            colors=[], texture_resource="", texture=empty, uv_coordinates=[], text=text, mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=no_bytes),
            mesh_use_embedded_materials=False,
        )  # fmt: skip


def object_scale(spec: dict) -> tuple[str, tuple[float, float, float]]:
    """(marker kind, full extent x, y, z in m) of a world object spec (`config.ObjectSpec`'s sizes)."""
    s = spec["size_m"]
    if spec["shape"] == "cylinder":  # radius, height
        return "CYLINDER", (2 * s[0], 2 * s[0], s[1])
    if spec["shape"] == "sphere":  # radius
        return "SPHERE", (2 * s[0],) * 3
    return "CUBE", (s[0], s[1], s[2])


def _image(b: _Msgs, t: float, img: ImageMessage):
    """CompressedImage as logged; depth (mm) and label images as raw 16-bit sensor_msgs/Image."""
    if not (img.is_depth or img.is_labels):
        data = np.frombuffer(img.data, dtype=np.uint8)
        return COMPRESSED, b.T[COMPRESSED](header=b.header(t, img.frame_id), format=img.format, data=data)
    raw = img.u16().astype("<u2")
    h, w = raw.shape
    enc = "16UC1" if img.is_depth else "mono16"
    msg = b.T["sensor_msgs/msg/Image"](header=b.header(t, img.frame_id), height=h, width=w, encoding=enc,
                                      is_bigendian=0, step=2 * w, data=raw.view(np.uint8).ravel())
    return "sensor_msgs/msg/Image", msg


def _camera_info(b: _Msgs, t: float, m: dict):
    fx, fy, cx, cy = (float(m[k]) for k in ("fx", "fy", "cx", "cy"))
    T = b.T  # noqa: N806
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    msg = T["sensor_msgs/msg/CameraInfo"](
        header=b.header(t, CAMERA_FRAME), height=int(m["height"]), width=int(m["width"]),
        distortion_model="plumb_bob", d=np.zeros(5), k=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1.0]),
        r=np.eye(3).ravel(), p=np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1.0, 0]), binning_x=0, binning_y=0,
        roi=roi,
    )  # fmt: skip
    return "sensor_msgs/msg/CameraInfo", msg


def _markers(b: _Msgs, t: float, topic: str, m: dict, objects: dict[str, dict]):
    if topic == "/truth/objects":
        markers = []
        for i, (name, p) in enumerate(sorted(m["objects"].items())):
            spec = objects.get(name, {"shape": "sphere", "size_m": [0.03], "rgba": [0.5, 0.5, 0.5, 1.0]})
            kind, scale = object_scale(spec)
            rgba = [float(c) for c in spec["rgba"]]
            markers.append(b.marker(t, "objects", i, kind, p, scale, rgba, text=name))
    else:
        rgba = [0.2, 0.8, 0.2, 1.0] if topic == "/truth/person_keypoints" else [1.0, 0.5, 0.0, 1.0]
        pts = [k for k in m.get("keypoints_world") or [] if k is not None and None not in k]
        markers = [b.marker(t, topic.strip("/").replace("/", "_"), 0, "SPHERE_LIST", (0, 0, 0), (0.05,) * 3,
                            rgba, points=pts)]  # fmt: skip
    return "visualization_msgs/msg/MarkerArray", b.T["visualization_msgs/msg/MarkerArray"](markers=markers)


def _log_line(b: _Msgs, t: float, topic: str, m: dict):
    if topic == "/mission/state":
        text = f"{m.get('from')} -> {m.get('to')} ({m.get('event')})"
    else:
        text = f"{m.get('kind', 'event')}: {json.dumps({k: v for k, v in m.items() if k != 'kind'})}"
    log = b.T["rcl_interfaces/msg/Log"]
    name = "dronevla" + topic.replace("/", ".")
    return "rcl_interfaces/msg/Log", log(stamp=b.stamp(t), level=log.INFO, name=name, msg=text, file="",
                                         function="", line=0)  # fmt: skip


def _convert(b: _Msgs, topic: str, t: float, m: Any, objects: dict[str, dict]) -> tuple[str, Any]:
    """(ROS 2 message type, message) for one logged message."""
    if isinstance(m, ImageMessage):
        return _image(b, t, m)
    if topic == "/camera/info":
        return _camera_info(b, t, m)
    if topic == "/vehicle/pose":
        p, q = m["pose"]["position"], m["pose"]["orientation"]
        pose = b.pose((p["x"], p["y"], p["z"]), (q["w"], q["x"], q["y"], q["z"]))
        return "geometry_msgs/msg/PoseStamped", b.T["geometry_msgs/msg/PoseStamped"](
            header=b.header(t, m.get("frame_id") or WORLD_FRAME), pose=pose)
    if topic == "/planning/path":
        return "nav_msgs/msg/Path", b.path(t, m["waypoints"])
    if topic in MARKER_TOPICS:
        return _markers(b, t, topic, m, objects)
    if topic in LOG_TOPICS:
        return _log_line(b, t, topic, m)
    return JSON_STRING, b.T[JSON_STRING](data=json.dumps(m))


def export_rosbag2(log: MissionLog, out: Path, progress: Callable[[int, int], None] | None = None) -> dict:
    """Write `log` as a rosbag2 folder `out` (must not exist); returns {topic: (message type, count)}."""
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

    out = Path(out)
    if out.exists():
        raise ExportError(f"{out} already exists; rosbag2 writes a new folder")
    b = _Msgs(log.start_epoch_ns)
    objects = {o["name"]: o for o in log.metadata.get("world", {}).get("objects", [])}
    mounts = mount_transforms(log.metadata["platform"]) if "platform" in log.metadata else {}
    written: dict[str, list] = {}
    try:
        writer = Writer(out, version=8, storage_plugin=StoragePlugin.MCAP)
        writer.open()
    except (WriterError, OSError) as exc:
        raise ExportError(f"cannot write {out}: {exc}") from None

    def write(topic: str, msgtype: str, t: float, msg: Any) -> None:
        entry = written.get(topic)
        if entry is None:
            entry = written[topic] = [msgtype, 0, writer.add_connection(topic, msgtype, typestore=b.store)]
        writer.write(entry[2], b.ns(t), b.store.serialize_cdr(msg, msgtype))
        entry[1] += 1

    tf = "tf2_msgs/msg/TFMessage"
    try:
        if mounts:
            write("/tf_static", tf, 0.0, b.T[tf](transforms=[b.transform(0.0, BASE_FRAME, k, T)
                                                            for k, T in mounts.items()]))  # fmt: skip
        topics = [t for t in log.topics() if t not in VIEWS]  # Foxglove's views: the bag has its own
        for i, topic in enumerate(topics):
            for t, m in log.messages[topic]:
                msgtype, msg = _convert(b, topic, t, m, objects)
                write(topic, msgtype, t, msg)
            if progress:
                progress(i + 1, len(topics))
        poses = log.poses("/vehicle/pose") if "/vehicle/pose" in topics else []
        for t, p, q in poses:
            world_base = b.transform(t, WORLD_FRAME, BASE_FRAME, transform_from_pose(p, q))
            write("/tf", tf, t, b.T[tf](transforms=[world_base]))
        if poses:
            t_end = poses[-1][0]
            write(FLOWN_PATH_TOPIC, "nav_msgs/msg/Path", t_end, b.path(t_end, [p for _, p, _ in poses]))
    finally:
        writer.close()
    return {topic: (e[0], e[1]) for topic, e in written.items()}
