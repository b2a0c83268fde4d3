"""Fault injection in the sim backend: each fault seeded, started and ended at a chosen moment, and logged.

    dronevla run "bring me the red cup" --seed 17 --faults link_loss

A fault is a `Disturbance` (backends/base.py) handed to `build_backend`, which wires it into the
components it builds: camera and detector faults filter what the backend's FaultyCamera and
FaultyDetector pass on, the others act on the `Seams` (the sim, the vehicle, the radio link, the
mocap feed). Stepped by the backend before each tick perceives, a fault waits for its trigger (a
state, plus a delay), acts for its duration, and logs `fault` events with `phase: start` and `phase: end`. Parameters (when, how long, how
strong) are drawn from a generator seeded by the mission seed and the fault's name, so a trial
replays exactly.
"""

from __future__ import annotations

import itertools
import math
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dronevla_cli.backends.base import MissionLog, Seams
from dronevla_cli.control.grasp_geometry import TableGeometry
from dronevla_cli.geometry import distance_to_rectangle
from dronevla_cli.mission.guards import GUARD_MARGIN_M
from dronevla_cli.mission.separation import WALK_TRACK_LAG_S, separation_distance
from dronevla_cli.types import Detection, Telemetry

_STARTS = itertools.count()  # the order faults start in: active filters apply in that order

# name -> what must happen (shown in `dronevla eval` and checked by its recovery rule)
FAULTS: dict[str, str] = {
    "detection_dropout": "the target is not detected for a while -> reacquire, then resume or resurvey",
    "false_positive": "a similar object is reported as the target in some frames -> the vote keeps the right one",
    "depth_holes": "patches of the depth image read nothing -> localisation and grasp stay robust",
    "link_loss": "the link drops for 0.3-2 s -> hold, then resume",
    "link_loss_long": "the link drops past the autopilot's failsafe timeout -> its SmartRTL/land; aborted safely",
    "gripper_slip": "the object falls out during delivery -> detected by finger feedback -> abort, land",
    "wind_gust": "a 0.5-1.5 N gust for 1-3 s -> the controller rejects it",
    "person_moves": "the person walks 1-2 m during approach or delivery -> replan, clearance kept",
    "battery_drain": "the pack drains 1.5-6x faster than expected -> return home and land when at the reserve",
    "frame_drops": "30% of camera frames never arrive -> the mission copes with fewer frames",
    "mocap_dropout": "the mocap stream (the autopilot's position source) stalls in flight -> hold, then land",
    "person_walks_at_drone": "the person walks at the drone at 0.5-1.5 m/s as it delivers -> back off at the "
    "separation distance, clearance kept, then deliver",
    "person_crosses_path": "the person walks into the drone's path (where it will be in 1.5-3 s) -> "
    "replan on the walk's predicted footprint, clearance kept",
    "person_walks_at_handover": "the person steps at the drone at 0.5-0.6 m/s as it aligns for the "
    "handover -> back off at S over the handover floor, then deliver again",
    "second_person_enters": "a second person walks into the room at 0.5-1.2 m/s during the approach or "
    "delivery and stops in it -> tracked as a second person, clearance kept from both, the handover still "
    "goes to the person who asked",
}
# Outcomes that count as recovered for a fault: most must still deliver; some may only end safely.
# A person who crosses the path may stop (at the table, a wall) where the drone must fly: it gives up.
SAFE_ABORT_OK = {"link_loss_long", "gripper_slip", "battery_drain", "mocap_dropout", "person_crosses_path"}

# How often each fault occurs in one trial under `--faults all`: rare faults are rare.
ALL_PROFILE: dict[str, float] = {
    "detection_dropout": 0.3, "false_positive": 0.2, "depth_holes": 0.3, "link_loss": 0.25, "link_loss_long": 0.03,
    "gripper_slip": 0.03, "wind_gust": 0.3, "person_moves": 0.3, "battery_drain": 0.1, "frame_drops": 0.3,
    # Last, so the draws of the faults above stay what they were for every seed.
    "mocap_dropout": 0.05,
    "person_walks_at_handover": 0.1,
    "person_walks_at_drone": 0.1, "person_crosses_path": 0.1, "second_person_enters": 0.1,
}  # fmt: skip
# Faults that `all` does not draw yet, each with why: named with --faults they run as any other.
NOT_IN_ALL: dict[str, str] = {}

