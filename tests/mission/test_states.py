"""The mission machine as data: phases from the mission file, every transition and recovery reachable."""

import pytest

from dronevla_cli.config import load_mission
from dronevla_cli.mission.states import MissionModel, build_machine, build_machine_spec, mermaid_diagram
from dronevla_cli.resources import MISSIONS_DIR


def _machine(name="fetch_and_handover"):
    mission = load_mission(MISSIONS_DIR / f"{name}.yaml")
    model = MissionModel()
    machine = build_machine(mission, model)
    return mission, model, machine


def _walk(model, events):
    for e in events:
        model.trigger(e)
    return model.state


# preflight -> takeoff -> survey_scan, survey done -> locate, then `next` through every remaining leaf.
HAPPY = ["next", "next", "surveyed"] + ["next"] * 14


def test_happy_path_visits_every_phase_in_order():
    mission, model, _ = _machine()
    visited = [model.state]
    for e in HAPPY:
        model.trigger(e)
        visited.append(model.state)
    phases = [s.split("_")[0] for s in visited]
    order = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert order == mission.phases
    assert model.state == "land"
    model.delivered = True
    model.trigger("landed")
    assert model.state == "done"


def test_landing_without_delivery_ends_aborted():
    _, model, _ = _machine()
    _walk(model, ["next", "next"])
    model.trigger("abort")
    assert model.state == "return_transit" and model.outcome == "aborted"
    _walk(model, ["next", "landed"])
    assert model.state == "aborted"


def test_lost_target_reacquire_then_resurvey():
    _, model, _ = _machine()
    _walk(model, ["next", "next", "next", "surveyed", "next", "next", "next"])
    assert model.state == "approach_align"
    model.trigger("target_lost")
    assert model.state == "reacquire"
    model.trigger("reacquired")
    assert model.state == "approach_align"
    _walk(model, ["next", "target_lost", "resurvey"])
    assert model.state == "survey_move"  # to a fresh viewpoint, then scan
    model.trigger("next_view")
    assert model.state == "survey_scan"


def test_missed_grasp_backs_off_and_retries_or_gives_up():
    _, model, _ = _machine()
    _walk(model, ["next", "next", "next", "surveyed", "next", "next", "next", "next", "next", "next"])
    assert model.state == "grasp_verify"
    model.trigger("grasp_missed")
    assert model.state == "grasp_back_off"
    model.trigger("retry")
    assert model.state == "approach_align"
    _walk(model, ["next", "next", "grasp_missed", "give_up"])
    assert model.state == "return_transit" and model.outcome == "aborted"


def test_person_too_close_backs_off_and_resumes_the_interrupted_state():
    _, model, machine = _machine()
    _walk(model, ["next", "next", "next", "surveyed", "next", "next"])
    assert model.state == "approach_transit"
    model.resume_state = "approach_transit"
    model.trigger("person_too_close")
    assert model.state == "back_off"
    model.trigger("clear")
    assert model.state == "approach_transit"
    # Inside the handover the drone is meant to be close: the guard applies there only to a person who
    # walks at it (mission/guards.py), and the back-off resumes the delivery leg; so too reacquire and hold.
    assert "person_too_close" in machine.get_triggers("handover_present")
    model.resume_state = "deliver_transit"
    model.trigger("person_too_close")
    model.trigger("clear")
    assert model.state == "deliver_transit"
    for state in ("reacquire", "hold"):
        assert "person_too_close" in machine.get_triggers(state)


def test_battery_low_link_loss_and_operator_interrupts():
    _, model, machine = _machine()
    _walk(model, ["next", "next", "next", "surveyed", "next", "next"])
    model.trigger("battery_low")
    assert model.state == "return_transit" and model.outcome == "aborted"
    model.trigger("link_lost")
    assert model.state == "failsafe"
    model.trigger("next")  # the link is back: the shipped missions' `safety.failsafe: land`
    assert model.state == "land"
    assert "abort" in machine.get_triggers("preflight")
    mission, model, _ = _machine()
    mission = mission.model_copy(update={"safety": mission.safety.model_copy(update={"failsafe": "return"})})
    model = MissionModel()
    build_machine(mission, model)
    _walk(model, ["next", "next", "next", "surveyed", "next", "next", "link_lost", "next"])
    assert model.state == "return_transit"  # a mission that names `return` flies home
    model.trigger("land_now")
    assert model.state == "land"


