"""Task queues from prompts: splitting, priorities, qualifiers, spatial resolution, ambiguity (no model)."""

from __future__ import annotations

import pytest

from dronevla_cli.config import WorldSpec, load_yaml_model
from dronevla_cli.intent.grammar import IntentError
from dronevla_cli.intent.plan import Qualifier, parse_plan
from dronevla_cli.intent.preflight import plan_tasks
from dronevla_cli.intent.resolve import (
    Scene,
    SeenObject,
    catalogue,
    needs_matcher,
    resolve_queue,
    resolve_request,
)
from dronevla_cli.resources import CONFIG_DIR
from dronevla_cli.types import TaskKind


@pytest.fixture(scope="module")
def world() -> WorldSpec:
    return load_yaml_model(CONFIG_DIR / "worlds" / "lab.yaml", WorldSpec)


def _seen(world, where: dict[str, tuple[float, float]]) -> list[SeenObject]:
    cat = catalogue(world)
    return [SeenObject(n, f"{cat[n][0].color} {cat[n][0].category}", (x, y, 0.8), cat[n][0], cat[n][1], 5)
            for n, (x, y) in where.items()]  # fmt: skip


def _phrases(prompt: str) -> list[tuple[int, str, Qualifier | None]]:
    return [(r.priority, r.phrase, r.qualifier) for r in parse_plan(prompt).requests]


def test_two_objects_in_the_order_asked_and_first_moves_to_the_front():
    assert _phrases("bring me the red cup and then the apple") == [(1, "red cup", None), (2, "apple", None)]
    plan = parse_plan("fetch the apple, but first the red cup")
    assert [r.phrase for r in plan.requests] == ["red cup", "apple"]
    assert (
        "first" in plan.requests[0].why_priority
        and "after what was asked for first" in plan.requests[1].why_priority
    )
    three = parse_plan("bring me the book, the banana and then the phone")
    assert [r.phrase for r in three.requests] == ["book", "banana", "phone"]
    assert all(r.kind == TaskKind.FETCH_TO_PERSON and r.rule_parsed for r in three.requests)


def test_each_clause_keeps_its_own_verb_and_place():
    plan = parse_plan("put the book on the dropzone and then put the apple on the dropzone")
    to_place = TaskKind.FETCH_TO_PLACE
    got = [(r.kind, r.phrase, r.place) for r in plan.requests]
    assert got == [(to_place, "book", "dropzone"), (to_place, "apple", "dropzone")]


@pytest.mark.parametrize(
    ("prompt", "phrase", "qualifier"),
    [
        ("get me the cup next to the plant", "cup", Qualifier("next_to", "plant")),
        ("bring me the leftmost cup", "cup", Qualifier("leftmost")),
        ("bring me the cup on the right", "cup", Qualifier("rightmost")),
        ("bring me the one closest to me", "one", Qualifier("closest_to_person")),
        ("bring me the nearest cup", "cup", Qualifier("closest_to_person")),
        ("bring me the fruit farthest from me", "fruit", Qualifier("farthest_from_person")),
        ("bring me the cup nearest to the phone", "cup", Qualifier("next_to", "phone")),
    ],
)
def test_spatial_qualifiers_are_split_from_the_noun(prompt, phrase, qualifier):
    (req,) = parse_plan(prompt).requests
    assert (req.phrase, req.qualifier) == (phrase, qualifier)


def test_unreadable_clause_becomes_an_intent_and_bad_input_is_an_error():
    (req,) = parse_plan("I need to tighten a screw").requests
    assert not req.rule_parsed and req.phrase == "i need to tighten a screw"
    with pytest.raises(IntentError, match="empty"):
        parse_plan("  ")
    with pytest.raises(IntentError, match="unknown place 'moon'"):
        parse_plan("put the book on the moon")


def test_plain_prompts_keep_the_single_task_path(world):
    for prompt in ("bring me the red cup", "fetch the screwdriver", "put the book on the dropzone",
                   "survey the table"):  # fmt: skip
        assert plan_tasks(prompt, world) is None
    planned = plan_tasks("bring me the red cup and then the apple", world)
    assert planned is not None and planned.matcher is None  # names only: no model is loaded
    assert planned.first_task.kind == TaskKind.FETCH_TO_PERSON
    assert not needs_matcher(planned.plan, world) and needs_matcher(parse_plan("bring me a drink"), world)
    with pytest.raises(IntentError, match="one kind of task"):
        plan_tasks("bring me the red cup and then put the book on the dropzone", world)