# One fault at a time in the safety function's path. While the link or the mocap feed is down the mission
# cannot move the vehicle (the autopilot holds or lands it and cannot see people), so a walk at the drone
# then tests nothing the program decides: seed 6045 of --faults all walked a person through a drone that
# held with its link down (0.49 m). A fault of one group waits to begin until no fault of the other is
# active (logged: `phase: deferred`); each still happens, only not at once. A walk at a drone whose link
# is down is guarded only by something on board (README, safety of people).
OUTAGES = frozenset({"link_loss", "link_loss_long", "mocap_dropout"})
WALKS_AT_DRONE = frozenset({"person_walks_at_drone", "person_crosses_path", "person_walks_at_handover"})


class FaultError(ValueError):
    """An unknown fault name (the message lists the known ones)."""


def parse_faults(text: str | None) -> list[str] | str:
    """`none` -> [], `all` -> 'all', `a,b` -> ['a', 'b'] (validated)."""
    if text is None or text.strip().lower() in ("", "none"):
        return []
    if text.strip().lower() == "all":
        return "all"
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in FAULTS]
    if unknown:
        raise FaultError(
            f"unknown fault {', '.join(map(repr, unknown))}; known: none, all, {', '.join(FAULTS)}"
        )
    return names


def faults_for_trial(selection: list[str] | str, seed: int) -> list[str]:
    """Which faults a trial gets: the named ones, or under 'all' a seeded draw from ALL_PROFILE."""
    if selection != "all":
        return list(selection)
    rng = np.random.default_rng([seed, 0xFA])
    return [name for name, p in ALL_PROFILE.items() if rng.random() < p]


def _rng(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


@dataclass
class Fault:
    """One scheduled fault. Subclasses implement `start` and `stop` (and `tick` while active)."""

    name: str
    seed: int
    trigger_states: tuple[str, ...] = ()
    delay_s: float = 0.0
    duration_s: float = 0.0
    t_start: float | None = None
    t_end: float | None = None
    state: str = "waiting"  # waiting -> active -> done
    params: dict = field(default_factory=dict)
    started_order: int = -1
    seams: Seams | None = None
    # The trial's faults that may not be active when this one begins (`exclusive`).
    excludes: list[Fault] = field(default_factory=list, repr=False)
    _deferred_by: str | None = field(default=None, repr=False)

    def attach(self, seams: Seams) -> None:
        self.seams = seams

    def _deferred(self, t: float, log: MissionLog) -> bool:
        """Whether a fault this one excludes is active now (logged once per wait)."""
        blocker = next((f.name for f in self.excludes if f.active), None)
        if blocker is not None and self._deferred_by is None:
            log.log_event("fault", fault=self.name, phase="deferred", by=blocker)
        elif blocker is None and self._deferred_by is not None:
            self.t_start = t  # it begins now: what measures from its start measures from here
        self._deferred_by = blocker
        return blocker is not None

    @property
    def sim(self) -> Any:
        assert self.seams is not None and self.seams.sim is not None, f"{self.name} needs the simulation"
        return self.seams.sim

    def step(self, t: float, state: str, telemetry: Telemetry, log: MissionLog) -> None:
        """One tick (before perception), with the mission's state and the vehicle's telemetry."""
        if self.state == "waiting":
            if self.t_start is None and (not self.trigger_states or state in self.trigger_states):
                self.t_start = t + self.delay_s
            if self.t_start is not None and t >= self.t_start and not self._deferred(t, log):
                self.state, self.started_order = "active", next(_STARTS)
                self.t_end = t + self.duration_s
                self.start(t, telemetry, log)
                log.log_event("fault", fault=self.name, phase="start", duration_s=round(self.duration_s, 3),
                              **self.params)  # fmt: skip
        elif self.state == "active":
            self.tick(t, telemetry)
            if self.t_end is not None and t >= self.t_end:
                self.state = "done"
                self.stop(log)
                log.log_event("fault", fault=self.name, phase="end")

    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None: ...

    def tick(self, t: float, telemetry: Telemetry) -> None: ...

    def stop(self, log: MissionLog) -> None: ...

    @property
    def active(self) -> bool:
        return self.state == "active"


class DetectionDropout(Fault):
    def filter(self, frame, queries, dets):
        return [d for d in dets if d.query not in queries or not queries]


class FalsePositive(Fault):
    """In a share of frames, another visible object is also reported as the target, with a fair score."""

    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        self.rng = _rng(self.seed, self.name + "/frames")

    def filter(self, frame, queries, dets):
        if not queries or frame.segmentation is None or self.rng.random() > self.params["share"]:
            return dets
        query = queries[0]
        answered = {d.label for d in dets}
        ids, counts = np.unique(frame.segmentation[frame.segmentation >= 0], return_counts=True)
        others = [
            int(i)
            for i, c in zip(ids, counts, strict=True)
            if c >= 30 and frame.objects[i].name not in answered
        ]
        if not others:
            return dets
        i = others[int(self.rng.integers(len(others)))]
        ys, xs = np.nonzero(frame.segmentation == i)
        box = (float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max()))
        fake = Detection(box, float(self.rng.uniform(0.5, 0.7)), frame.objects[i].name, query)
        return sorted([*dets, fake], key=lambda d: -d.score)


