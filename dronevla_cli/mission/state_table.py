"""The mission's state machine as one table: every state once with its properties, every transition once.

    from dronevla_cli.mission.state_table import STATE_TABLE, TRANSITIONS
    STATE_TABLE["approach_align"].perception      # 'full'

A mission file's `phases:` selects rows (`mission/states.py` builds the `transitions` machine from
them); the runner reads a state's perception level here, the guards its clearance rule and timeout
event, the recoveries whether it may be resumed; `docs/STATES.md` is printed from this table.
A transition's `source` names states, or groups of them defined below from the table's columns; its
`dest` names a state or one of the placeholders RETURN, RESUME, FAILSAFE_ACTION and `after(phase)`,
which depend on the mission (`states.resolve_dest`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Perception = Literal["full", "watch", "none"]
Clearance = Literal["back_off", "handover", "exempt"]
Kind = Literal["phase", "recovery", "yielded", "terminal"]


@dataclass(frozen=True)
class StateSpec:
    """One state of the mission machine.

    phase: the mission phase whose presence selects it (None: always present).
    perception: camera frames at the perception rate ("full"), at WATCH_HZ for people only ("watch"),
      or none ("none": the sim renders nothing, faster).
    detects_target: the detector looks for the target query in its frames.
    timeout_event: what its timeout fires; None: it has none, or times itself (`reacquire`).
    clearance: "back_off" when a person within the separation distance sends it to `back_off`;
      "exempt" where that guard does not fire: on the ground, inside the handover (the drone is meant
      to be close), already backing off, in the link-loss failsafe (the autopilot's own failsafe
      flies), or watching the autopilot. `reacquire` and `hold` are guarded. "handover": the drone is
      meant to be close, so only a person who walks at it sends it to `back_off`, at the separation
      distance over the handover's floor (handover distance - 0.1 m) instead of the clearance.
    resumable: `back_off` and `hold` resume it once the person is clear / the link is back; a back-off
      from `hold` resumes the state the hold interrupted.
    transit: it flies a planned leg, and telemetry names the leg.
    in_sequence: `next` enters it from the state before and leaves it to the one after (the grasp
      back-off is entered only after a miss).
    tasks: the mission tasks it exists for (None: every task).
    resume_as: what a back-off from it resumes instead of RETURN (a handover not yet released starts
      again from the delivery leg, to wherever the person now stands).
    """

    name: str
    kind: Kind
    phase: str | None
    perception: Perception = "none"
    detects_target: bool = False
    timeout_event: str | None = "abort"
    clearance: Clearance = "back_off"
    resumable: bool = False
    transit: bool = False
    in_sequence: bool = True
    tasks: tuple[str, ...] | None = None
    resume_as: str | None = None

    @property
    def substate_of(self) -> str | None:
        """The parent state in the hierarchical machine (`approach` for `approach_align`), or None."""
        if self.kind == "phase" and self.phase is not None and self.name != self.phase:
            return self.phase
        return None

    @property
    def child_name(self) -> str:
        """Its name inside its parent (`align` for `approach_align`)."""
        parent = self.substate_of
        return self.name if parent is None else self.name[len(parent) + 1 :]


def _phase(name: str, phase: str, perception: Perception = "none", **kw: object) -> StateSpec:
    return StateSpec(name, "phase", phase, perception, **kw)  # type: ignore[arg-type]


# In the order `next` walks them; phases in config.PHASES order.
_ROWS: tuple[StateSpec, ...] = (
    _phase("preflight", "preflight", clearance="exempt"),
    _phase("takeoff", "takeoff", clearance="exempt"),
    _phase("survey_scan", "survey", "full", detects_target=True, timeout_event="surveyed", resumable=True),
    _phase("survey_move", "survey", "watch", timeout_event="surveyed", resumable=True),
    _phase("locate", "locate"),
    _phase("plan", "plan"),
    _phase("approach_transit", "approach", "watch", resumable=True, transit=True),
    _phase("approach_align", "approach", "full", detects_target=True, timeout_event="target_lost",
           resumable=True),
    # A back-off from the servo moved the drone off its line in over the table: align again from the
    # pre-grasp pose (servoing in from where the back-off ended dragged a finger through the apple: seed 111).
    _phase("grasp_servo", "grasp", "full", detects_target=True, timeout_event="grasp_missed", resumable=True,
           resume_as="approach_align"),
    _phase("grasp_close", "grasp", "full", detects_target=True, timeout_event="grasp_missed"),
    _phase("grasp_verify", "grasp", "full", detects_target=True, timeout_event="grasp_missed",
           resumable=True),
    # A person who comes too close while it backs off from a miss: the drone backs away from them, then
    # this back-off goes on to its retry (it returned home: seeds 7921, 8044 of --faults all).
    _phase("grasp_back_off", "grasp", timeout_event="give_up", in_sequence=False, resumable=True),
    # A back-off from the lift holds the object: it goes on to the delivery leg, not home.
    _phase("deliver_lift", "deliver", "watch", resume_as="deliver_transit"),
    _phase("deliver_transit", "deliver", "watch", resumable=True, transit=True),
    # Only a fetch-to-place mission sets the object down; a handover mission delivers to the person.
    _phase("deliver_place", "deliver", "watch", tasks=("fetch_to_place",)),
    _phase("handover_align", "handover", "full", clearance="handover", resume_as="deliver_transit"),
    _phase("handover_present", "handover", "full", timeout_event="no_hand", clearance="handover",
           resume_as="deliver_transit"),
    _phase("handover_release", "handover", "full", timeout_event="next", clearance="handover"),
    _phase("handover_retreat", "handover", "watch", timeout_event="next", clearance="handover"),
    # No hand came and a try is left: back away with the object, look, align again (or, timed out, give up).
    _phase("handover_step_back", "handover", "full", timeout_event="no_hand", clearance="handover",
           resume_as="deliver_transit", in_sequence=False),
    _phase("return_transit", "return", "watch", timeout_event="land_now", resumable=True, transit=True),
    _phase("land", "land", timeout_event="fail", clearance="exempt"),
    # Reacquiring hovers at the pre-grasp pose and holding keeps its place: a person may walk up to either,
    # so both back off at the separation distance like any state in the air; a back-off resumes the scan.
    StateSpec("reacquire", "recovery", None, "full", detects_target=True, timeout_event=None, resumable=True),
    StateSpec("back_off", "recovery", None, "watch", clearance="exempt"),
    StateSpec("hold", "recovery", None, "watch", timeout_event="link_lost"),
    StateSpec("failsafe", "recovery", None, "watch", timeout_event="land_now", clearance="exempt"),
    # The autopilot took over (a failsafe, a pilot): the mission only watches until landed and disarmed.
    StateSpec("yielded", "yielded", None, timeout_event="fail", clearance="exempt"),
    StateSpec("done", "terminal", None, timeout_event=None, clearance="exempt"),
    StateSpec("aborted", "terminal", None, timeout_event=None, clearance="exempt"),
)  # fmt: skip
STATE_TABLE: dict[str, StateSpec] = {s.name: s for s in _ROWS}

RECOVERY_STATES = tuple(s.name for s in _ROWS if s.kind == "recovery")
TERMINAL_STATES = tuple(s.name for s in _ROWS if s.kind == "terminal")
YIELDED = "yielded"
RESUMABLE = tuple(s.name for s in _ROWS if s.resumable)
# Phase states in the air: every one after preflight.
IN_FLIGHT = tuple(s.name for s in _ROWS if s.kind == "phase" and s.name != "preflight")
PHASE_STATES = tuple(s.name for s in _ROWS if s.kind == "phase")
# Not sent home by an abort or a low battery: not up yet, already on the way home, or landing.
HOMEWARD = ("takeoff", "return_transit", "land")
_CLEARANCE_GUARDED = tuple(s.name for s in _ROWS if s.clearance != "exempt")
# Finger feedback can tell the object slipped out: states that carry it towards the person or place.
_HOLDING = ("deliver_lift", "deliver_transit", "handover_align", "handover_present", "handover_step_back")
_AT_THE_PERSON = ("handover_align", "handover_present", "handover_release", "handover_retreat",
                  "handover_step_back")

RETURN = "<return>"  # return_transit when the mission has a return phase, else land
RESUME = "<resume>"  # the interrupted state if resumable (model.resume_state), else RETURN
FAILSAFE_ACTION = "<failsafe action>"  # RETURN or land, as the mission's safety.failsafe says


def after(phase: str) -> str:
    """Placeholder: the first state after `phase`'s states (land when none)."""
    return f"<after {phase}>"


