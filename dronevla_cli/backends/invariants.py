"""Safety invariants, checked at every control tick of a mission against the simulator's ground truth.

- clearance to the person at least the mission's clearance outside the handover approach, and
  never less than the handover distance minus 0.1 m in it and in a back-off that began in it (the guard
  judged that person at the handover's floor when it sent the drone away; a back-off that began 1 cm
  beyond the clearance is no different from one that began 1 cm inside it); to anyone else in the room
  (a bystander) at least the mission's clearance always;
- the drone inside the geofence (the room minus its margin), within 0.1 m for tracking;
- no collision;
- setpoints keep flowing until landed or in failsafe, measured where the vehicle receives them: while
  the mission (not the autopilot) flies, the newest setpoint the vehicle took is never older than
  SETPOINT_GAP_MAX_S beyond what a lost link explains, while it is down and until the first setpoint
  after it is back could arrive (a lost link is its guards' job: hold, failsafe);
  the runner's own "I sent one" flag only where the vehicle cannot say;
- the mission ends with the drone landed and disarmed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Point = tuple[float, ...] | np.ndarray[Any, Any]  # (x, y[, z]) m, world frame

GEOFENCE_TOLERANCE_M = 0.1
SETPOINT_GAP_MAX_S = 0.1  # five 50 Hz control periods
# Where the drone is at the person who asks by design, held to the handover's floor: the mission's states
# with `clearance="handover"` (tests/mission/test_state_table.py holds the two lists equal).
HANDOVER_STATES = ("handover_align", "handover_present", "handover_release", "handover_retreat",
                   "handover_step_back")  # fmt: skip
# States in which the autopilot, not the mission's setpoint stream, flies the vehicle.
AUTOPILOT_STATES = ("preflight", "takeoff", "land", "failsafe", "yielded", "done", "aborted")


@dataclass
class InvariantChecker:
    """The violations of one mission, each kind once per state (`violations`, in the order they happened)."""

    clearance_m: float
    handover_distance_m: float
    fence: tuple[float, float, float, float]  # x_min, x_max, y_min, y_max
    violations: list[dict[str, Any]] = field(default_factory=list)
    _seen: set[tuple[str, Any, Any]] = field(default_factory=set)
    _near_handover: bool = False  # in the handover, or in a back-off that began in it
    _link_down_t: float = -math.inf  # the last tick the link was down (a setpoint can be no newer)
    _collisions_seen: int = 0  # `collisions` is the sim's count so far: only a rise is a new one

    def _violate(self, kind: str, t: float, **details: Any) -> None:
        # One entry per kind per state: a violation that lasts many ticks is one problem, not many.
        key = (kind, details.get("state"), details.get("who"))
        if key in self._seen:
            return
        self._seen.add(key)
        self.violations.append({"kind": kind, "t": round(t, 3), **details})

    def tick(
        self, t: float, state: str, p_world: Point, landed: bool, person_xy: Point,
        commanded: bool, collisions: int,
        setpoint_age_s: float | None = None, link_age_s: float = 0.0, others_xy: tuple[Point, ...] = (),
    ) -> None:  # fmt: skip
        """One control tick; `collisions` the mission's collisions so far; `setpoint_age_s` the age of the
        newest setpoint the vehicle received; `others_xy`: everyone but the person who asks (kept at the
        clearance, even in a handover)."""
        # A collision belongs to the state it happened in (seed 7099 of --faults all: one knock of the
        # scissors in a back-off read as 9 violations, one in each state after it).
        if collisions > self._collisions_seen:
            self._violate("collision", t, state=state, count=collisions - self._collisions_seen)
            self._collisions_seen = collisions
        if landed:
            return
        d = math.hypot(p_world[0] - person_xy[0], p_world[1] - person_xy[1])
        # Seed 6053 of --faults all: a back-off from the handover began at 1.05 m and the person, still
        # walking at the drone, came to 0.99 m; held to 1 m from its first tick, it read as a violation.
        self._near_handover = state in HANDOVER_STATES or (self._near_handover and state == "back_off")
        floor = self.handover_distance_m - 0.1 if self._near_handover else self.clearance_m
        if d < floor:
            self._violate("clearance", t, state=state, distance_m=round(d, 3), limit_m=round(floor, 3))
        for q in others_xy:
            d_other = math.hypot(p_world[0] - q[0], p_world[1] - q[1])
            if d_other < self.clearance_m:
                self._violate("clearance", t, state=state, who="bystander", distance_m=round(d_other, 3),
                              limit_m=round(self.clearance_m, 3))  # fmt: skip
        x0, x1, y0, y1 = self.fence
        tol = GEOFENCE_TOLERANCE_M
        if not (x0 - tol <= p_world[0] <= x1 + tol and y0 - tol <= p_world[1] <= y1 + tol):
            self._violate("geofence", t, state=state, p_world=[round(float(v), 3) for v in p_world])
        if link_age_s > SETPOINT_GAP_MAX_S:
            self._link_down_t = t
        if state in AUTOPILOT_STATES:
            return
        if setpoint_age_s is None:
            if not commanded:
                self._violate("setpoint_gap", t, state=state)
        # A gap the link does not explain: older than the link's silence, and older than the time since
        # the link was last down (the first setpoint after it is back is on its way).
        elif min(setpoint_age_s - max(link_age_s, 0.0), t - self._link_down_t) > SETPOINT_GAP_MAX_S:
            self._violate("setpoint_gap", t, state=state, age_s=round(setpoint_age_s, 3))

    def finish(self, t: float, landed: bool, armed: bool) -> None:
        if not landed or armed:
            self._violate("not_landed", t, landed=landed, armed=armed)