def test_left_and_right_are_the_persons_and_next_to_measures_from_the_anchor(world):
    # The person south of the table looking north: their left is west (-x).
    seen = _seen(world, {"red_cup": (-0.5, -0.3), "green_cup": (0.1, -0.3), "blue_cup": (0.6, 0.3),
                         "plant": (0.5, 0.0), "apple": (-0.4, 0.3)})  # fmt: skip
    scene = Scene((0.0, -2.5), (0.0, 0.0))
    labels = lambda prompt: [r.label for r in resolve_queue(parse_plan(prompt), seen, scene)]  # noqa: E731
    assert labels("bring me the leftmost cup") == ["red_cup"]
    assert labels("bring me the rightmost cup") == ["blue_cup"]
    assert labels("get me the cup next to the plant") == ["blue_cup"]
    assert labels("bring me the cup closest to me") == ["green_cup"]
    assert labels("bring me the one closest to me") == ["green_cup"]  # the plant is not graspable
    assert labels("bring me the leftmost cup and then the leftmost cup") == ["red_cup", "green_cup"]
    # Seen from the other side of the table, left and right swap.
    north = Scene((0.0, 2.5), (0.0, 0.0))
    assert resolve_queue(parse_plan("bring me the leftmost cup"), seen, north)[0].label == "blue_cup"


def test_ties_ask_the_chooser_or_take_the_best_and_list_the_others(world):
    seen = _seen(world, {"red_cup": (-0.5, -0.3), "green_cup": (0.1, -0.3), "apple": (0.3, 0.3)})
    scene = Scene((0.0, -2.5), (0.0, 0.0))
    (req,) = parse_plan("bring me a cup").requests
    best = resolve_request(req, seen, scene)
    assert best.ambiguous and best.label == "green_cup" and best.alternatives == ["red_cup"]
    asked = []

    def choose(request, candidates):
        asked.append([c.label for c in candidates])
        return 1

    chosen = resolve_request(req, seen, scene, choose=choose)
    assert asked == [["green_cup", "red_cup"]] and chosen.asked and chosen.label == "red_cup"
    clear = resolve_request(parse_plan("bring me the red cup").requests[0], seen, scene, choose=choose)
    assert not clear.ambiguous and len(asked) == 1


def test_nothing_matching_says_what_was_seen(world):
    seen = _seen(world, {"red_cup": (-0.5, -0.3), "apple": (0.3, 0.3)})
    res = resolve_request(
        parse_plan("bring me the cup next to the bowl").requests[0], seen, Scene(None, (0, 0))
    )
    assert res.label is None and "bowl" in res.reason
    res = resolve_request(parse_plan("bring me the unicorn").requests[0], seen, Scene(None, (0, 0)))
    assert res.label is None and "unicorn" in res.reason and "red cup" in res.reason


def test_intent_command_sees_the_layout_the_simulator_builds(world):
    from dronevla_cli.config import load_platform
    from dronevla_cli.intent_cli import seeded_layout
    from dronevla_cli.sim.simulation import Simulation

    platform, _ = load_platform(None)
    with Simulation(platform, world, seed=4) as sim:
        assert seeded_layout(world, 4) == sim.layout
    assert seeded_layout(world, 4) != seeded_layout(world, 5)


def test_without_the_intent_extra_vague_prompts_are_refused_before_flight(world, monkeypatch):
    # The packages are installed here; this is what an install without the `intent` extra does.
    monkeypatch.setattr("dronevla_cli.intent.preflight.unavailable_reason", lambda: "needs the extra")
    with pytest.raises(IntentError, match="cannot understand.*needs the extra"):
        plan_tasks("I need to tighten a screw", world)
    planned = plan_tasks("bring me the unicorn", world)  # a name: it flies, and says what it saw
    assert planned is not None and planned.matcher is None
