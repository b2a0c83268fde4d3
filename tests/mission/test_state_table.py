"""The state table is the one source of the machine: every column reaches the built machine or the runner."""

import pytest

from dronevla_cli.config import load_mission
from dronevla_cli.mission import runner
from dronevla_cli.mission.phases import BEHAVIOURS
from dronevla_cli.mission.state_table import STATE_TABLE, TERMINAL_STATES, TRANSITIONS
from dronevla_cli.mission.states import MissionModel, build_machine, build_machine_spec
from dronevla_cli.resources import MISSIONS_DIR

MISSIONS = ["fetch_and_handover", "fetch_to_dropzone", "survey"]
PLACEHOLDERS = ("<return>", "<resume>", "<failsafe action>")


def test_every_state_but_the_terminal_ones_has_a_behaviour_and_no_behaviour_is_extra():
    assert set(BEHAVIOURS) == set(STATE_TABLE) - set(TERMINAL_STATES)


def test_every_transition_names_known_states_and_model_callbacks():
    model = MissionModel()
    for t in TRANSITIONS:
        assert set(t.source) <= set(STATE_TABLE), t
        assert t.dest in STATE_TABLE or t.dest in PLACEHOLDERS or t.dest.startswith("<after "), t
        for name in (t.before, t.conditions, t.unless):
            assert name is None or callable(getattr(model, name, None)), (t, name)


@pytest.mark.parametrize("name", MISSIONS)
def test_the_clearance_and_resume_columns_are_what_the_machine_accepts(name):
    mission = load_mission(MISSIONS_DIR / f"{name}.yaml")
    spec = build_machine_spec(mission)
    machine = build_machine(mission, MissionModel())
    states = spec.leaves + ["reacquire", "back_off", "hold", "failsafe"]
    guarded = {s for s in states if "person_too_close" in machine.get_triggers(s)}
    assert guarded == {s for s in states if STATE_TABLE[s].clearance != "exempt"}
    assert {"reacquire", "hold"} <= guarded  # a person may walk up to a hovering drone
    # In the handover only a person who walks at the drone trips it (mission/guards.py).
    assert ("handover_present" in guarded) == (name == "fetch_and_handover")
    assert STATE_TABLE["handover_present"].clearance == "handover" and "back_off" not in guarded
    assert ("approach_align" in guarded) == (name != "survey")
    resumed = {t["dest"] for t in spec.transitions if t["trigger"] == "clear" and "conditions" in t}
    assert resumed == {s for s in states if STATE_TABLE[s].resumable}


def test_the_runners_perception_sets_are_the_tables_columns():
    assert {n for n, s in STATE_TABLE.items() if s.perception == "full"} == runner.FULL_PERCEPTION
    assert "survey_scan" in runner.DETECT_TARGET and "handover_present" not in runner.DETECT_TARGET
    assert {"approach_transit", "deliver_transit", "return_transit"} == runner.TRANSIT_LEGS


def test_a_task_selects_rows_too():
    place = build_machine_spec(load_mission(MISSIONS_DIR / "fetch_to_dropzone.yaml")).leaves
    person = build_machine_spec(load_mission(MISSIONS_DIR / "fetch_and_handover.yaml")).leaves
    assert "deliver_place" in place and "deliver_place" not in person


def test_the_invariant_checker_holds_to_the_handover_floor_exactly_the_handover_states():
    from dronevla_cli.backends.invariants import HANDOVER_STATES
    from dronevla_cli.mission.state_table import STATE_TABLE

    handover = {name for name, spec in STATE_TABLE.items() if spec.clearance == "handover"}
    assert set(HANDOVER_STATES) == handover
