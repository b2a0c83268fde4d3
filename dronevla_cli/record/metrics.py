"""Mission metrics, computed from the messages the mission log records, and only from them.

The runner feeds `MissionMetrics` the very messages it logs, at the moment it logs them; replay
feeds it the same messages read back from the file. JSON round-trips floats exactly, so both give
the same numbers.

Tracking error is measured the paper's way: the distance from the vehicle's true position (the
simulator's truth, as the paper's Vicon) to where the time-parameterised reference trajectory says
it should be at that instant (the setpoint the leg's follower sent that tick), sampled at the
control rate over the transit legs only: the paper's figures (max 0.164 m, mean 0.070 m, RMSE
0.084 m) are for the home->object and object->human trajectories (and we add the return leg).
Cross-track error is the distance from the true position to the planned polyline (how far off the
path, ignoring where along it): not the paper's figure. State-estimation error is the distance from
the telemetry's estimate to the truth in flight. Handover error is the vehicle's true position at
the release against the ideal pose in front of the person's true pose. Clearance is the horizontal
distance from the drone to the person's axis, from the simulator's ground truth, outside the
handover phase (inside it, reported separately). Without truth (a real flight) the telemetry stands
in for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dronevla_cli.record import topics as _topics

PAPER_TRACKING_M = {"max": 0.164, "mean": 0.070, "rmse": 0.084}

# Topics the metrics read (named in one place, topics.py; other modules read them from here too).
TELEMETRY = _topics.TELEMETRY
TRUTH_PERSON = _topics.TRUTH_PERSON
TRUTH_BYSTANDER = _topics.TRUTH_BYSTANDER
TRUTH_VEHICLE = _topics.TRUTH_VEHICLE
SETPOINT = _topics.SETPOINT
PATH = _topics.PLANNED_PATH
EVENT = _topics.EVENT
TRUTH_TARGET = _topics.TRUTH_TARGET
TRUTH_HANDOVER = _topics.TRUTH_HANDOVER
GRASP_DECISION = _topics.GRASP_DECISION
TRUTH_GRASP = _topics.TRUTH_GRASP


def distance_to_polyline(p: np.ndarray, waypoints: np.ndarray) -> float:
    """Shortest distance (m) from point p (3,) to the polyline through `waypoints` (N, 3)."""
    pts = np.asarray(waypoints, dtype=float)
    p = np.asarray(p, dtype=float)
    if len(pts) == 1:
        return float(np.linalg.norm(p - pts[0]))
    a, b = pts[:-1], pts[1:]
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(denom > 0, denom, 1.0), 0.0, 1.0)
    closest = a + s[:, None] * ab
    return float(np.min(np.linalg.norm(closest - p, axis=1)))


def error_stats(errors: list[float] | np.ndarray) -> dict[str, float | int | None]:
    e = np.asarray(errors, dtype=float)
    if e.size == 0:
        return {"max": None, "mean": None, "rmse": None, "n": 0}
    return {
        "max": float(e.max()),
        "mean": float(e.mean()),
        "rmse": float(math.sqrt(np.mean(e * e))),
        "n": int(e.size),
    }


def handover_target(
    person_xy, facing_yaw: float, distance_m: float, chest_height_m: float
) -> tuple[np.ndarray, float]:
    """The paper's handover pose for a person (same formula as perception.human.handover_pose)."""
    from dronevla_cli.perception.human import handover_pose

    return handover_pose(np.asarray(person_xy, dtype=float), float(facing_yaw), distance_m, chest_height_m)


