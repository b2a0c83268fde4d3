"""The shapes of the messages replay reads, checked once as a log is opened: a message that does not
decode, or not into the fields replay reads, is dropped and reported as a gap, never a crash.

    gaps = drop_malformed(log)     # {"/mission/state": 3, ...}; log.messages keeps the good ones

A log written by `dronevla run` has none; a damaged or hostile one may have any number.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from dronevla_cli.record import metrics as log_metrics
from dronevla_cli.record.reader import ImageMessage, MissionLog


def _num(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _vec(x: Any, n: int) -> bool:
    return isinstance(x, list) and len(x) == n and all(_num(v) for v in x)


def _opt_str(x: Any) -> bool:
    return x is None or isinstance(x, str)


def _state(m: dict) -> bool:
    return isinstance(m.get("to"), str) and _opt_str(m.get("event"))


def _event(m: dict) -> bool:
    kind = m.get("kind")
    if kind in ("target_located", "released"):
        return _vec(m.get("p_world"), 3) and (kind != "released" or _num(m.get("yaw", 0.0)))
    if kind == "task_queue":
        return isinstance(m.get("tasks"), list) and all(isinstance(t, dict) for t in m["tasks"])
    return isinstance(m.get("seen", []), list)


def _path(m: dict) -> bool:
    w = m.get("waypoints")
    return isinstance(m.get("leg"), str) and isinstance(w, list) and bool(w) and all(_vec(p, 3) for p in w)


def _telemetry(m: dict) -> bool:
    return _vec(m.get("p_world"), 3) and _opt_str(m.get("leg")) and isinstance(m.get("state", ""), str)


def _person(m: dict) -> bool:
    return _vec(m.get("p_xy"), 2) and _num(m.get("yaw", 0.0))


def _detections(m: dict) -> bool:
    dets = m.get("detections", [])
    return isinstance(dets, list) and all(
        isinstance(d, dict) and _vec(d.get("box_xyxy"), 4) and _num(d.get("score", 0.0)) for d in dets
    )


def _objects(m: dict) -> bool:
    objs = m.get("objects")
    return isinstance(objs, dict) and all(_vec(p, 3) for p in objs.values())


def _pose(m: dict) -> bool:
    pose = m.get("pose")
    if not isinstance(pose, dict):
        return False
    p, q = pose.get("position"), pose.get("orientation")
    return (isinstance(p, dict) and isinstance(q, dict) and all(_num(p.get(k)) for k in "xyz")
            and all(_num(q.get(k)) for k in "wxyz"))  # fmt: skip


CHECKS: dict[str, Callable[[dict], bool]] = {
    "/mission/state": _state,
    log_metrics.EVENT: _event,
    log_metrics.PATH: _path,
    log_metrics.TELEMETRY: _telemetry,
    log_metrics.TRUTH_PERSON: _person,
    log_metrics.TRUTH_HANDOVER: _person,
    log_metrics.TRUTH_TARGET: lambda m: m.get("p_world") is None or _vec(m.get("p_world"), 3),
    log_metrics.TRUTH_GRASP: lambda m: _opt_str(m.get("command")) and _opt_str(m.get("vla_command")),
    "/perception/detections": _detections,
    "/truth/objects": _objects,
    "/vehicle/pose": _pose,
    "/mission/summary": lambda m: isinstance(m.get("outcome"), str) and isinstance(m.get("reason", ""), str),
}
IMAGE_TOPICS = ("/camera/rgb", "/camera/depth")
METADATA_MAPPINGS = ("mission", "platform", "world")


def _ok(topic: str, msg: Any) -> bool:
    if topic in IMAGE_TOPICS:
        return isinstance(msg, ImageMessage)
    if isinstance(msg, bytes | bytearray):
        return topic not in CHECKS  # raw bytes are what a topic of unknown encoding holds
    check = CHECKS.get(topic)
    return check is None or (isinstance(msg, dict) and check(msg))


def drop_malformed(log: MissionLog) -> dict[str, int]:
    """Remove, topic by topic, the messages replay cannot read; return how many went from each."""
    gaps: dict[str, int] = {}
    for topic, msgs in log.messages.items():
        good = [(t, m) for t, m in msgs if _num(t) and _ok(topic, m)]
        if len(good) != len(msgs):
            gaps[topic] = len(msgs) - len(good)
            log.messages[topic] = good
    if not isinstance(log.metadata, dict):
        log.metadata = {}
        gaps["(metadata)"] = 1
    for key in METADATA_MAPPINGS:
        if not isinstance(log.metadata.get(key, {}), dict):
            log.metadata[key] = {}
            gaps[f"(metadata {key})"] = 1
    return gaps
