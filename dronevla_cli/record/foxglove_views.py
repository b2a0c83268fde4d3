"""Foxglove's native views of a mission, derived from what the recorder logs, as it logs it.

    views = FoxgloveViews(context, metadata)    # built by McapRecorder when metadata has world + platform
    views.on_pose(p_world, q_wxyz, log_time_ns) # every control tick: /tf
    views.on_json("/truth/objects", msg, log_time_ns)

Topics (names in topics.py):
- `/tf` foxglove.FrameTransforms every tick: world -> base_link (the pose), base_link -> camera and
  base_link -> gripper (the platform's mounts), so the 3D panel has the whole tree.
- `/camera/calibration` foxglove.CameraCalibration (frame_id `camera`, the images' frame): the
  3D panel draws the camera frustum, the Image panel can project 3D into the picture.
- `/scene` foxglove.SceneUpdate: room, table, the drone and its capture zone (once; the last two
  locked to their frames), objects and person with keypoints (as the truth is logged), each
  planned path, and the flown path in one-second pieces (cheap: nothing is re-sent).
- `/camera/annotations` foxglove.ImageAnnotations: detection boxes and labels on `/camera/rgb`.
- `/log` foxglove.Log: mission state changes and events, for the Log panel.
Nothing here reads the log back; replay and metrics read the original topics.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from foxglove.channels import (
    CameraCalibrationChannel,
    FrameTransformsChannel,
    ImageAnnotationsChannel,
    LogChannel,
    SceneUpdateChannel,
)
from foxglove.messages import (
    CameraCalibration,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    Duration,
    FrameTransform,
    FrameTransforms,
    ImageAnnotations,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    Point2,
    Point3,
    PointsAnnotation,
    PointsAnnotationType,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextAnnotation,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from dronevla_cli.geometry import rotmat_to_quat
from dronevla_cli.record import topics as tp
from dronevla_cli.record.frames import BASE_FRAME, CAMERA_FRAME, GRIPPER_FRAME, WORLD_FRAME, mount_transforms

FLOWN_PIECE_S = 1.0  # the flown path is sent in pieces of this much mission time
WARN_EVENTS = ("collision", "fault", "abort", "failsafe", "veto", "setpoint_clamped", "timeout")
_IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)


def _stamp(ns: int) -> Timestamp:
    return Timestamp(*divmod(int(ns), 1_000_000_000))


def _pose(p, q_wxyz=None) -> Pose:
    q = _IDENTITY if q_wxyz is None else Quaternion(x=q_wxyz[1], y=q_wxyz[2], z=q_wxyz[3], w=q_wxyz[0])
    return Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=q)


def _color(rgba) -> Color:
    return Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _translation_rotation(T: np.ndarray) -> tuple[Vector3, Quaternion]:  # noqa: N803
    q = rotmat_to_quat(T[:3, :3])
    return (Vector3(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])))  # fmt: skip


def _entity(ns: int, entity_id: str, frame_id: str = WORLD_FRAME, locked: bool = False,
            **shapes) -> SceneEntity:  # fmt: skip
    return SceneEntity(timestamp=_stamp(ns), frame_id=frame_id, id=entity_id, lifetime=Duration(0, 0),
                       frame_locked=locked, **shapes)  # fmt: skip


def object_primitive(spec: dict, p, color: Color) -> dict[str, list]:
    """The SceneEntity field and primitive of a world object (config.ObjectSpec sizes) at `p`."""
    s = spec["size_m"]
    if spec["shape"] == "cylinder":  # radius, height
        size = Vector3(x=2 * s[0], y=2 * s[0], z=s[1])
        return {"cylinders": [CylinderPrimitive(pose=_pose(p), size=size, bottom_scale=1.0, top_scale=1.0,
                                                color=color)]}  # fmt: skip
    if spec["shape"] == "sphere":
        return {"spheres": [SpherePrimitive(pose=_pose(p), size=Vector3(x=2 * s[0], y=2 * s[0], z=2 * s[0]),
                                            color=color)]}  # fmt: skip
    return {"cubes": [CubePrimitive(pose=_pose(p), size=Vector3(x=s[0], y=s[1], z=s[2]), color=color)]}


def _line(points, rgba, thickness: float = 0.02) -> LinePrimitive:
    pts = [Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in points]
    return LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_pose((0, 0, 0)), thickness=thickness,
                         scale_invariant=False, points=pts, color=_color(rgba))


class FoxgloveViews:
    """Writes the native Foxglove topics of one mission into the recorder's foxglove context."""

    def __init__(self, context: Any, metadata: dict[str, Any], start_ns: int):
        self.world = metadata["world"]
        self.platform = metadata["platform"]
        self.objects = {o["name"]: o for o in self.world.get("objects", [])}
        self.mounts = mount_transforms(self.platform)
        self.tf = FrameTransformsChannel(tp.TF, context=context)
        self.calibration = CameraCalibrationChannel(tp.CALIBRATION, context=context)
        self.scene = SceneUpdateChannel(tp.SCENE, context=context)
        self.annotations = ImageAnnotationsChannel(tp.ANNOTATIONS, context=context)
        self.log = LogChannel(tp.LOG, context=context)
        # The mounts' translation and rotation, converted once (the frame tree is sent every tick).
        self._mount_parts = [(k, *_translation_rotation(T)) for k, T in self.mounts.items()]
        self._flown: list[tuple[float, float, float]] = []
        self._piece, self._piece_start_ns = 0, None
        self._person_xy = None
        self.json_topics = frozenset(_HANDLERS)  # the JSON topics that have a view
        self.raw_topics = frozenset({tp.TRUTH_PERSON})  # hot (every tick) and read as is: no JSON round trip
        self.last_ns = start_ns
        self.scene.log(SceneUpdate(entities=self._static(start_ns)), log_time=start_ns)

    def _static(self, ns: int) -> list[SceneEntity]:
        """Room, table, the drone's body and its capture zone."""
        room, table = self.world["room"], self.world["table"]
        (sx, sy), h = room["size_m"], room["height_m"]
        corners = [(-sx / 2, -sy / 2, 0), (sx / 2, -sy / 2, 0), (sx / 2, sy / 2, 0), (-sx / 2, sy / 2, 0)]
        outline = [*corners, corners[0]]
        walls = [_line(outline, (0.6, 0.6, 0.6, 1.0), 0.03), _line([(x, y, h) for x, y, _ in outline],
                                                                   (0.6, 0.6, 0.6, 0.5), 0.02)]  # fmt: skip
        (cx, cy), (tx, ty), th = table["center_m"], table["size_m"], table["height_m"]
        top = CubePrimitive(pose=_pose((cx, cy, th - 0.02)), size=Vector3(x=tx, y=ty, z=0.04),
                            color=_color((0.55, 0.4, 0.25, 1.0)))  # fmt: skip
        zone = self.platform["gripper"]["capture_zone"]
        f0, f1 = zone["forward_m"]
        zone_cube = CubePrimitive(pose=_pose((0.5 * (f0 + f1), 0, 0)),
                                  size=Vector3(x=f1 - f0, y=2 * zone["lateral_m"], z=2 * zone["vertical_m"]),
                                  color=_color((0.1, 0.9, 0.3, 0.35)))  # fmt: skip
        v = self.platform["vehicle"]
        arm, r = float(v["arm_length_m"]), float(v["body_radius_m"])
        body = [CubePrimitive(pose=_pose((0, 0, 0)), size=Vector3(x=2 * arm, y=2 * arm, z=0.05),
                              color=_color((0.2, 0.2, 0.25, 0.9)))]  # fmt: skip
        disc = Vector3(x=r, y=r, z=0.01)
        rotors = [CylinderPrimitive(pose=_pose((ax * arm, ay * arm, 0.03)), size=disc, bottom_scale=1.0,
                                    top_scale=1.0, color=_color((0.3, 0.6, 1.0, 0.6)))
                  for ax in (-1, 1) for ay in (-1, 1)]  # fmt: skip
        return [
            _entity(ns, "room", lines=walls),
            _entity(ns, "table", cubes=[top]),
            _entity(ns, "drone", BASE_FRAME, True, cubes=body, cylinders=rotors),
            _entity(ns, "capture_zone", GRIPPER_FRAME, True, cubes=[zone_cube]),
        ]

    def on_pose(self, p_world, q_wxyz, ns: int) -> None:
        """Every control tick: the frame tree, and the flown path piece by piece."""
        self.last_ns = ns
        stamp = _stamp(ns)
        qw, qx, qy, qz = q_wxyz
        tfs = [FrameTransform(timestamp=stamp, parent_frame_id=WORLD_FRAME, child_frame_id=BASE_FRAME,
                              translation=Vector3(x=p_world[0], y=p_world[1], z=p_world[2]),
                              rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))]  # fmt: skip
        tfs += [FrameTransform(timestamp=stamp, parent_frame_id=BASE_FRAME, child_frame_id=child,
                               translation=tr, rotation=rot)
                for child, tr, rot in self._mount_parts]  # fmt: skip
        self.tf.log(FrameTransforms(transforms=tfs), log_time=ns)
        self._flown.append(tuple(float(x) for x in p_world))
        if self._piece_start_ns is None:
            self._piece_start_ns = ns
        if ns - self._piece_start_ns >= FLOWN_PIECE_S * 1e9:
            self.flush_path(ns)

    def flush_path(self, ns: int) -> None:
        """Send the flown path since the last piece (keeping its last point, so the pieces join)."""
        if len(self._flown) >= 2:
            line = _line(self._flown, (1.0, 0.55, 0.0, 1.0), 0.015)
            self.scene.log(SceneUpdate(entities=[_entity(ns, f"flown_path/{self._piece:04d}", lines=[line])]),
                           log_time=ns)  # fmt: skip
            self._piece += 1
            self._flown = self._flown[-1:]
        self._piece_start_ns = ns

    def on_json(self, topic: str, msg: dict[str, Any], ns: int) -> None:
        """Derive the views of one logged JSON message, if it has any."""
        handler = _HANDLERS.get(topic)
        if handler is not None:
            handler(self, msg, ns)

    def _camera_info(self, m: dict, ns: int) -> None:
        fx, fy, cx, cy = (float(m[k]) for k in ("fx", "fy", "cx", "cy"))
        coeffs = m.get("coeffs")
        model, d = (m.get("distortion"), list(coeffs)) if coeffs else ("plumb_bob", [0.0] * 5)
        self.calibration.log(CameraCalibration(
            timestamp=_stamp(ns), frame_id=CAMERA_FRAME, width=int(m["width"]), height=int(m["height"]),
            distortion_model=str(model), D=[float(x) for x in d], K=[fx, 0, cx, 0, fy, cy, 0, 0, 1],
            R=[1, 0, 0, 0, 1, 0, 0, 0, 1], P=[fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0],
        ), log_time=ns)  # fmt: skip

    def _detections(self, m: dict, ns: int) -> None:
        boxes, texts = [], []
        for d in m.get("detections", []):
            x0, y0, x1, y1 = (float(v) for v in d["box_xyxy"])
            c = _color((0.1, 1.0, 0.2, 1.0) if d.get("label") else (1.0, 0.3, 0.3, 1.0))
            corners = [Point2(x=x0, y=y0), Point2(x=x1, y=y0), Point2(x=x1, y=y1), Point2(x=x0, y=y1)]
            boxes.append(PointsAnnotation(timestamp=_stamp(ns), type=PointsAnnotationType.LineLoop,
                                          points=corners, outline_color=c, thickness=1.5))
            text = f"{d.get('label') or d.get('query')} {float(d.get('score', 0)):.2f}"
            texts.append(TextAnnotation(timestamp=_stamp(ns), position=Point2(x=x0, y=max(y0 - 2.0, 8.0)),
                                        text=text, font_size=9.0, text_color=c,
                                        background_color=_color((0, 0, 0, 0.5))))  # fmt: skip
        self.annotations.log(ImageAnnotations(points=boxes, texts=texts), log_time=ns)

    def _objects(self, m: dict, ns: int) -> None:
        ents = []
        for name, p in m.get("objects", {}).items():
            spec = self.objects.get(name, {"shape": "sphere", "size_m": [0.03], "rgba": [0.6, 0.6, 0.6, 1.0]})
            label = TextPrimitive(pose=_pose((p[0], p[1], p[2] + 0.12)), billboard=True, font_size=14.0,
                                  scale_invariant=True, color=_color((1, 1, 1, 1)), text=name)  # fmt: skip
            ents.append(_entity(ns, f"object/{name}", texts=[label],
                                **object_primitive(spec, p, _color(spec["rgba"]))))  # fmt: skip
        self.scene.log(SceneUpdate(entities=ents), log_time=ns)

    def _person(self, m: dict, ns: int) -> None:
        pts = [k for k in m.get("keypoints_world") or [] if k is not None and None not in k]
        ball = Vector3(x=0.06, y=0.06, z=0.06)
        cyan = _color((0.2, 0.9, 0.9, 1.0))
        prims: dict[str, list] = {"spheres": [SpherePrimitive(pose=_pose(k), size=ball, color=cyan)
                                              for k in pts]}  # fmt: skip
        if self._person_xy is not None:
            x, y = self._person_xy
            body = Vector3(x=0.4, y=0.4, z=1.7)
            prims["cylinders"] = [CylinderPrimitive(pose=_pose((x, y, 0.85)), size=body, bottom_scale=1.0,
                                                    top_scale=1.0, color=_color((0.9, 0.75, 0.6, 0.35)))]
        self.scene.log(SceneUpdate(entities=[_entity(ns, "person", **prims)]), log_time=ns)

    def _truth_person(self, m: dict, ns: int) -> None:
        p = m.get("p_xy")  # the message as logged (numpy allowed): drawn with the next keypoints
        self._person_xy = None if p is None else (float(p[0]), float(p[1]))

    def _path(self, m: dict, ns: int) -> None:
        line = _line(m["waypoints"], (0.2, 0.5, 1.0, 1.0), 0.02)
        self.scene.log(SceneUpdate(entities=[_entity(ns, f"planned_path/{m.get('leg', '')}", lines=[line])]),
                       log_time=ns)  # fmt: skip

    def _state(self, m: dict, ns: int) -> None:
        self.log.log(Log(timestamp=_stamp(ns), level=LogLevel.Info, name="mission.state",
                         message=f"{m.get('from')} -> {m.get('to')} ({m.get('event')})", file="", line=0),
                     log_time=ns)  # fmt: skip

    def _event(self, m: dict, ns: int) -> None:
        kind = str(m.get("kind", "event"))
        level = LogLevel.Warning if any(w in kind for w in WARN_EVENTS) else LogLevel.Info
        rest = {k: v for k, v in m.items() if k != "kind"}
        self.log.log(Log(timestamp=_stamp(ns), level=level, name="mission.event",
                         message=f"{kind} {json.dumps(rest, default=str)}", file="", line=0), log_time=ns)


_HANDLERS = {
    tp.CAMERA_INFO: FoxgloveViews._camera_info,
    tp.DETECTIONS: FoxgloveViews._detections,
    tp.TRUTH_OBJECTS: FoxgloveViews._objects,
    tp.TRUTH_KEYPOINTS: FoxgloveViews._person,
    tp.TRUTH_PERSON: FoxgloveViews._truth_person,
    tp.PLANNED_PATH: FoxgloveViews._path,
    tp.STATE: FoxgloveViews._state,
    tp.EVENT: FoxgloveViews._event,
}