def _but(states: tuple[str, ...], *left_out: str) -> tuple[str, ...]:
    return tuple(s for s in states if s not in left_out)


@dataclass(frozen=True)
class Transition:
    """One transition; sources and destinations missing from a mission are left out when it is built.

    requires_phases: it exists only when the mission has all these phases.
    before / conditions / unless: names of MissionModel methods (`transitions`' callbacks)."""

    trigger: str
    source: tuple[str, ...]
    dest: str
    before: str | None = None
    conditions: str | None = None
    unless: str | None = None
    requires_phases: tuple[str, ...] = ()


def _t(trigger: str, source: str | tuple[str, ...], dest: str, **kw: object) -> Transition:
    return Transition(trigger, (source,) if isinstance(source, str) else source, dest, **kw)  # type: ignore[arg-type]


# `next` between consecutive states of the sequence is implied by the table (in_sequence); the rest:
TRANSITIONS: tuple[Transition, ...] = (
    # After each scan the survey either moves to its next view or is finished.
    _t("surveyed", ("survey_scan", "survey_move"), after("survey")),
    _t("next_view", "survey_move", "survey_scan"),
    _t("not_found", "locate", RETURN, before="mark_not_found"),
    # A resurvey first flies to a fresh viewpoint clear of the table, then scans from there.
    _t("resurvey", ("locate", "reacquire"), "survey_move", requires_phases=("locate",)),
    # A task queue: after a delivery, locate the next object instead of returning (one per leg).
    _t("next_task", ("handover_retreat", "deliver_place"), "locate"),
    _t("target_lost", ("approach_align", "grasp_servo"), "reacquire", requires_phases=("approach",)),
    _t("reacquired", "reacquire", "approach_align"),
    _t("grasp_missed", ("grasp_servo", "grasp_close", "grasp_verify"), "grasp_back_off"),
    _t("retry", "grasp_back_off", "approach_align"),
    _t("give_up", "grasp_back_off", RETURN, before="mark_aborted"),
    # Finger feedback says the object is gone: it slipped. Never go on to the person without it.
    _t("object_dropped", _HOLDING, RETURN, before="mark_dropped"),
    _t("person_moved", "handover_align", "deliver_transit"),
    _t("no_hand", ("handover_present", "handover_step_back"), "handover_retreat", before="mark_no_hand"),
    # No hand yet, a try left: back away with the object, look at the person again, and align once more.
    _t("hand_not_taken", "handover_present", "handover_step_back"),
    _t("hand_over_again", "handover_step_back", "handover_align"),
    # Safety guards and recoveries.
    _t("person_too_close", _CLEARANCE_GUARDED, "back_off"),
    _t("clear", "back_off", RESUME),
    _t("link_restored", "hold", RESUME),
    _t("battery_low", (*_but(IN_FLIGHT, *HOMEWARD, *_AT_THE_PERSON), "reacquire"), RETURN,
       before="mark_battery_low"),
    # At the person the drone is inside the clearance by design: it backs away to the pre-handover pose first
    # (with the object), not straight into the return leg within their clearance (seed 1064: 0.964 m). A
    # release or retreat under way finishes (seconds, each bounded by its timeout) and then returns.
    _t("battery_low", ("handover_align", "handover_present", "handover_step_back"), "handover_retreat",
       before="mark_battery_low"),
    # A back-off or hold that resumes the way home already goes there: sending it home again would end the
    # back-off at once, and the person guard start it again, every tick (seeds 1064, 1080: 5,589 times).
    _t("battery_low", ("back_off", "hold"), RETURN, before="mark_battery_low", unless="resumes_homeward"),
    _t("link_degraded", (*_but(IN_FLIGHT, "land"), "reacquire"), "hold"),
    _t("link_lost", (*IN_FLIGHT, "back_off", "hold", "reacquire"), "failsafe", before="mark_aborted"),
    _t("next", "failsafe", FAILSAFE_ACTION),
    _t("abort", "preflight", "aborted", before="mark_aborted"),
    _t("abort", "takeoff", "land", before="mark_aborted"),
    _t("abort", (*_but(IN_FLIGHT, *HOMEWARD), *RECOVERY_STATES), RETURN, before="mark_aborted"),
    _t("abort", "return_transit", "land", before="mark_aborted"),
    _t("land_now", (*IN_FLIGHT, *RECOVERY_STATES), "land", before="mark_aborted"),
    _t("landed", "land", "done", conditions="succeeded"),
    _t("landed", "land", "aborted", unless="succeeded"),
    _t("fail", (*PHASE_STATES, *RECOVERY_STATES), "aborted", before="mark_failed"),
    # Outranks everything in the air: never fight the autopilot; it ends only on the ground, disarmed.
    _t("autopilot_took_over", (*IN_FLIGHT, *RECOVERY_STATES), YIELDED, before="mark_took_over"),
    _t("landed", YIELDED, "aborted"),
    _t("fail", YIELDED, "aborted", before="mark_failed"),
)  # fmt: skip

# The events mission/guards.py raises; those with a condition on a transition, the runner checks first.
GUARD_EVENTS = frozenset(
    {"autopilot_took_over", "link_lost", "link_degraded", "battery_low", "object_dropped", "person_too_close"}
)
CONDITIONAL_GUARD_EVENTS = GUARD_EVENTS & {tr.trigger for tr in TRANSITIONS if tr.conditions or tr.unless}
