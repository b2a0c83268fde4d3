"""docs/STATES.md, printed from the state table: every state's properties, every transition, the diagram.

    python -m dronevla_cli.mission.state_docs > docs/STATES.md

tests/mission/test_state_docs.py fails when the file and the table disagree.
"""

from __future__ import annotations

from dronevla_cli.config import load_mission
from dronevla_cli.mission.state_table import STATE_TABLE, TRANSITIONS, Transition
from dronevla_cli.mission.states import mermaid_diagram
from dronevla_cli.resources import MISSIONS_DIR

DIAGRAM_MISSION = "fetch_and_handover.yaml"


def _states_table() -> list[str]:
    rows = ["| state | selected by phase | perception | detects target | timeout fires | person too close "
            "| resumable | telemetry names its leg |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for s in STATE_TABLE.values():
        phase = s.phase or f"({s.kind})"
        if s.tasks:
            phase += f" ({', '.join(s.tasks)} only)"
        timeout = s.timeout_event or "-"
        flags = ["yes" if f else "-" for f in (s.detects_target, s.resumable, s.transit)]
        rows.append(f"| `{s.name}` | {phase} | {s.perception} | {flags[0]} | {timeout} | {s.clearance} "
                    f"| {flags[1]} | {flags[2]} |")  # fmt: skip
    return rows


def _when(t: Transition) -> str:
    parts = [f"needs {', '.join(t.requires_phases)}"] if t.requires_phases else []
    parts += [f"if {t.conditions}"] if t.conditions else []
    parts += [f"unless {t.unless}"] if t.unless else []
    parts += [f"then {t.before}"] if t.before else []
    return "; ".join(parts) or "-"


def _transitions_table() -> list[str]:
    sequence = " -> ".join(f"`{s.name}`" for s in STATE_TABLE.values() if s.kind == "phase" and s.in_sequence)
    rows = [f"`next` walks the sequence of the mission's states: {sequence}.", "",
            "| trigger | from | to | when / callback |", "|---|---|---|---|"]  # fmt: skip
    for t in TRANSITIONS:
        sources = ", ".join(f"`{s}`" for s in t.source)
        rows.append(f"| `{t.trigger}` | {sources} | `{t.dest}` | {_when(t)} |")
    return rows


def states_markdown() -> str:
    """The whole of docs/STATES.md."""
    mission = load_mission(MISSIONS_DIR / DIAGRAM_MISSION)
    lines = [
        "# The mission's states",
        "",
        "Printed from `dronevla_cli/mission/state_table.py` by",
        "`python -m dronevla_cli.mission.state_docs > docs/STATES.md`; do not edit by hand (a test",
        "compares). A mission file's `phases:` selects the rows; `<return>` is `return_transit` when the",
        "mission has a return phase, else `land`; `<resume>` the state a back-off or hold interrupted (if",
        "resumable), else `<return>`; `<failsafe action>` follows `safety.failsafe`; `<after survey>` is the",
        "first state after the survey. Sources and destinations a mission lacks are left out.",
        "",
        "## States",
        "",
        *_states_table(),
        "",
        "## Transitions",
        "",
        *_transitions_table(),
        "",
        f"## Diagram (missions/{DIAGRAM_MISSION})",
        "",
        "```mermaid",
        mermaid_diagram(mission).strip("\n"),
        "```",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(states_markdown(), end="")
