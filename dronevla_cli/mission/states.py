"""The mission's hierarchical state machine, built as data from a MissionSpec.

Phases are the top-level states (`preflight ... land`), each with sub-states joined by `_`
(`approach_transit`, `handover_present`); recovery states (`reacquire`, `back_off`, `hold`,
`failsafe`) and the terminal `done` / `aborted` complete it. `transitions`' HierarchicalMachine
runs it with `queued=True`, so an event fired inside a callback never re-enters a transition.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from transitions.extensions import HierarchicalGraphMachine, HierarchicalMachine

from dronevla_cli.config import MissionSpec

# Sub-states of each phase, in the order `next` walks them. Phases not listed have none.
SUBSTATES: dict[str, tuple[str, ...]] = {
    "survey": ("scan", "move"),
    "approach": ("transit", "align"),
    "grasp": ("servo", "close", "verify", "back_off"),
    "deliver": ("lift", "transit", "place"),
    "handover": ("align", "present", "release", "retreat"),
    "return": ("transit",),
}
RECOVERY_STATES = ("reacquire", "back_off", "hold", "failsafe")
TERMINAL_STATES = ("done", "aborted")
# States the "person too close" guard does not apply to: inside the handover the drone is meant to be
# closer than the clearance, and on the ground it cannot back off.
# The autopilot took over (a failsafe, a pilot): the mission only watches until landed and disarmed.
YIELDED = "yielded"
CLEARANCE_EXEMPT = ("preflight", "takeoff", "land", YIELDED, "handover_align", "handover_present",
                    "handover_release", "handover_retreat", "back_off", "failsafe", *TERMINAL_STATES)  # fmt: skip
# States the back-off and link-hold recoveries may resume.
RESUMABLE = ("survey_scan", "survey_move", "approach_transit", "approach_align", "deliver_transit",
             "return_transit", "grasp_servo")  # fmt: skip


def _leaf_names(phase: str, task: str) -> list[str]:
    subs = SUBSTATES.get(phase, ())
    if phase == "deliver":
        # Only a fetch-to-place mission sets the object down; a handover mission delivers to the person.
        subs = ("lift", "transit", "place") if task == "fetch_to_place" else ("lift", "transit")
    if phase == "survey" and not subs:
        return [phase]
    return [f"{phase}_{s}" for s in subs] if subs else [phase]


@dataclass
class MachineSpec:
    """States and transitions as `transitions` data, plus the flat list of leaf states."""

    states: list[dict | str]
    transitions: list[dict]
    leaves: list[str]
    initial: str = "preflight"
    airborne: list[str] = field(default_factory=list)


def build_machine_spec(mission: MissionSpec) -> MachineSpec:
    """Turn the mission's phase list into state and transition definitions."""
    states: list[dict | str] = []
    leaves: list[str] = []
    task = mission.task
    for phase in mission.phases:
        names = _leaf_names(phase, task)
        leaves += names
        if names == [phase]:
            states.append(phase)
        else:
            children = [n[len(phase) + 1 :] for n in names]
            states.append({"name": phase, "children": children, "initial": children[0]})
    states += list(RECOVERY_STATES) + [YIELDED] + list(TERMINAL_STATES)

    t: list[dict] = []
    # `next`: each leaf to the following one. For a survey task, survey hands over to return.
    for a, b in zip(leaves, leaves[1:], strict=False):
        t.append({"trigger": "next", "source": a, "dest": b})
    airborne = [s for s in leaves if s not in ("preflight",)]
    if "survey" in mission.phases:
        survey_leaves = [s for s in leaves if s.startswith("survey")]
        # After each scan the survey either moves to its next view or is finished.
        t.append({"trigger": "surveyed", "source": survey_leaves, "dest": _first_after(leaves, "survey")})
        t.append({"trigger": "next_view", "source": "survey_move", "dest": "survey_scan"})
    ret = "return_transit" if "return" in mission.phases else "land"
    if "locate" in mission.phases:
        t.append({"trigger": "not_found", "source": "locate", "dest": ret, "before": "mark_not_found"})
        # A resurvey first flies to a fresh viewpoint clear of the table, then scans from there.
        t.append({"trigger": "resurvey", "source": ["locate", "reacquire"], "dest": "survey_move"})
        # A task queue: after a delivery, locate the next object instead of returning (one per leg).
        done_with_one = [s for s in ("handover_retreat", "deliver_place") if s in leaves]
        if done_with_one:
            t.append({"trigger": "next_task", "source": done_with_one, "dest": "locate"})
    if "approach" in mission.phases:
        lose_from = ["approach_align", "grasp_servo"]
        t.append({"trigger": "target_lost", "source": lose_from, "dest": "reacquire"})
        t.append({"trigger": "reacquired", "source": "reacquire", "dest": "approach_align"})
    if "grasp" in mission.phases:
        t.append(
            {"trigger": "grasp_missed", "source": ["grasp_servo", "grasp_close", "grasp_verify"], "dest": "grasp_back_off"}
        )
        t.append({"trigger": "retry", "source": "grasp_back_off", "dest": "approach_align"})
        t.append({"trigger": "give_up", "source": "grasp_back_off", "dest": ret, "before": "mark_aborted"})
        # `next` out of grasp_verify skips the back-off (it only runs after a miss).
        t = [x for x in t if not (x["trigger"] == "next" and x["source"] == "grasp_verify")]
        t.append({"trigger": "next", "source": "grasp_verify", "dest": _first_after(leaves, "grasp")})
        t = [x for x in t if not (x["trigger"] == "next" and x["source"] == "grasp_back_off")]
    holding = [
        s for s in ("deliver_lift", "deliver_transit", "handover_align", "handover_present") if s in leaves
    ]
    if holding:
        # Finger feedback says the object is gone: it slipped. Never go on to the person without it.
        t.append({"trigger": "object_dropped", "source": holding, "dest": ret, "before": "mark_dropped"})
    if "handover" in mission.phases and "deliver" in mission.phases:
        t.append({"trigger": "person_moved", "source": "handover_align", "dest": "deliver_transit"})
    if "handover" in mission.phases:
        t.append({"trigger": "no_hand", "source": "handover_present", "dest": "handover_retreat",
                  "before": "mark_no_hand"})  # fmt: skip
    # Safety guards and recoveries.
    exposed = [s for s in airborne if s not in CLEARANCE_EXEMPT]
    t.append({"trigger": "person_too_close", "source": exposed, "dest": "back_off"})
    for dest in [s for s in RESUMABLE if s in leaves]:
        t.append({"trigger": "clear", "source": "back_off", "dest": dest, "conditions": f"resume_is_{dest}"})
        t.append(
            {"trigger": "link_restored", "source": "hold", "dest": dest, "conditions": f"resume_is_{dest}"}
        )
    t.append({"trigger": "clear", "source": "back_off", "dest": ret, "unless": "has_resume"})
    t.append({"trigger": "link_restored", "source": "hold", "dest": ret, "unless": "has_resume"})
    no_return = ("return_transit", "land")
    t.append({"trigger": "battery_low", "source": [s for s in airborne if s not in (*no_return, "takeoff")]
              + ["back_off", "hold", "reacquire"], "dest": ret, "before": "mark_battery_low"})  # fmt: skip
    t.append({"trigger": "link_degraded", "source": [s for s in airborne if s != "land"] + ["reacquire"],
              "dest": "hold"})  # fmt: skip
    t.append({"trigger": "link_lost", "source": [*airborne, "back_off", "hold", "reacquire"], "dest": "failsafe",
              "before": "mark_aborted"})  # fmt: skip
    t.append(
        {
            "trigger": "next",
            "source": "failsafe",
            "dest": ret if mission.safety.failsafe == "return" else "land",
        }
    )
    t.append({"trigger": "abort", "source": "preflight", "dest": "aborted", "before": "mark_aborted"})
    t.append({"trigger": "abort", "source": "takeoff", "dest": "land", "before": "mark_aborted"})
    t.append({"trigger": "abort", "source": [s for s in airborne if s not in (*no_return, "takeoff")]
              + list(RECOVERY_STATES), "dest": ret, "before": "mark_aborted"})  # fmt: skip
    if ret != "land":
        t.append({"trigger": "abort", "source": "return_transit", "dest": "land", "before": "mark_aborted"})
    t.append(
        {
            "trigger": "land_now",
            "source": [*airborne, *RECOVERY_STATES],
            "dest": "land",
            "before": "mark_aborted",
        }
    )
    t.append({"trigger": "landed", "source": "land", "dest": "done", "conditions": "succeeded"})
    t.append({"trigger": "landed", "source": "land", "dest": "aborted", "unless": "succeeded"})
    t.append(
        {"trigger": "fail", "source": [*leaves, *RECOVERY_STATES], "dest": "aborted", "before": "mark_failed"}
    )
    # Outranks everything in the air: never fight the autopilot; it ends only on the ground, disarmed.
    t.append({"trigger": "autopilot_took_over", "source": [*airborne, *RECOVERY_STATES], "dest": YIELDED,
              "before": "mark_took_over"})  # fmt: skip
    t.append({"trigger": "landed", "source": YIELDED, "dest": "aborted"})
    t.append({"trigger": "fail", "source": YIELDED, "dest": "aborted", "before": "mark_failed"})
    return MachineSpec(states=states, transitions=t, leaves=leaves, airborne=airborne)


