"""Everything a phase behaviour may use, in typed parts: components, beliefs, bookkeeping, this tick.

ctx.parts.vehicle.land()                 # components: built once, by the composition root
ctx.beliefs.wm.target_position()         # beliefs: what the mission thinks is where
ctx.book.grasp_failures += 1             # bookkeeping: counters over the whole mission
ctx.entry.t0                             # the current state: when it was entered, its hold pose
ctx.t, ctx.telemetry, ctx.frame          # this tick's inputs; ctx.setpoint / ctx.velocity_cmd its output
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec
from dronevla_cli.control.grasp_geometry import TableGeometry
from dronevla_cli.mission import separation
from dronevla_cli.mission.world_model import PersonEstimate, WorldModel
from dronevla_cli.planning.grid import OccupancyGrid
from dronevla_cli.types import Detection, Frame, GraspAction, HumanPose, Path, Setpoint, Task, Telemetry
from dronevla_cli.vehicle.base import Vehicle

if TYPE_CHECKING:
    from dronevla_cli.mission.states import MissionModel
    from dronevla_cli.mission.task_queue import TaskQueue

__all__ = ["Beliefs", "Bookkeeping", "Components", "MissionContext", "MissionLog", "Release", "StateEntry"]


class Detector(Protocol):
    def detect(self, frame: Frame, queries: list[str]) -> list[Detection]: ...


class PoseEstimator(Protocol):
    def estimate(self, frame: Frame) -> list[HumanPose]: ...


class Planner(Protocol):
    def plan(self, grid: OccupancyGrid, start_xyz: Sequence[float], goal_xyz: Sequence[float], altitude_m: float,
             leg: str) -> Path: ...  # fmt: skip


class GraspPolicy(Protocol):
    def act(self, frame: Frame, prompt: str, detection: Detection | None = None) -> GraspAction: ...


@dataclass
class Components:
    """What the mission acts and perceives through; built once by the composition root."""

    vehicle: Vehicle
    detector: Detector
    pose_estimator: PoseEstimator
    grasp_policy: GraspPolicy
    planner: Planner
    T_body_cam: np.ndarray  # noqa: N815  (4, 4) camera pose in the body frame
    table: TableGeometry  # the known room map


@dataclass(frozen=True)
class MissionLog:
    """Where phases record: an event, a planned path, or a message on a topic of its own."""

    event: Callable[..., None]  # (kind, **details)
    path: Callable[[Path], None]
    message: Callable[[str, dict[str, Any]], None]  # (topic, message)


@dataclass(frozen=True, eq=False)
class Release:
    """The drone's pose when it let go of the object at the handover (for the handover metric)."""

    t: float
    p_world: np.ndarray
    yaw_rad: float


@dataclass
class Beliefs:
    """What the mission believes: the world model (objects, target, person) and where things are."""

    wm: WorldModel = field(default_factory=WorldModel)
    home_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    target_at_locate: np.ndarray | None = None  # the target's estimate when it was located
    approach_normal: np.ndarray | None = None  # outward normal of the table edge the grasp approaches across
    released_at: Release | None = None


@dataclass
class Bookkeeping:
    """Counters over the whole mission (bounded retries) and the transit leg being flown."""

    grasp_attempts: int = 0  # closings of the fingers
    grasp_failures: int = 0  # missed grasps of the current target
    reacquire_count: int = 0
    back_off_count: int = 0  # person-too-close back-offs this mission (bounded: safety.MAX_BACK_OFFS)
    person_at_goal_s: float = 0.0  # how long the alignment has waited for a person standing at its goal
    resurvey_count: int = 0
    survey_view: int = 0
    active_leg: tuple[str, np.ndarray] | None = None  # (leg name, waypoints) while flying a transit leg
    person_walked_t: float = -math.inf  # when the person's track last read a walk (mission clock, s)
    person_watched: bool = False  # the legs keep the camera on the near person (transit.watch_walker_yaw)
    ahead_seen_t: float = -math.inf  # when a leg's camera last looked the way it flies (glance_ahead_yaw)
    handover_replan_xy: np.ndarray | None = None  # the pre-handover point the last "person moved" replanned to
    handovers_presented: int = 0  # presentations of the object that no hand took (bounded: HANDOVER_TRIES)