class DepthHoles(Fault):
    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        self.rng = _rng(self.seed, self.name + "/holes")

    def filter_frame(self, frame):
        depth = frame.depth_m
        h, w = depth.shape
        for _ in range(int(self.rng.integers(2, 6))):
            hh, ww = int(self.rng.integers(h // 10, h // 4)), int(self.rng.integers(w // 10, w // 4))
            y, x = int(self.rng.integers(0, h - hh)), int(self.rng.integers(0, w - ww))
            depth[y : y + hh, x : x + ww] = 0.0
        return frame


class FrameDrops(Fault):
    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        self.rng = _rng(self.seed, self.name + "/drops")

    def filter_frame(self, frame):
        return None if self.rng.random() < self.params["share"] else frame


class LinkLoss(Fault):
    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        # Over SITL the radio link itself drops (in the bridge); in the sim the vehicle imitates it.
        assert self.seams is not None
        self.seams.link.inject_link_loss(t, self.duration_s)


class MocapDropout(Fault):
    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        # With the real firmware the simulated Vicon stops; in the sim the vehicle loses its position.
        assert self.seams is not None
        feed = self.seams.mocap_feed
        if feed is not None and feed.mocap is not None:
            feed.mocap.stop()
        else:
            vehicle: Any = self.seams.vehicle  # the sim vehicle imitates it
            vehicle.inject_position_loss(t)


class GripperSlip(Fault):
    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        self.params["object"] = self.sim.slip()


class WindGust(Fault):
    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        a = self.params["direction_rad"]
        f = self.params["force_n"]
        self.sim.set_external_force(np.array([f * math.cos(a), f * math.sin(a), 0.0]))

    def stop(self, log: MissionLog) -> None:
        self.sim.set_external_force(np.zeros(3))


class PersonMoves(Fault):
    """The person walks 1-2 m at 0.5 m/s, keeping 1.8 m from the drone, in the room and clear of the table,
    to a spot that still leaves room in front of them for the handover."""

    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        sim = self.sim
        rng = _rng(self.seed, self.name + "/walk")
        p0 = np.asarray(sim.person_position(), dtype=float)
        drone = np.asarray(telemetry.p_world, dtype=float)[:2]
        half = np.array(sim.world.room.size_m) / 2 - 0.6
        table = TableGeometry.from_world(sim.world)
        best = None
        for _ in range(400):
            a = float(rng.uniform(-math.pi, math.pi))
            dist = float(rng.uniform(1.0, 2.0))
            p1 = p0 + dist * np.array([math.cos(a), math.sin(a)])
            if np.any(np.abs(p1) > half):
                continue
            margin = 0.9
            if (
                table.x_min - margin < p1[0] < table.x_max + margin
                and table.y_min - margin < p1[1] < table.y_max + margin
            ):
                continue
            # Where the person now stands must still leave room in front for the handover and its
            # approach: they may turn as they walk (their own heading first).
            # Never walk up to the drone (a person stepping at the drone is the back-off guard's test).
            samples = [p0 + (p1 - p0) * s for s in np.linspace(0, 1, 12)]
            if min(float(np.linalg.norm(q - drone)) for q in samples) < 1.8:
                continue
            yaw = self._heading_with_room(sim, table, p1, rng)
            if yaw is None:
                continue
            best = (p1, yaw)
            break
        self.yaw1 = best[1] if best is not None else None
        self.p0, self.p1 = p0, (best[0] if best is not None else p0)
        self.duration_s = float(np.linalg.norm(self.p1 - self.p0)) / 0.5
        self.t_end = t + self.duration_s
        self.params["to_xy"] = self.p1.round(3).tolist()

    @staticmethod
    def _heading_with_room(sim, table, p1: np.ndarray, rng: np.random.Generator) -> float | None:
        fence = np.array(sim.world.room.size_m) / 2 - 0.45
        yaws = [sim.person_yaw(), *rng.uniform(-math.pi, math.pi, 16).tolist()]
        for yaw in yaws:
            facing = np.array([math.cos(yaw), math.sin(yaw)])
            fronts = [p1 + facing * d for d in (0.7, 1.55)]
            if any(np.any(np.abs(f) > fence) for f in fronts):
                continue
            if any(table.x_min - 0.8 < f[0] < table.x_max + 0.8 and table.y_min - 0.8 < f[1] < table.y_max + 0.8
                   for f in fronts):  # fmt: skip
                continue
            return float(yaw)
        return None

    def tick(self, t: float, telemetry: Telemetry) -> None:
        t0 = t if self.t_start is None else self.t_start  # set when it started
        s = 1.0 if self.duration_s <= 0 else min(1.0, (t - t0) / self.duration_s)
        yaw = self.yaw1 if s >= 1.0 else None  # turns to face the new way as they arrive
        self.sim.move_person(self.p0 + (self.p1 - self.p0) * s, yaw)


def walk_start_m(speed_m_s: float, clearance_m: float, drone_toward_m_s: float = 0.0) -> float:
    """How far from the drone a walk at `speed_m_s` may begin and still be guarded against: the separation
    distance for the drone as it moves (`drone_toward_m_s`: its speed toward the person; mission/separation.py,
    one 15 Hz view old) plus what the person covers while the pose track's speed catches up with a walk
    that just began (WALK_TRACK_LAG_S). A person who sets off nearer than this at that pace cannot be kept clear
    of by any drone (ISO 13855 places the protective field at S from the hazard for the same reason)."""
    age_s = 1.0 / 15.0
    v_drone = np.array([max(drone_toward_m_s, 0.0), 0.0])
    s = separation_distance(np.zeros(2), v_drone, np.array([1.0, 0.0]), np.array([-speed_m_s, 0.0]),
                            age_s, 15.0, 50.0, clearance_m, GUARD_MARGIN_M)  # fmt: skip
    return s.s_m + speed_m_s * WALK_TRACK_LAG_S  # the drone's own speed is known at once: only the walk lags


IN_VIEW_RAD = math.radians(25.0)  # the camera's half field of view, less a margin


def in_camera_view(p_xy: np.ndarray, drone_xy: np.ndarray, yaw_rad: float) -> bool:
    """Whether `p_xy` lies within IN_VIEW_RAD of the (forward) camera's heading from `drone_xy`."""
    gap = np.asarray(p_xy, dtype=float) - np.asarray(drone_xy, dtype=float)
    return abs(math.remainder(math.atan2(gap[1], gap[0]) - yaw_rad, math.tau)) < IN_VIEW_RAD


class PersonWalksAtDrone(Fault):
    """The person walks at the drone (toward where it is now, every tick) at 0.5-1.5 m/s for 2-4 s,
    stopping `stop_m` short of it and at the table's margin. Drawn during the delivery, once the drone
    faces the person (a forward camera cannot guard against someone it does not see) from at least
    `walk_start_m` away (`clearance_m` in params: the floor the walk is judged against)."""

    TABLE_MARGIN_M = 0.35  # a person stops this short of the table

    def _can_start(self, telemetry: Telemetry) -> bool:
        """The drone faces the person (a forward camera cannot guard against someone unseen) from at least
        `walk_start_m` away."""
        person, drone = np.asarray(self.sim.person_position(), dtype=float), np.asarray(telemetry.p_world)[:2]
        gap = person - drone
        d = float(np.linalg.norm(gap))
        # The drone's own approach counts: a delivery leg flies at the person (seed 35 of --faults all began
        # a 0.66 m/s walk at the hover's S while the drone came on at 0.46 m/s: 0.999 m).
        toward = float(np.dot(np.asarray(telemetry.v_world, dtype=float)[:2], gap)) / max(d, 1e-6)
        far = d >= walk_start_m(self.params["speed_m_s"], self.params["clearance_m"], toward)
        return far and in_camera_view(person, drone, float(telemetry.yaw_rad))

    def step(self, t: float, state: str, telemetry: Telemetry, log: MissionLog) -> None:
        if self.state == "waiting":
            if self.t_start is None and (state not in self.trigger_states or not self._can_start(telemetry)):
                return
            if self.t_start is None:
                self.t_start = t + self.delay_s
            elif t >= self.t_start and not self._can_start(telemetry):
                self.t_start = None  # the drone turned away (or came close) during the delay: wait again
                return
        super().step(t, state, telemetry, log)

    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        self.params["from_xy"] = [round(float(v), 3) for v in self.sim.person_position()]
        self._t_last = t
        self._goal: np.ndarray | None = None

    def goal_xy(self, telemetry: Telemetry) -> np.ndarray:
        """Where the person heads now: the drone itself."""
        return np.asarray(telemetry.p_world, dtype=float)[:2]

    def tick(self, t: float, telemetry: Telemetry) -> None:
        sim = self.sim
        dt, self._t_last = t - self._t_last, t
        p = np.asarray(sim.person_position(), dtype=float)
        gap = self.goal_xy(telemetry) - p
        dist = float(np.linalg.norm(gap))
        if dist <= self.params["stop_m"]:
            return
        u = gap / dist
        q = p + u * min(self.params["speed_m_s"] * dt, dist - self.params["stop_m"])
        tb, m = TableGeometry.from_world(sim.world), self.TABLE_MARGIN_M
        if tb.x_min - m < q[0] < tb.x_max + m and tb.y_min - m < q[1] < tb.y_max + m:
            return  # never through the table: they stop at its margin
        half = np.array(sim.world.room.size_m) / 2 - 0.3
        if np.any(np.abs(q) > half):
            return  # nor through a wall
        sim.move_person(q, math.atan2(u[1], u[0]))


class PersonCrossesPath(PersonWalksAtDrone):
    """The person walks across the drone's path: through where the drone will be `lead_s` ahead at its
    current velocity (fixed when the walk begins) and CROSS_BEYOND_M on, at 0.5-1.2 m/s."""

    CROSS_BEYOND_M = 1.0

    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        super().start(t, telemetry, log)
        v = np.asarray(telemetry.v_world, dtype=float)[:2]
        ahead = np.asarray(telemetry.p_world, dtype=float)[:2] + v * self.params["lead_s"]
        p = np.asarray(self.sim.person_position(), dtype=float)
        u = (ahead - p) / max(float(np.linalg.norm(ahead - p)), 1e-6)
        self._goal = ahead + u * self.CROSS_BEYOND_M
        self.params["path_xy"] = [round(float(x), 3) for x in ahead]

    def goal_xy(self, telemetry: Telemetry) -> np.ndarray:
        assert self._goal is not None
        return self._goal

    def stop(self, log: MissionLog) -> None:
        self.params["to_xy"] = [round(float(v), 3) for v in self.sim.person_position()]
        log.log_event("fault", fault=self.name, phase="stopped", to_xy=self.params["to_xy"])


class SecondPersonEnters(Fault):
    """A bystander (the sim's second person, waiting outside the room) walks in through a door in a wall at
    `speed_m_s` and stops in the room: clear of the table, of the person who asks and the handover in front
    of them, of home, and of the drone's position when the walk begins (never walking at it: that is
    `person_walks_at_drone`'s test). The door and the stop are drawn from (seed, name)."""

    needs_bystander = True
    TABLE_M = 1.45  # from the table's edge
    # From where the drone works at the table (its long edges, WORK_OUT_M out: the pre-grasp stand-off):
    # the clearance plus what S adds for a drone that moves there.
    WORK_OUT_M = 0.5
    WORK_M = 1.35
    PERSON_M = 1.6  # from the person who asks, their handover point and the delivery leg's end
    HOME_M = 1.6
    DRONE_M = 1.8  # the walk, from where the drone is when it begins
    WALL_M = 0.6  # a person stops this far from a wall
    OUTSIDE_M = 0.4  # the door: where they stand just outside the wall before stepping in
    VIEW_WAIT_S = 30.0
    _walk: tuple[np.ndarray, np.ndarray] | None = None

    def step(self, t: float, state: str, telemetry: Telemetry, log: MissionLog) -> None:
        """Past its delay, the walk begins once the drone's camera can see where they stop (a walk seen is a
        walk tracked), for at most VIEW_WAIT_S; then at once, wherever there is room."""
        if self.state == "waiting" and self.t_start is not None and t >= self.t_start:
            self._walk = self._find_walk(telemetry, in_view=True)
            if self._walk is None and t < self.t_start + self.VIEW_WAIT_S and not telemetry.landed:
                return
            if self._walk is None:
                self._walk = self._find_walk(telemetry, in_view=False)
        super().step(t, state, telemetry, log)

    def _find_walk(self, telemetry: Telemetry, in_view: bool) -> tuple[np.ndarray, np.ndarray] | None:
        rng = _rng(self.seed, self.name + "/walk")
        drone = np.asarray(telemetry.p_world, dtype=float)[:2]
        for _ in range(300):
            walk = self._draw(self.sim, rng, drone)
            if walk is not None and (not in_view or in_camera_view(walk[1], drone, float(telemetry.yaw_rad))):
                return walk
        return None

    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        sim = self.sim
        if self._walk is None:  # no room for them: they stay outside (logged, so the eval can tell)
            self.p0 = self.p1 = np.asarray(sim.bystander_position(), dtype=float)
            self.params["to_xy"] = None
        else:
            self.p0, self.p1 = self._walk
            self.params["from_xy"] = self.p0.round(3).tolist()
            self.params["to_xy"] = self.p1.round(3).tolist()
        gap = self.p1 - self.p0
        self.yaw = math.atan2(gap[1], gap[0]) if np.linalg.norm(gap) > 1e-6 else 0.0
        self.duration_s = float(np.linalg.norm(gap)) / self.params["speed_m_s"]
        self.t_end = t + self.duration_s
        sim.move_bystander(self.p0, self.yaw)

    def _draw(self, sim: Any, rng: np.random.Generator,
              drone: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:  # fmt: skip
        """(the door, just outside a wall; the stop in the room), or None when this draw breaks a rule."""
        half = np.array(sim.world.room.size_m, dtype=float) / 2
        p1 = rng.uniform(-(half - self.WALL_M), half - self.WALL_M)
        t = sim.world.table

        def table_gap(q: np.ndarray) -> float:
            return distance_to_rectangle((float(q[0]), float(q[1])), t.center_m, t.size_m)

        person = np.asarray(sim.person_position(), dtype=float)
        front = np.array([math.cos(sim.person_yaw()), math.sin(sim.person_yaw())])
        keep = [person, person + 0.7 * front, person + 1.65 * front]
        sx, sy = t.size_m  # the drone fetches across the long edges (control/grasp_geometry.py)
        work = (sx, sy + 2 * self.WORK_OUT_M) if sx >= sy else (sx + 2 * self.WORK_OUT_M, sy)
        if (
            table_gap(p1) < self.TABLE_M
            or distance_to_rectangle((float(p1[0]), float(p1[1])), t.center_m, work) < self.WORK_M
            or min(float(np.linalg.norm(p1 - q)) for q in keep) < self.PERSON_M
            or float(np.linalg.norm(p1 - np.asarray(sim.layout.home_m, dtype=float))) < self.HOME_M
        ):
            return None
        # The door: in the wall nearest the stop, up to 1 m along it either way.
        axis = int(np.argmin(half - np.abs(p1)))
        p0 = p1.copy()
        p0[axis] = math.copysign(half[axis] + self.OUTSIDE_M, p1[axis])
        along = 1 - axis
        p0[along] = np.clip(p1[along] + rng.uniform(-1.0, 1.0), -(half[along] - 0.5), half[along] - 0.5)
        samples = [p0 + (p1 - p0) * s for s in np.linspace(0.0, 1.0, 16)]
        if (
            min(float(np.linalg.norm(q - drone)) for q in samples) < self.DRONE_M
            or min(float(np.linalg.norm(q - person)) for q in samples) < 0.8
            or min(table_gap(q) for q in samples) < 0.35
        ):
            return None
        return p0, p1

    def tick(self, t: float, telemetry: Telemetry) -> None:
        t0 = t if self.t_start is None else self.t_start
        s = 1.0 if self.duration_s <= 0 else min(1.0, (t - t0) / self.duration_s)
        self.sim.move_bystander(self.p0 + (self.p1 - self.p0) * s, self.yaw)

    def stop(self, log: MissionLog) -> None:
        self.sim.move_bystander(self.p1, self.yaw)  # they stay where they stopped


class BatteryDrain(Fault):
    def start(self, t: float, telemetry: Telemetry, log: MissionLog) -> None:
        self.sim.battery_drain_factor = self.params["factor"]


TRANSIT = ("approach_transit", "deliver_transit")


def build_faults(names: list[str], seed: int) -> list[Fault]:
    """A trial's faults (`build_fault` each), the outages and the walks at the drone kept apart in time."""
    faults = [build_fault(name, seed) for name in names]
    for f in faults:
        other = WALKS_AT_DRONE if f.name in OUTAGES else OUTAGES if f.name in WALKS_AT_DRONE else frozenset()
        f.excludes = [g for g in faults if g.name in other]
    return faults


def build_fault(name: str, seed: int) -> Fault:
    """A fault with its timing and strength drawn from (seed, name)."""
    rng = _rng(seed, name)
    u = rng.uniform
    if name == "detection_dropout":
        return DetectionDropout(name, seed, ("approach_align", "grasp_servo"), u(0.2, 1.0), u(1.5, 4.0))
    if name == "false_positive":
        return FalsePositive(name, seed, ("survey_scan",), 0.0, 1e9, params={"share": round(u(0.1, 0.3), 3)})
    if name == "depth_holes":
        return DepthHoles(name, seed, ("survey_scan", "approach_align"), u(0.0, 2.0), u(4.0, 10.0))
    if name == "frame_drops":
        return FrameDrops(name, seed, ("survey_scan",), 0.0, 1e9, params={"share": 0.3})
    if name == "link_loss":
        return LinkLoss(name, seed, TRANSIT[int(rng.integers(2)) :][:1], u(1.0, 4.0), u(0.3, 2.0))
    if name == "link_loss_long":
        return LinkLoss(name, seed, TRANSIT[int(rng.integers(2)) :][:1], u(1.0, 4.0), u(8.0, 15.0))
    if name == "mocap_dropout":  # for ever once it starts: a stalled mocap does not come back mid-flight
        return MocapDropout(name, seed, TRANSIT[int(rng.integers(2)) :][:1], u(1.0, 4.0), 1e9)
    if name == "gripper_slip":
        return GripperSlip(name, seed, ("deliver_transit",), u(1.0, 4.0), 0.1)
    if name == "wind_gust":
        return WindGust(
            name,
            seed,
            TRANSIT,
            u(1.0, 5.0),
            u(1.0, 3.0),
            params={"force_n": round(u(0.5, 1.5), 3), "direction_rad": round(u(-math.pi, math.pi), 3)},
        )
    if name == "person_moves":
        return PersonMoves(name, seed, TRANSIT[int(rng.integers(2)) :][:1], u(1.0, 3.0), 0.0)
    if name == "person_walks_at_drone":
        params = {"speed_m_s": round(u(0.5, 1.5), 3), "stop_m": round(u(0.3, 0.6), 3), "clearance_m": 1.0}
        return PersonWalksAtDrone(name, seed, ("deliver_lift", "deliver_transit"), u(0.2, 1.0), u(2.0, 4.0),
                                  params=params)  # fmt: skip
    if name == "person_crosses_path":
        params = {"speed_m_s": round(u(0.5, 1.2), 3), "stop_m": 0.0, "lead_s": round(u(1.5, 3.0), 3),
                  "clearance_m": 1.0}  # fmt: skip
        # On any transit leg where the drone sees the person ahead (mostly the delivery leg, which flies
        # toward them): the legs to the object and home seldom face them.
        legs = (*TRANSIT, "return_transit")
        return PersonCrossesPath(name, seed, legs, u(0.2, 0.6), u(2.0, 4.0), params=params)
    if name == "person_walks_at_handover":
        # The handover's floor (its 0.7 m distance less 0.1 m): a person stepping up for the object.
        params = {"speed_m_s": round(u(0.5, 0.6), 3), "stop_m": round(u(0.2, 0.4), 3), "clearance_m": 0.6}
        return PersonWalksAtDrone(name, seed, ("handover_align",), 0.0, u(1.5, 3.0), params=params)
    if name == "second_person_enters":
        params = {"speed_m_s": round(u(0.5, 1.2), 3)}
        return SecondPersonEnters(name, seed, TRANSIT[int(rng.integers(2)) :][:1], u(1.0, 3.0), 0.0,
                                  params=params)  # fmt: skip
    if name == "battery_drain":
        return BatteryDrain(name, seed, ("takeoff",), 0.0, 1e9, params={"factor": round(u(1.5, 6.0), 3)})
    raise FaultError(f"unknown fault {name!r}; known: {', '.join(FAULTS)}")