def _first_after(leaves: list[str], phase: str) -> str:
    rest = [s for s in leaves if not (s == phase or s.startswith(phase + "_"))]
    after = [
        s for s in rest if leaves.index(s) > max(i for i, s2 in enumerate(leaves) if s2.startswith(phase))
    ]
    return after[0] if after else "land"


class MissionModel:
    """The object the machine drives: outcome bookkeeping and the conditions transitions check."""

    def __init__(self, resumable: tuple[str, ...] = RESUMABLE):
        # Set once: delivered / not_found / aborted / failed / surveyed / autopilot_took_over.
        self.outcome: str | None = None
        self.reason: str = ""
        self.resume_state: str | None = None
        self.delivered = False
        for name in resumable:
            setattr(self, f"resume_is_{name}", self._resume_checker(name))

    def _resume_checker(self, name: str) -> Callable[[], bool]:
        return lambda *_, **__: self.resume_state == name

    def has_resume(self, *_, **__) -> bool:
        return self.resume_state is not None

    def succeeded(self, *_, **__) -> bool:
        return self.outcome in (None, "delivered", "surveyed") and self.delivered

    def _mark(self, outcome: str) -> None:
        if self.outcome is None:
            self.outcome = outcome

    def mark_not_found(self, *_, **__) -> None:
        self._mark("not_found")

    def mark_aborted(self, *_, **__) -> None:
        self._mark("aborted")

    def mark_failed(self, *_, **__) -> None:
        self.outcome = "failed"

    def mark_took_over(self, *_, **__) -> None:
        if self.outcome != "failed":
            self.outcome = "autopilot_took_over"

    def mark_battery_low(self, *_, **__) -> None:
        self._mark("aborted")
        self.reason = self.reason or "the battery reached its reserve: returned home"

    def mark_dropped(self, *_, **__) -> None:
        self._mark("aborted")
        self.reason = self.reason or "the object slipped out of the gripper during delivery"

    def mark_no_hand(self, *_, **__) -> None:
        self._mark("aborted")
        self.reason = self.reason or "no hand reached for the object within the handover timeout"


def build_machine(mission: MissionSpec, model: MissionModel, graph: bool = False) -> HierarchicalMachine:
    """A (graph-capable when `graph`) HierarchicalMachine driving `model`."""
    spec = build_machine_spec(mission)
    cls = HierarchicalGraphMachine if graph else HierarchicalMachine
    kwargs = {"graph_engine": "mermaid"} if graph else {}
    return cls(
        model=model,
        states=spec.states,
        transitions=spec.transitions,
        initial=spec.initial,
        queued=True,
        auto_transitions=False,
        ignore_invalid_triggers=False,
        **kwargs,
    )


def mermaid_diagram(mission: MissionSpec) -> str:
    """The mission's state diagram as Mermaid text (no graphviz needed)."""
    model = MissionModel()
    build_machine(mission, model, graph=True)
    return model.get_graph().draw(None)
