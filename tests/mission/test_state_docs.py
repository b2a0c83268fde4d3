"""docs/STATES.md is the state table printed: a change to the table without the docs fails here."""

from dataclasses import replace
from pathlib import Path

from dronevla_cli.mission.state_docs import states_markdown
from dronevla_cli.mission.state_table import STATE_TABLE

DOC = Path(__file__).resolve().parents[2] / "docs" / "STATES.md"
REGENERATE = "python -m dronevla_cli.mission.state_docs > docs/STATES.md"


def test_the_states_doc_is_the_table_printed():
    assert DOC.read_text() == states_markdown(), f"docs/STATES.md is stale: {REGENERATE}"


def test_a_changed_row_makes_the_doc_stale(monkeypatch):
    monkeypatch.setitem(STATE_TABLE, "hold", replace(STATE_TABLE["hold"], perception="none"))
    text = states_markdown()
    assert text != DOC.read_text()
    assert "| `hold` | (recovery) | none |" in text