@dataclass
class MissionMetrics:
    """The metrics of `dronevla run --json`, accumulated from log messages."""

    handover_distance_m: float = 0.7
    chest_height_m: float = 1.15
    tracking: dict[str, list[float]] = field(default_factory=dict)  # leg -> errors against the reference
    cross_track: dict[str, list[float]] = field(default_factory=dict)  # leg -> distances to the path
    estimation: list[float] = field(default_factory=list)  # |estimate - truth| per tick in flight
    min_clearance_m: float = math.inf
    min_clearance_handover_m: float = math.inf
    collisions: int = 0
    grasp_attempts: int = 0
    clamps: int = 0
    _paths: dict[str, np.ndarray] = field(default_factory=dict)
    _target_estimate: np.ndarray | None = None
    _target_truth: np.ndarray | None = None
    target_answers_query: bool | None = None  # the located target is what was asked for (sim truth)
    _release: dict | None = None
    _person_at_release: dict | None = None
    first_close_in_zone: bool | None = None  # the first Close the gripper acted on: target truly in the zone?
    first_vla_close_in_zone: bool | None = None  # the learned policy's first Close, vetoed or not
    grasp_vetoes: int = 0

    @classmethod
    def for_mission(cls, mission: dict) -> MissionMetrics:
        """From a mission spec as logged (its `handover` section sets the ideal handover pose)."""
        h = mission.get("handover") if isinstance(mission, dict) else None
        h = h if isinstance(h, dict) else {}  # a damaged log's metadata: the defaults

        def num(key: str, default: float) -> float:
            v = h.get(key, default)
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            return float(v) if ok else default

        return cls(handover_distance_m=num("distance_m", 0.7), chest_height_m=num("chest_height_m", 1.15))

    def on_message(self, topic: str, msg: dict) -> None:
        """Take one non-tick message (paths, events, truth snapshots)."""
        if topic == PATH:
            self._paths[msg["leg"]] = np.asarray(msg["waypoints"], dtype=float)
        elif topic == EVENT:
            kind = msg.get("kind")
            if kind == "collision":
                self.collisions += 1
            elif kind == "gripper" and msg.get("command") == "close":
                self.grasp_attempts += 1
            elif kind == "setpoint_clamped":
                self.clamps += 1
            elif kind == "target_located":
                self._target_estimate = np.asarray(msg["p_world"], dtype=float)
            elif kind == "released" and msg.get("where") == "person":
                self._release = msg
        elif topic == TRUTH_TARGET:
            if msg.get("p_world") is not None:
                self._target_truth = np.asarray(msg["p_world"], dtype=float)
            self.target_answers_query = msg.get("answers_query")
        elif topic == TRUTH_HANDOVER:
            self._person_at_release = msg
        elif topic == TRUTH_GRASP:
            if msg.get("command") == "close" and self.first_close_in_zone is None:
                self.first_close_in_zone = bool(msg["in_zone"])
            if msg.get("vla_command") == "close" and self.first_vla_close_in_zone is None:
                self.first_vla_close_in_zone = bool(msg["in_zone"])
            self.grasp_vetoes += int(bool(msg.get("veto")))

    def on_tick(self, telemetry: dict, person_truth: dict | None, vehicle_truth: dict | None = None,
                p_reference: object | None = None) -> None:  # fmt: skip
        """One control tick: the vehicle's telemetry (with the mission's state and leg), the person's and
        the vehicle's truth, and the reference position sent that tick (None: none was)."""
        p_est = np.asarray(telemetry["p_world"], dtype=float)
        p = p_est if vehicle_truth is None else np.asarray(vehicle_truth["p_world"], dtype=float)
        leg = telemetry.get("leg")
        if leg is not None and leg in self._paths:
            self.cross_track.setdefault(leg, []).append(distance_to_polyline(p, self._paths[leg]))
            if p_reference is not None:
                ref = np.asarray(p_reference, dtype=float)
                self.tracking.setdefault(leg, []).append(float(np.linalg.norm(p - ref)))
        if vehicle_truth is not None and not telemetry.get("landed", False):
            self.estimation.append(float(np.linalg.norm(p_est - p)))
        if person_truth is not None and not telemetry.get("landed", False):
            d = float(math.hypot(p[0] - person_truth["p_xy"][0], p[1] - person_truth["p_xy"][1]))
            if str(telemetry.get("state", "")).startswith("handover_"):
                self.min_clearance_handover_m = min(self.min_clearance_handover_m, d)
            else:
                self.min_clearance_m = min(self.min_clearance_m, d)

    def _handover_errors(self) -> dict[str, float | None]:
        """The release pose against the paper's, in front of the person (`handover_error_m`, the paper's
        figure) and against the same pose turned round the person to the bearing the drone handed over at
        (`handover_error_at_bearing_m`: where a wall leaves no room in front, the mission hands over at a
        bearing 15-60 degrees round them, and the first error would score that choice as a miss)."""
        keys = ("handover_error_m", "handover_yaw_error_deg", "handover_bearing_deg",
                "handover_error_at_bearing_m", "handover_yaw_error_at_bearing_deg")  # fmt: skip
        out: dict[str, float | None] = dict.fromkeys(keys)
        if self._release is None or self._person_at_release is None:
            return out
        truth = self._person_at_release  # and the vehicle's true pose there, where the log has it
        p_rel = np.asarray(truth.get("drone_p_world", self._release["p_world"]), dtype=float)
        yaw_rel = float(truth.get("drone_yaw", self._release["yaw"]))
        person_xy, facing = np.asarray(truth["p_xy"], dtype=float), float(truth["yaw"])
        to_drone = p_rel[:2] - person_xy
        bearing = math.atan2(to_drone[1], to_drone[0]) - facing
        bearing = math.atan2(math.sin(bearing), math.cos(bearing))
        for suffix, yaw in (("", facing), ("_at_bearing", facing + bearing)):
            ideal, yaw_ideal = handover_target(person_xy, yaw, self.handover_distance_m, self.chest_height_m)
            out[f"handover_error{suffix}_m"] = float(np.linalg.norm(p_rel - ideal))
            dyaw = math.atan2(math.sin(yaw_rel - yaw_ideal), math.cos(yaw_rel - yaw_ideal))
            out[f"handover_yaw_error{suffix}_deg"] = abs(math.degrees(dyaw))
        out["handover_bearing_deg"] = math.degrees(bearing)
        return out

    def as_dict(self) -> dict:
        overall = error_stats([e for errs in self.tracking.values() for e in errs])
        cross = error_stats([e for errs in self.cross_track.values() for e in errs])
        est = error_stats(self.estimation)

        def finite(x: float) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        loc = None
        if self._target_estimate is not None and self._target_truth is not None:
            loc = float(np.linalg.norm(self._target_estimate - self._target_truth))
        handover = self._handover_errors()
        return {
            "tracking_error_max_m": overall["max"],
            "tracking_error_mean_m": overall["mean"],
            "tracking_error_rmse_m": overall["rmse"],
            "tracking_samples": overall["n"],
            "tracking_by_leg": {leg: error_stats(errs) for leg, errs in self.tracking.items()},
            "cross_track_error_max_m": cross["max"],
            "cross_track_error_mean_m": cross["mean"],
            "cross_track_error_rmse_m": cross["rmse"],
            "cross_track_samples": cross["n"],
            "cross_track_by_leg": {leg: error_stats(errs) for leg, errs in self.cross_track.items()},
            "state_estimation_error_m": est["mean"],
            "state_estimation_error_max_m": est["max"],
            "localization_error_m": loc,
            "target_answers_query": self.target_answers_query,
            "min_human_clearance_m": finite(self.min_clearance_m),
            "min_human_clearance_handover_m": finite(self.min_clearance_handover_m),
            **handover,
            "collisions": self.collisions,
            "grasp_attempts": self.grasp_attempts,
            "setpoint_clamps": self.clamps,
            "first_close_in_zone": self.first_close_in_zone,
            "first_vla_close_in_zone": self.first_vla_close_in_zone,
            "grasp_vetoes": self.grasp_vetoes,
        }


