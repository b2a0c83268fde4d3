"""The observers a backend attaches: the simulator's ground truth and the safety invariants.

Ground truth is for metrics and replay only, never for decisions: it goes into the log (`/truth/*`),
where the metrics capture (`record.metrics.MetricsCapture`) reads it like any other message.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from dronevla_cli.backends.base import MissionLog, Observer
from dronevla_cli.backends.invariants import InvariantChecker
from dronevla_cli.config import MissionSpec, WorldSpec
from dronevla_cli.geometry import Geofence
from dronevla_cli.perception.oracle import query_matches
from dronevla_cli.record import topics as T  # noqa: N812 - the project's name for it
from dronevla_cli.record.metrics import MetricsCapture, MissionMetrics
from dronevla_cli.types import Telemetry

if TYPE_CHECKING:
    from dronevla_cli.backends.base import Backend
    from dronevla_cli.sim.simulation import Simulation

TRUTH_HZ = 10.0
TRACK_MATCH_M = 0.3  # a located track further than this from every object was a false positive
TRUTH_OBJECTS_EVERY_FRAMES = 5  # the objects' truth: on every fifth camera frame's truth tick


class _Quiet:
    """The observer methods that do nothing."""

    def on_start(self, t: float, log: MissionLog) -> None:
        pass

    def on_tick(self, t: float, state: str, telemetry: Telemetry, setpoint: object | None) -> None:
        pass

    def on_message(self, topic: str, msg: dict[str, Any], t: float) -> None:
        pass

    def on_finish(self, t: float, final: Telemetry) -> dict[str, Any]:
        return {}


class GroundTruth(_Quiet):
    """The simulator's truth into the log: the vehicle and the person every tick, keypoints and objects
    at TRUTH_HZ, the target when the mission locates one, the person (and the vehicle) at a release, the
    capture zone at each grasp decision, and each collision as an event."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self._log: MissionLog | None = None
        self._frames = 0
        self._next_truth_t = 0.0
        self._collisions_seen = 0
        self._target: str | None = None  # the label the mission last located
        self._target_logged: str | None = None  # whose truth was logged (a task queue has several)

    @property
    def log(self) -> MissionLog:
        assert self._log is not None, "on_start first"
        return self._log

    def _objects(self) -> dict[str, Any]:
        return {n: self.sim.object_position(n) for n in self.sim.object_names}

    def on_start(self, t: float, log: MissionLog) -> None:
        self._log = log
        log.log(T.TRUTH_OBJECTS, {"objects": self._objects()})

    def on_message(self, topic: str, msg: dict[str, Any], t: float) -> None:
        if topic == T.CAMERA_INFO:
            self._frames += 1
        elif topic == T.GRASP_DECISION:
            self._grasp_truth(msg)
        elif topic == T.EVENT and msg.get("kind") == "target_located":
            self._target_truth(self._truth_name(msg["label"], msg.get("p_world")), msg.get("query"))
        elif topic == T.EVENT and msg.get("kind") == "released" and msg.get("where") == "person":
            sim, drone = self.sim, self.sim.drone_state()  # the vehicle truly there (telemetry: believed)
            self.log.log(T.TRUTH_HANDOVER, {"p_xy": np.asarray(sim.person_position(), dtype=float),
                                            "yaw": float(sim.person_yaw()), "drone_p_world": drone.p_world,
                                            "drone_yaw": float(drone.yaw_rad)})  # fmt: skip

    def _truth_name(self, label: str, p_world: Any) -> str:
        """The simulated object a located target is: its name, or for a track of views associated by
        position ("red_cup#3") the object nearest its estimate within TRACK_MATCH_M (else the label)."""
        if label in self.sim.object_names or p_world is None:
            return label
        p = np.asarray(p_world, dtype=float)
        gap, name = min((float(np.linalg.norm(np.asarray(self.sim.object_position(n)) - p)), n)
                        for n in self.sim.object_names)  # fmt: skip
        return name if gap <= TRACK_MATCH_M else label

    def _target_truth(self, label: str, query: str | None = None) -> None:
        """The truth of the object the mission located as its target: where it is, and whether it is what
        was asked for (`answers_query`, by the detector's own matching rule on the world's description: a
        track named after a confused first view, "white_bowl#12" for the red cup, still answers "red cup")."""
        self._target = label
        if self._target_logged == label or not label:
            return
        self._target_logged = label
        if label not in self.sim.object_names:  # the mission took a false positive for the target
            self.log.log(T.TRUTH_TARGET, {"label": label, "p_world": None, "exists": False,
                                          "answers_query": False if query else None})  # fmt: skip
            return
        self.log.log(T.TRUTH_TARGET, {"label": label, "p_world": np.asarray(self.sim.object_position(label),
                                                                            dtype=float),
                                      "answers_query": self._answers(label, query)})  # fmt: skip

    def _answers(self, name: str, query: str | None) -> bool | None:
        """Whether the world's object `name` answers `query` (None: no query, or no such object described)."""
        spec = next((o for o in self.sim.world.objects if o.name == name), None)
        if query is None or spec is None:
            return None
        return query_matches(query, spec.info())

    def _grasp_truth(self, decision: dict[str, Any]) -> None:
        """Whether the target really was in the capture zone when the grasp policy decided."""
        sim, label = self.sim, self._target
        known = label if label is not None and label in sim.object_names else None
        self.log.log(T.TRUTH_GRASP, {
            "frame_t": decision["frame_t"], "label": label, "command": decision["command"],
            "vla_command": decision.get("vla_command"), "veto": decision.get("veto"),
            "in_zone": bool(known is not None and sim.capture_zone_contains(known)),
            "margin_m": sim.capture_margin_m(known) if known is not None else None})  # fmt: skip

    def on_tick(self, t: float, state: str, telemetry: Telemetry, setpoint: object | None) -> None:
        sim, log = self.sim, self.log
        drone = sim.drone_state()  # before the person's truth: the metrics score a tick on that one
        log.log(T.TRUTH_VEHICLE, {"p_world": drone.p_world, "yaw": float(drone.yaw_rad)})
        log.log(T.TRUTH_PERSON, {"p_xy": np.asarray(sim.person_position(), dtype=float),
                                 "yaw": float(sim.person_yaw())})  # fmt: skip
        bystander = _bystander_xy(sim)
        if bystander is not None:
            log.log(T.TRUTH_BYSTANDER, {"p_xy": bystander})
        if t + 1e-9 >= self._next_truth_t:
            self._next_truth_t = t + 1.0 / TRUTH_HZ
            log.log(T.TRUTH_KEYPOINTS, {"keypoints_world": sim.person_keypoints_world()})
            if self._frames % TRUTH_OBJECTS_EVERY_FRAMES == 0:
                log.log(T.TRUTH_OBJECTS, {"objects": self._objects(), "held": sim.held_object()})
        collisions = sim.collisions
        for c in collisions[self._collisions_seen :]:
            log.log_event("collision", **(c if isinstance(c, dict) else vars(c)))
        self._collisions_seen = len(collisions)


