"""Field-level JSON schemas of the log's JSON topics, stored with each channel so Foxglove and other
readers know every field (its type, unit and meaning) without decoding by hand.

    from dronevla_cli.record.schemas import json_schema
    json_schema("/vehicle/telemetry")["properties"]["battery_frac"]

Numbers may be null where the recorder wrote a non-finite float. Topics not listed get the generic
object schema. `tests/record/test_foxglove_log.py` validates every message of a real log against these.
"""

from __future__ import annotations

from typing import Any

from dronevla_cli.record import topics as tp

_NUM = ["number", "null"]


def _num(desc: str) -> dict:
    return {"type": _NUM, "description": desc}


def _vec(n: int, desc: str) -> dict:
    return {"type": ["array", "null"], "items": {"type": _NUM}, "minItems": n, "maxItems": n,
            "description": desc}  # fmt: skip


def _str(desc: str, nullable: bool = False) -> dict:
    return {"type": ["string", "null"] if nullable else "string", "description": desc}


def _bool(desc: str, nullable: bool = False) -> dict:
    return {"type": ["boolean", "null"] if nullable else "boolean", "description": desc}


def _obj(title: str, desc: str, props: dict, required: list[str] | None = None, extra: bool = True) -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "description": desc,
            "type": "object", "properties": props, "required": required or [],
            "additionalProperties": extra}  # fmt: skip


def _points(n: int, desc: str) -> dict:
    return {"type": ["array", "null"], "items": _vec(n, "one point"), "description": desc}


_DETECTION = {
    "type": "object",
    "properties": {
        "box_xyxy": _vec(4, "box in image pixels: x_min, y_min, x_max, y_max"),
        "score": _num("detector confidence, 0..1"),
        "label": _str("the object the box was matched to"),
        "query": _str("the text query that found it"),
    },
}