class MetricsCapture:
    """A mission observer: MissionMetrics fed the messages the mission logs, as it logs them.

    With `person_truth` (a simulated flight) a tick's telemetry is scored when the person's truth
    for that tick arrives; without (a real flight) at once, with no clearance measured."""

    def __init__(self, metrics: MissionMetrics, person_truth: bool) -> None:
        self.metrics, self.person_truth = metrics, person_truth
        self._telemetry: dict | None = None
        self._reference: object | None = None  # the position sent this tick (the reference at t)
        self._vehicle: dict | None = None
        self._landed = False  # this tick's telemetry said landed (the bystander's truth follows it)

    def on_start(self, t: float, log: object) -> None:
        pass

    def on_tick(self, t: float, state: str, telemetry: object, setpoint: object | None) -> None:
        # A position setpoint (not a velocity command) is the reference trajectory's point for this tick.
        self._reference = getattr(setpoint, "p_world", None)
        if not self.person_truth and self._telemetry is not None:
            self.metrics.on_tick(self._telemetry, None, None, self._reference)
            self._telemetry = None

    def on_message(self, topic: str, msg: dict, t: float) -> None:
        if topic == TELEMETRY:
            self._telemetry, self._vehicle, self._reference = msg, None, None
        elif topic == TRUTH_VEHICLE:
            self._vehicle = msg
        elif topic == TRUTH_PERSON and self._telemetry is not None:
            self._landed = bool(self._telemetry.get("landed", False))
            self.metrics.on_tick(self._telemetry, msg, self._vehicle, self._reference)
            self._telemetry = None
        elif topic == TRUTH_BYSTANDER and self._vehicle is not None and not self._landed:
            # A second person, after the person's truth of the same tick: kept clear of always.
            p, q = self._vehicle["p_world"], msg["p_xy"]
            d = float(math.hypot(p[0] - q[0], p[1] - q[1]))
            self.metrics.min_clearance_m = min(self.metrics.min_clearance_m, d)
        else:
            self.metrics.on_message(topic, msg)

    def on_finish(self, t: float, final: object) -> dict:
        return {"metrics": self.metrics.as_dict()}