@dataclass
class StateEntry:
    """The current state's own memory shared by every phase: set afresh on every state entry."""

    t0: float = 0.0  # when it was entered (s, mission clock)
    hold: tuple[np.ndarray, float] | None = None  # (p_world, yaw_rad) it holds at, once asked to hold
    timeout_s: float | None = None  # a limit its phase set on entry (landing, yielding) over the mission's
    descent: tuple[float, float] | None = None  # (z_m, in_state_s) of the last 5 cm of descent progress
    resumed: bool = False  # entered again from the back-off or hold that interrupted it


@dataclass
class MissionContext:
    """Shared state of one mission run; the runner owns it, phases read and write it."""

    mission: MissionSpec
    platform: PlatformConfig
    world: WorldSpec
    task: Task  # the task flown now (a task queue changes it per object)
    parts: Components
    log: MissionLog
    model: MissionModel  # the object the machine drives: outcome, reason, resume state
    queue: TaskQueue | None = None  # when the prompt asks for more than one named object (task_queue.py)
    beliefs: Beliefs = field(default_factory=Beliefs)
    book: Bookkeeping = field(default_factory=Bookkeeping)
    entry: StateEntry = field(default_factory=StateEntry)
    # This tick: its inputs (set by the runner) and what the current phase wants flown.
    t: float = 0.0
    tel: Telemetry | None = None  # None only before the vehicle was first read
    frame: Frame | None = None  # the frame processed this tick, if any
    setpoint: Setpoint | None = None
    velocity_cmd: tuple[np.ndarray, float] | None = None  # or a velocity command (v_world, yaw_rate)

    @property
    def telemetry(self) -> Telemetry:
        """The latest telemetry (the runner reads it before entering the first state)."""
        if self.tel is None:
            raise RuntimeError("no telemetry read yet")
        return self.tel

    @property
    def in_state_s(self) -> float:
        return self.t - self.entry.t0

    @property
    def p(self) -> np.ndarray:
        return np.asarray(self.telemetry.p_world, dtype=float)

    @property
    def yaw(self) -> float:
        return float(self.telemetry.yaw_rad)

    def hold_here(self, yaw: float | None = None) -> None:
        """Fly to (and keep) where the drone was when the current state first asked to hold."""
        if self.entry.hold is None:
            self.entry.hold = (self.p.copy(), self.yaw if yaw is None else yaw)
        p_hold, yaw_hold = self.entry.hold
        self.setpoint = Setpoint(p_hold.copy(), yaw_hold)

    def person_distance(self, p_xy: np.ndarray | None = None, person: PersonEstimate | None = None) -> float:
        """Distance (m) from `p_xy` (default: the drone) to the nearest person (or to `person`): the nearer of
        the smoothed estimate and the latest observation, so that a person who steps closer counts at once."""
        p_xy = self.p[:2] if p_xy is None else p_xy
        where = self.person_xy_nearest(p_xy, person)
        return math.inf if where is None else float(np.hypot(*(p_xy - where)))

    def nearest_person(self, p_xy: np.ndarray | None = None) -> PersonEstimate | None:
        """Of every person tracked (the one who asks and any bystander), the nearest to `p_xy` (the drone)."""
        people = self.beliefs.wm.people
        if len(people) <= 1:
            return people[0] if people else None
        p_xy = self.p[:2] if p_xy is None else p_xy
        return min(people, key=lambda est: self.person_distance(p_xy, est))

    def person_xy_nearest(self, p_xy: np.ndarray | None = None,
                          person: PersonEstimate | None = None) -> np.ndarray | None:  # fmt: skip
        """The position to keep clear of, of `person` (default: the nearest person): the smoothed estimate
        or, if nearer, the latest view, or, for someone who walked out of view, the nearest point of the line
        they may have walked along since (separation.unseen_walk)."""
        p_xy = self.p[:2] if p_xy is None else p_xy
        person = self.nearest_person(p_xy) if person is None else person
        if person is None:
            return None
        best = person.p_xy
        fresh = person.last_xy is not None and self.t - person.last_t < separation.MAX_OBSERVATION_AGE_S
        if (
            fresh
            and person.last_xy is not None
            and np.hypot(*(p_xy - person.last_xy)) < np.hypot(*(p_xy - best))
        ):
            best = person.last_xy
        walk = separation.unseen_walk(person, self.t)
        if walk is not None:
            on_walk = separation.nearest_on_segment(p_xy, *walk)
            if np.hypot(*(p_xy - on_walk)) < np.hypot(*(p_xy - best)):
                best = on_walk
        return best
