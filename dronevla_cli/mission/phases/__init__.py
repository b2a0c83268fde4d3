"""What the drone does in each state: one small behaviour class per state, one module per phase.

    phases = Phases(ctx)
    phases.enter("approach_align")          # on every state entry (resets ctx.entry)
    event = phases.tick("approach_align")   # every control tick: an event to fire, or None

A tick sets `ctx.setpoint` (or `ctx.velocity_cmd`) and returns the name of an event to fire, or None.
Phases use only perception outputs, the world model and telemetry: never the simulator.
"""

from __future__ import annotations

import numpy as np

from dronevla_cli.mission.context import MissionContext, StateEntry
from dronevla_cli.mission.guards import GUARD_MARGIN_M
from dronevla_cli.mission.phases.approach import ApproachAlign, ApproachTransit, Reacquire
from dronevla_cli.mission.phases.base import Behaviour
from dronevla_cli.mission.phases.deliver import DeliverLift, DeliverPlace, DeliverTransit
from dronevla_cli.mission.phases.grasp import GraspBackOff, GraspClose, GraspServo, GraspVerify
from dronevla_cli.mission.phases.handover import (
    HandoverAlign,
    HandoverPresent,
    HandoverRelease,
    HandoverRetreat,
    HandoverStepBack,
)
from dronevla_cli.mission.phases.landing import Land, ReturnTransit, Yielded
from dronevla_cli.mission.phases.locate import Locate, Plan
from dronevla_cli.mission.phases.preflight import Preflight, Takeoff
from dronevla_cli.mission.phases.safety import BackOff, Failsafe, Hold
from dronevla_cli.mission.phases.survey import SurveyMove, SurveyScan
from dronevla_cli.mission.separation import governed_setpoint, governed_velocity
from dronevla_cli.mission.state_table import STATE_TABLE

# Every state of mission/state_table.py but the terminal ones (tests/mission/test_phases.py checks it).
BEHAVIOURS: dict[str, type[Behaviour]] = {
    "preflight": Preflight,
    "takeoff": Takeoff,
    "survey_scan": SurveyScan,
    "survey_move": SurveyMove,
    "locate": Locate,
    "plan": Plan,
    "approach_transit": ApproachTransit,
    "approach_align": ApproachAlign,
    "grasp_servo": GraspServo,
    "grasp_close": GraspClose,
    "grasp_verify": GraspVerify,
    "grasp_back_off": GraspBackOff,
    "deliver_lift": DeliverLift,
    "deliver_transit": DeliverTransit,
    "deliver_place": DeliverPlace,
    "handover_align": HandoverAlign,
    "handover_present": HandoverPresent,
    "handover_release": HandoverRelease,
    "handover_retreat": HandoverRetreat,
    "handover_step_back": HandoverStepBack,
    "return_transit": ReturnTransit,
    "land": Land,
    "reacquire": Reacquire,
    "back_off": BackOff,
    "hold": Hold,
    "failsafe": Failsafe,
    "yielded": Yielded,
}


# The states the person guard sends to the back-off, but `hold`: there the autopilot holds, and nothing flies.
GOVERNED_STATES = frozenset(s for s in BEHAVIOURS if STATE_TABLE[s].clearance == "back_off" and s != "hold")


class Phases:
    """The behaviour of every state of the mission machine, over one mission context."""

    def __init__(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        self._by_state = {name: cls(ctx) for name, cls in BEHAVIOURS.items()}
        self._state: str | None = None

    def enter(self, state: str) -> None:
        """A state was entered: fresh per-state memory, then its behaviour's own entry."""
        resumed = self._state in ("back_off", "hold") and STATE_TABLE[state].resumable
        self._state = state
        self.ctx.entry = StateEntry(t0=self.ctx.t, resumed=resumed)
        behaviour = self._by_state.get(state)
        if behaviour is not None:
            behaviour.enter()

    def tick(self, state: str) -> str | None:
        """One control tick in `state`: the event its behaviour fires, or None. In a state the person guard
        watches, its command then closes on the nearest person no faster than S allows (speed and separation
        monitoring's speed reduction): else a drone sent to a point beside someone flies into S, backs off,
        and is sent there again."""
        behaviour = self._by_state.get(state)
        event = None if behaviour is None else behaviour.tick()
        if state in GOVERNED_STATES:
            ctx = self.ctx
            if ctx.velocity_cmd is not None:
                v, yaw_rate = ctx.velocity_cmd
                v_governed = governed_velocity(ctx, np.asarray(v, dtype=float), GUARD_MARGIN_M)
                ctx.velocity_cmd = v_governed, yaw_rate
            elif ctx.setpoint is not None:
                ctx.setpoint = governed_setpoint(ctx, ctx.setpoint, GUARD_MARGIN_M)
        return event