SCHEMAS: dict[str, dict[str, Any]] = {
    tp.TELEMETRY: _obj("dronevla.Telemetry", "Vehicle state each control tick", {
        "p_world": _vec(3, "position in the world frame (m, z up)"),
        "v_world": _vec(3, "velocity in the world frame (m/s)"), "yaw": _num("heading (rad, ENU)"),
        "armed": _bool("motors armed"), "mode": _str("autopilot mode"), "landed": _bool("on the ground"),
        "battery_frac": _num("battery remaining, 0..1"), "link_age_s": _num("age of the last telemetry (s)"),
        "gripper_closed": _bool("gripper closed"), "state": _str("mission state"),
        "leg": _str("transit leg being flown", nullable=True),
    }, ["p_world", "state"]),  # fmt: skip
    tp.SETPOINT: _obj("dronevla.Setpoint", "The setpoint sent to the vehicle (after the geofence clamp)", {
        "mode": {"type": "string", "enum": ["position", "velocity"], "description": "what is commanded"},
        "p_world": _vec(3, "position target (m)"),
        "v_world": _vec(3, "velocity feed-forward or target (m/s)"),
        "yaw": _num("yaw target (rad)"), "yaw_rate": _num("yaw rate target (rad/s)"),
        "clamped": _bool("the geofence moved the requested position"),
    }, ["mode"]),  # fmt: skip
    tp.CAMERA_INFO: _obj("dronevla.CameraInfo", "Intrinsics and pose of the camera for this frame", {
        "width": {"type": "integer"}, "height": {"type": "integer"}, "fx": _num("focal length x (px)"),
        "fy": _num("focal length y (px)"), "cx": _num("principal point x (px)"),
        "cy": _num("principal point y (px)"),
        "T_world_cam": {"type": "array", "items": _vec(4, "row"), "minItems": 4, "maxItems": 4,
                        "description": "4x4 world pose of the optical frame (x right, y down, z ahead)"},
        "distortion": _str("lens model of a real camera"),
        "coeffs": {"type": "array", "items": {"type": _NUM}},
    }, ["width", "height", "fx", "fy", "cx", "cy", "T_world_cam"]),  # fmt: skip
    tp.DETECTIONS: _obj("dronevla.Detections", "Open-vocabulary detections on the camera frame", {
        "detections": {"type": "array", "items": _DETECTION},
        "calls": {"type": "array", "items": {"type": "object", "properties": {
            "queries": {"type": "array", "items": {"type": "string"}},
            "detections": {"type": "array", "items": _DETECTION}}}},
    }, ["detections"]),  # fmt: skip
    tp.HUMAN: _obj("dronevla.Human", "The person's pose estimate on the camera frame", {
        "keypoints_world": _points(3, "body keypoints in the world (m); null where not seen"),
        "keypoints_px": _points(2, "the same keypoints in image pixels"),
        "visibility": {"type": "array", "items": {"type": _NUM}, "description": "per keypoint, 0..1"},
        "estimate_xy": _vec(2, "fused person position on the floor (m)"),
        "facing_yaw": _num("fused heading the person faces (rad)"),
    }),  # fmt: skip
    tp.PLANNED_PATH: _obj("dronevla.Path", "A planned collision-free path for one leg", {
        "leg": _str("which leg"), "waypoints": _points(3, "waypoints in the world (m)"),
        "length_m": _num("path length (m)"),
    }, ["waypoints"]),  # fmt: skip
    tp.GRASP_DECISION: _obj("dronevla.GraspDecision", "The grasp policy's decision on a frame", {
        "frame_t": _num("mission time of the frame (s)"),
        "command": {"type": "string", "enum": ["open", "close"]}, "confidence": _num("0..1"),
        "reason": _str("why"), "box_xyxy": _vec(4, "the target's box (px)"), "label": _str("target"),
        "score": _num("detection score"), "query": _str("the prompt's object phrase"),
    }, ["command"]),  # fmt: skip
    tp.TRUTH_GRASP: _obj("dronevla.TruthGrasp", "Simulator truth at a grasp decision", {
        "frame_t": _num("mission time of the frame (s)"), "label": _str("target"),
        "command": _str("the decision"), "vla_command": _str("the learned policy's own decision", True),
        "veto": _str("why geometry vetoed a Close", True), "in_zone": _bool("target inside the capture zone"),
        "margin_m": _num("target inside the capture zone by (m, < 0 outside)"),
    }),  # fmt: skip
    tp.TRUTH_OBJECTS: _obj("dronevla.TruthObjects", "Simulator truth: every object's position", {
        "objects": {"type": "object", "additionalProperties": _vec(3, "position (m)")},
        "held": _str("the object in the gripper", nullable=True),
    }, ["objects"]),  # fmt: skip
    tp.TRUTH_PERSON: _obj("dronevla.TruthPerson", "Simulator truth: the person on the floor", {
        "p_xy": _vec(2, "position (m)"), "yaw": _num("heading (rad)")}, ["p_xy"]),
    tp.TRUTH_VEHICLE: _obj("dronevla.TruthVehicle", "Simulator truth: the vehicle (telemetry has its estimate)", {
        "p_world": _vec(3, "position (m)"), "yaw": _num("heading (rad)")}, ["p_world"]),
    tp.TRUTH_KEYPOINTS: _obj("dronevla.TruthKeypoints", "Simulator truth: the person's body keypoints", {
        "keypoints_world": _points(3, "keypoints in the world (m)")}, ["keypoints_world"]),
    tp.TRUTH_TARGET: _obj("dronevla.TruthTarget", "Simulator truth: the named object", {
        "label": _str("object"), "p_world": _vec(3, "position (m)")}),
    tp.TRUTH_HANDOVER: _obj("dronevla.TruthHandover", "Simulator truth: the person at the handover", {
        "p_xy": _vec(2, "position (m)"), "yaw": _num("heading (rad)"),
        "drone_p_world": _vec(3, "the vehicle's true position (m)"), "drone_yaw": _num("its heading (rad)")}),
    tp.STATE: _obj("dronevla.StateChange", "A transition of the mission's state machine", {
        "from": _str("state left", nullable=True), "to": _str("state entered"), "event": _str("trigger"),
        "source": _str("who fired it")}, ["to"]),  # fmt: skip
    tp.EVENT: _obj("dronevla.MissionEvent", "A mission event; other fields depend on the kind",
                  {"kind": _str("what happened"), "state": _str("mission state at the time")}, ["kind"]),
    tp.METRICS: _obj("dronevla.Metrics", "The mission's metrics, at its end", {
        "tracking_error_max_m": _num("m"), "tracking_error_mean_m": _num("m"),
        "tracking_error_rmse_m": _num("m"),
        "cross_track_error_max_m": _num("m"), "cross_track_error_mean_m": _num("m"),
        "cross_track_error_rmse_m": _num("m"),
        "state_estimation_error_m": _num("m, mean"), "state_estimation_error_max_m": _num("m"),
        "localization_error_m": _num("m"),
        "target_answers_query": {"type": ["boolean", "null"],
                                 "description": "the target is what was asked for (sim truth)"},
        "min_human_clearance_m": _num("m"), "handover_error_m": _num("m"),
        "handover_yaw_error_deg": _num("deg"),
        "handover_bearing_deg": _num("deg round the person from their facing"),
        "handover_error_at_bearing_m": _num("m, against the handover pose at that bearing"),
        "handover_yaw_error_at_bearing_deg": _num("deg"), "collisions": {"type": "integer"},
        "grasp_attempts": {"type": "integer"}}),  # fmt: skip
    tp.SUMMARY: _obj("dronevla.Summary", "The mission's result", {
        "outcome": _str("delivered, or why not"), "success": _bool("delivered"),
        "seed": {"type": ["integer", "null"]},
        "prompt": _str("the operator's words"), "sim_time_s": _num("s"),
        "realtime_factor": _num("sim s per wall s"),
    }, ["outcome", "success"]),  # fmt: skip
}
GENERIC = {"type": "object", "title": "dronevla.JsonMessage"}


def json_schema(topic: str) -> dict[str, Any]:
    """The JSON schema stored with `topic`'s channel."""
    return SCHEMAS.get(topic, GENERIC)