def _bystander_xy(sim: Any) -> np.ndarray | None:
    """The second person's true xy, where the scene has one (fault `second_person_enters`)."""
    where = getattr(sim, "bystander_position", None)
    return None if where is None else where()


class SafetyInvariants(_Quiet):
    """The InvariantChecker, fed every tick: against the simulator's truth (the person, collisions) when
    the backend has one; on a real flight only the geofence and the setpoint stream can be checked."""

    def __init__(self, checker: InvariantChecker, backend: Backend) -> None:
        self.checker, self.backend = checker, backend

    def on_tick(self, t: float, state: str, telemetry: Telemetry, setpoint: object | None) -> None:
        sim, tel, commanded = self.backend.sim, telemetry, setpoint is not None
        if sim is None:
            self.checker.tick(t, state, tel.p_world, tel.landed, (math.inf, math.inf), commanded, 0)
            return
        # Measured on the vehicle side where it can say, not from the runner's own flag.
        age_s = getattr(self.backend.vehicle, "setpoint_age_s", None)
        person_xy = np.asarray(sim.person_position(), dtype=float)
        p_true = sim.drone_state().p_world  # judged where the vehicle is, not where it believes it is
        bystander = _bystander_xy(sim)
        self.checker.tick(t, state, p_true, tel.landed, person_xy, commanded, len(sim.collisions),
                          setpoint_age_s=age_s, link_age_s=tel.link_age_s,
                          others_xy=() if bystander is None else (bystander,))  # fmt: skip

    def on_finish(self, t: float, final: Telemetry) -> dict[str, Any]:
        self.checker.finish(t, bool(final.landed), bool(final.armed))
        return {"invariant_violations": self.checker.violations}


def mission_observers(backend: Backend, mission: MissionSpec, world: WorldSpec) -> list[Observer]:
    """The metrics capture and the safety invariants of a mission; ground truth first when there is a sim."""
    fence_xy = Geofence.from_world(world, mission).xy_box
    checker = InvariantChecker(mission.safety.clearance_m, mission.handover.distance_m, fence_xy)
    metrics = MissionMetrics.for_mission(mission.model_dump(mode="json"))
    # The capture first: it sees each message before any truth that message causes.
    observers: list[Observer] = [MetricsCapture(metrics, person_truth=backend.sim is not None)]
    if backend.sim is not None:
        observers.append(GroundTruth(backend.sim))
    return [*observers, SafetyInvariants(checker, backend)]