def test_a_low_battery_in_a_back_off_on_the_way_home_lets_the_back_off_finish():
    """Seeds 1064 and 1080: battery_low sent a back-off from return_transit home again, where the person
    guard backed off again, every tick, 5,589 times, until the battery was flat."""
    from types import SimpleNamespace

    from dronevla_cli.mission.runner import MissionRunner

    _, model, machine = _machine()
    _walk(model, ["next", "next", "next", "surveyed", "abort"])
    assert model.state == "return_transit"
    model.resume_state = "return_transit"
    model.trigger("person_too_close")
    assert model.state == "back_off"
    runner = SimpleNamespace(triggers=lambda s: set(machine.get_triggers(s)), model=model)
    accepted = MissionRunner._guard_triggers(runner, "back_off")  # what the guards may raise now
    assert "battery_low" not in accepted and "link_lost" in accepted
    model.trigger("clear")
    assert model.state == "return_transit"
    # A back-off from anywhere else still goes home on a low battery.
    _, model, machine = _machine()
    _walk(model, ["next", "next", "next", "surveyed", "next", "next"])
    model.resume_state = "approach_transit"
    model.trigger("person_too_close")
    runner = SimpleNamespace(triggers=lambda s: set(machine.get_triggers(s)), model=model)
    assert "battery_low" in MissionRunner._guard_triggers(runner, "back_off")
    model.trigger("battery_low")
    assert model.state == "return_transit" and "battery" in model.reason
    # At the person, inside their clearance by design: back away first (seed 1064 went from the retreat
    # straight into the return leg 0.964 m from them); a release or retreat under way finishes.
    _, model, machine = _machine()
    _walk(model, HAPPY[:13])
    assert model.state == "handover_present"
    model.trigger("battery_low")
    assert model.state == "handover_retreat" and "battery" in model.reason
    assert "battery_low" not in machine.get_triggers("handover_retreat")
    assert "battery_low" not in machine.get_triggers("handover_release")


def test_handover_timeout_retreats_with_the_object():
    _, model, _ = _machine()
    _walk(model, HAPPY[:13])  # up to handover_present
    assert model.state == "handover_present"
    model.trigger("no_hand")
    assert model.state == "handover_retreat" and model.outcome == "aborted"
    assert "no hand" in model.reason


def test_a_hand_not_taken_backs_away_with_the_object_and_aligns_again():
    _, model, _ = _machine()
    _walk(model, HAPPY[:13])  # up to handover_present
    model.trigger("hand_not_taken")
    assert model.state == "handover_step_back" and model.outcome != "aborted" and not model.reason
    model.trigger("hand_over_again")
    assert model.state == "handover_align"


def test_object_not_found_returns_home():
    _, model, _ = _machine()
    _walk(model, ["next", "next", "next", "surveyed"])
    assert model.state == "locate"
    model.trigger("not_found")
    assert model.state == "return_transit" and model.outcome == "not_found"


@pytest.mark.parametrize("name", ["fetch_and_handover", "fetch_to_dropzone", "survey"])
def test_every_state_is_reachable_and_can_end(name):
    mission = load_mission(MISSIONS_DIR / f"{name}.yaml")
    spec = build_machine_spec(mission)
    edges: dict[str, set[str]] = {}
    for t in spec.transitions:
        sources = t["source"] if isinstance(t["source"], list) else [t["source"]]
        for s in sources:
            edges.setdefault(s, set()).add(t["dest"])
    seen, todo = {"preflight"}, ["preflight"]
    while todo:
        for d in edges.get(todo.pop(), ()):
            if d not in seen:
                seen.add(d)
                todo.append(d)
    assert set(spec.leaves) <= seen
    assert {"done", "aborted"} <= seen
    # Every non-terminal state has a way out.
    for s in spec.leaves:
        assert edges.get(s), f"{s} has no outgoing transition"


def test_survey_mission_has_no_grasp_and_mermaid_draws():
    mission = load_mission(MISSIONS_DIR / "survey.yaml")
    assert not any(s.startswith("grasp") for s in build_machine_spec(mission).leaves)
    text = mermaid_diagram(mission)
    assert text.lstrip("-\n ").startswith("State Machine") or "stateDiagram-v2" in text
    assert "survey_scan" in text and "return_transit" in text


@pytest.mark.parametrize("name", ["fetch_and_handover", "fetch_to_dropzone", "survey"])
def test_every_state_has_a_timeout(name):
    from dronevla_cli.mission.states import RECOVERY_STATES

    mission = load_mission(MISSIONS_DIR / f"{name}.yaml")
    for state in [*build_machine_spec(mission).leaves, *RECOVERY_STATES]:
        assert mission.timeouts_s.for_state(state) > 0
