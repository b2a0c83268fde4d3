"""The sim's truth of the target: whether the object the mission took is what was asked for, and what
follows when it is not (a delivery of the wrong object is no success)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from dronevla_cli.backends.observers import GroundTruth
from dronevla_cli.config.world import ObjectSpec
from dronevla_cli.mission.runner import delivered_the_wrong_object
from dronevla_cli.record import topics as T  # noqa: N812
from dronevla_cli.record.metrics import MissionMetrics

POSITIONS = {"red_cup": np.array([0.71, 0.31, 0.80]), "bowl": np.array([-0.3, 0.1, 0.78])}


def _truth_of(label: str, p_world: list[float], query: str = "red cup") -> dict:
    """The /truth/target message GroundTruth logs when the mission locates `label` at `p_world`."""
    objects = [ObjectSpec(name="red_cup", category="cup", color="red", size_m=(0.035, 0.1)),
               ObjectSpec(name="bowl", category="bowl", color="white", size_m=(0.08, 0.06))]  # fmt: skip
    sim = SimpleNamespace(object_names=list(POSITIONS), object_position=POSITIONS.__getitem__,
                          world=SimpleNamespace(objects=objects))  # fmt: skip
    logged: list[tuple[str, dict]] = []
    truth = GroundTruth(sim)  # type: ignore[arg-type]
    log = SimpleNamespace(log=lambda topic, msg, t=None: logged.append((topic, msg)))
    truth.on_start(0.0, log)  # type: ignore[arg-type]
    located = {"kind": "target_located", "label": label, "query": query, "p_world": p_world}
    truth.on_message(T.EVENT, located, 30.0)
    (msg,) = [m for topic, m in logged if topic == T.TRUTH_TARGET]
    return msg


def test_a_track_named_after_a_confused_first_view_still_answers_the_query():
    # Seed 7372: the red cup's track was "white_bowl#12" (its first view a confusion); the truth is the cup.
    msg = _truth_of("white_bowl#12", [0.706, 0.308, 0.804])
    assert msg["label"] == "red_cup" and msg["answers_query"] is True


def test_the_bowl_taken_for_the_red_cup_does_not_and_the_delivery_is_no_success():
    msg = _truth_of("red_cup#3", [-0.29, 0.1, 0.79])  # a track on the bowl, named after a confused view
    assert msg["label"] == "bowl" and msg["answers_query"] is False
    metrics = MissionMetrics()
    metrics.on_message(T.TRUTH_TARGET, msg)
    assert metrics.target_answers_query is False and metrics.as_dict()["target_answers_query"] is False
    assert delivered_the_wrong_object("delivered", metrics.as_dict(), several_tasks=False)
    assert not delivered_the_wrong_object("aborted", metrics.as_dict(), several_tasks=False)
    assert not delivered_the_wrong_object("delivered", {"target_answers_query": None}, several_tasks=False)
    # A false positive (no object there at all) answers nothing either.
    ghost = _truth_of("red_cup#9", [2.5, 2.5, 0.8])
    assert ghost["exists"] is False and ghost["answers_query"] is False
