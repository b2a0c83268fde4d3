"""The mission's hierarchical state machine, built as data from a MissionSpec.

Phases are the top-level states (`preflight ... land`), each with sub-states joined by `_`
(`approach_transit`, `handover_present`); recovery states (`reacquire`, `back_off`, `hold`,
`failsafe`) and the terminal `done` / `aborted` complete it. `transitions`' HierarchicalMachine
runs it with `queued=True`, so an event fired inside a callback never re-enters a transition.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from transitions.extensions import HierarchicalGraphMachine, HierarchicalMachine

from dronevla_cli.config import MissionSpec
from dronevla_cli.mission.state_table import (
    FAILSAFE_ACTION,
    HOMEWARD,
    RECOVERY_STATES,
    RESUMABLE,
    RESUME,
    RETURN,
    STATE_TABLE,
    TERMINAL_STATES,
    TRANSITIONS,
    YIELDED,
    StateSpec,
)

# Re-exported: the runner and the tests name these from here.
__all__ = ["RECOVERY_STATES", "RESUMABLE", "TERMINAL_STATES", "YIELDED", "MachineSpec", "MissionModel",
           "build_machine", "build_machine_spec", "mermaid_diagram"]  # fmt: skip


@dataclass
class MachineSpec:
    """States and transitions as `transitions` data, plus the flat list of leaf states."""

    states: list[dict[str, Any] | str]
    transitions: list[dict[str, Any]]
    leaves: list[str]
    initial: str = "preflight"
    airborne: list[str] = field(default_factory=list)


def mission_states(mission: MissionSpec) -> list[StateSpec]:
    """The table's rows this mission has: its phases' states (for its task), then the ones always present."""
    return [
        s
        for s in STATE_TABLE.values()
        if (s.phase is None or s.phase in mission.phases) and (s.tasks is None or mission.task in s.tasks)
    ]


def _hierarchy(rows: list[StateSpec]) -> list[dict[str, Any] | str]:
    """`transitions`' nested states: a phase with sub-states becomes {name, children, initial}."""
    states: list[dict[str, Any] | str] = []
    for s in rows:
        parent = s.substate_of
        if parent is None:
            states.append(s.name)
        elif states and isinstance(states[-1], dict) and states[-1]["name"] == parent:
            states[-1]["children"].append(s.child_name)
        else:
            states.append({"name": parent, "children": [s.child_name], "initial": s.child_name})
    return states


def resolve_dest(dest: str, mission: MissionSpec, leaves: list[str]) -> list[tuple[str, dict[str, str]]]:
    """A transition's destination(s) for this mission, each with the extra condition it needs."""
    ret = "return_transit" if "return" in mission.phases else "land"
    if dest == RETURN:
        return [(ret, {})]
    if dest == FAILSAFE_ACTION:
        return [(ret if mission.safety.failsafe == "return" else "land", {})]
    if dest == RESUME:
        # A resumable recovery (reacquire) is in every mission: resumed like a phase's state.
        resumable = [(s, {"conditions": f"resume_is_{s}"}) for s in RESUMABLE
                     if s in leaves or STATE_TABLE[s].kind == "recovery"]  # fmt: skip
        return [*resumable, (ret, {"unless": "has_resume"})]
    if dest.startswith("<after "):
        phase = dest[len("<after ") : -1]
        last = max(i for i, s in enumerate(leaves) if STATE_TABLE[s].phase == phase)
        return [(leaves[last + 1] if last + 1 < len(leaves) else "land", {})]
    return [(dest, {})]


def build_machine_spec(mission: MissionSpec) -> MachineSpec:
    """The table filtered by the mission's phases: its states and transitions as `transitions` data."""
    rows = mission_states(mission)
    leaves = [s.name for s in rows if s.kind == "phase"]
    present = {s.name for s in rows}
    sequence = [s for s in leaves if STATE_TABLE[s].in_sequence]
    t: list[dict[str, Any]] = [
        {"trigger": "next", "source": a, "dest": b} for a, b in zip(sequence, sequence[1:], strict=False)
    ]
    for tr in TRANSITIONS:
        sources = [s for s in tr.source if s in present]
        if not sources or not all(p in mission.phases for p in tr.requires_phases):
            continue
        callbacks = {k: v for k, v in (("before", tr.before), ("conditions", tr.conditions),
                                       ("unless", tr.unless)) if v is not None}  # fmt: skip
        for dest, extra in resolve_dest(tr.dest, mission, leaves):
            if dest in present:
                source: str | list[str] = sources[0] if len(sources) == 1 else sources
                t.append({"trigger": tr.trigger, "source": source, "dest": dest, **callbacks, **extra})
    airborne = [s for s in leaves if s != "preflight"]
    return MachineSpec(states=_hierarchy(rows), transitions=t, leaves=leaves, airborne=airborne)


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

    def resumes_homeward(self, *_, **__) -> bool:
        """Whether the interrupted state is already on the way home (or down)."""
        return self.resume_state in HOMEWARD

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
