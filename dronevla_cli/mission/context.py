"""Everything a phase behaviour may use: the components, the beliefs and the mission's bookkeeping."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec
from dronevla_cli.mission.world_model import WorldModel
from dronevla_cli.types import Detection, Frame, HumanPose, Path, Setpoint, Task


class Detector(Protocol):
    def detect(self, frame: Frame, queries: list[str]) -> list[Detection]: ...


class PoseEstimator(Protocol):
    def estimate(self, frame: Frame) -> list[HumanPose]: ...


class Planner(Protocol):
    def plan(self, grid: Any, start_xyz: Any, goal_xyz: Any, altitude_m: float, leg: str) -> Path: ...


@dataclass(frozen=True)
class TableGeometry:
    """The known room map: the table as an axis-aligned rectangle (x_min, x_max, y_min, y_max, top z)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    top_z: float

    @classmethod
    def from_world(cls, world: WorldSpec) -> TableGeometry:
        (cx, cy), (sx, sy) = world.table.center_m, world.table.size_m
        return cls(cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2, world.table.height_m)

    def nearest_edges(self, p_xy: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """(distance inside from the edge, outward normal) of the two long edges, nearest first.

        Objects are fetched across a long edge only: across a short one, near a corner, the drone
        would hover alongside the row of objects on the long edge and brush them with its rotors."""
        x, y = float(p_xy[0]), float(p_xy[1])
        if self.x_max - self.x_min >= self.y_max - self.y_min:
            edges = [(y - self.y_min, np.array([0.0, -1.0])), (self.y_max - y, np.array([0.0, 1.0]))]
        else:
            edges = [(x - self.x_min, np.array([-1.0, 0.0])), (self.x_max - x, np.array([1.0, 0.0]))]
        return sorted(edges, key=lambda e: e[0])


@dataclass
class MissionContext:
    """Shared state of one mission run; the runner owns it, phases read and write it."""

    mission: MissionSpec
    platform: PlatformConfig
    world: WorldSpec
    task: Task
    vehicle: Any  # dronevla_cli.vehicle.base.Vehicle
    detector: Detector
    pose_estimator: PoseEstimator
    grasp_policy: Any  # GraspPolicy
    planner: Planner
    T_body_cam: np.ndarray  # noqa: N815
    log_event: Callable[..., None]
    log_path: Callable[[Path], None]
    log_message: Callable[[str, dict], None]  # (topic, message): record on a topic of its own
    wm: WorldModel = field(default_factory=WorldModel)
    table: TableGeometry | None = None
    home_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    t: float = 0.0
    tel: Any = None  # latest Telemetry
    frame: Frame | None = None  # the frame processed this tick, if any
    detections: list[Detection] = field(default_factory=list)
    setpoint: Setpoint | None = None  # what the current phase wants flown this tick
    velocity_cmd: tuple[np.ndarray, float] | None = None  # or a velocity command (v_world, yaw_rate)
    state_t0: float = 0.0  # when the current state was entered
    scratch: dict = field(default_factory=dict)  # per-state memory, cleared on every state entry
    active_leg: tuple[str, np.ndarray] | None = None  # (leg name, waypoints) while flying a transit leg
    grasp_attempts: int = 0
    grasp_failures: int = 0
    reacquire_count: int = 0
    back_off_count: int = 0  # person-too-close back-offs this mission (bounded: see phases.MAX_BACK_OFFS)
    resurvey_count: int = 0
    survey_view: int = 0
    released_at: dict | None = None  # drone pose at handover release, for the handover metric
    target_estimate_at_locate: np.ndarray | None = None
    approach_normal: np.ndarray | None = None  # outward normal of the table edge the grasp approaches across
    model: Any = None  # the MissionModel the machine drives (outcome, reason, resume state)
    queue: Any = None  # a TaskQueue when the prompt asks for more than one named object (task_queue.py)

    @property
    def in_state_s(self) -> float:
        return self.t - self.state_t0

    @property
    def p(self) -> np.ndarray:
        return np.asarray(self.tel.p_world, dtype=float)

    @property
    def yaw(self) -> float:
        return float(self.tel.yaw_rad)

    def hold_here(self, yaw: float | None = None) -> None:
        if "hold_p" not in self.scratch:
            self.scratch["hold_p"] = self.p.copy()
            self.scratch["hold_yaw"] = self.yaw if yaw is None else yaw
        self.setpoint = Setpoint(self.scratch["hold_p"].copy(), self.scratch["hold_yaw"])

    def person_distance(self, p_xy: np.ndarray | None = None) -> float:
        """Distance (m) from `p_xy` (default: the drone) to the person: the nearer of the smoothed
        estimate and the latest observation, so that a person who steps closer counts at once."""
        p_xy = self.p[:2] if p_xy is None else p_xy
        where = self.person_xy_nearest(p_xy)
        return math.inf if where is None else float(np.hypot(*(p_xy - where)))

    def person_xy_nearest(self, p_xy: np.ndarray | None = None) -> np.ndarray | None:
        """The person's position to keep clear of: the smoothed estimate or, if nearer, the latest view."""
        person = self.wm.person
        if person is None:
            return None
        p_xy = self.p[:2] if p_xy is None else p_xy
        best = person.p_xy
        fresh = person.last_xy is not None and self.t - person.last_t < 1.0
        if fresh and np.hypot(*(p_xy - person.last_xy)) < np.hypot(*(p_xy - best)):
            best = person.last_xy
        return best
