"""`dronevla intent`: the parsed queue without flying, on the world's seeded layout."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.intent.semantic import unavailable_reason

pytestmark = pytest.mark.timeout(120)
runner = CliRunner()
needs_model = pytest.mark.skipif(unavailable_reason() is not None, reason=str(unavailable_reason()))


def test_two_named_objects_make_a_two_task_queue_without_the_model():
    r = runner.invoke(app, ["intent", "bring me the red cup and then the apple", "--seed", "3", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert [(t["priority"], t["label"], t["method"]) for t in out["queue"]] == [
        (1, "red_cup", "names"), (2, "apple", "names")]  # fmt: skip
    assert "seeded layout (seed 3)" in out["seen_from"] and out["matcher"] is None


@needs_model
def test_something_to_drink_picks_a_drink_container_and_lists_the_alternatives():
    args = ["intent", "bring me something to drink", "--world", "config/worlds/lab.yaml", "--seed", "3"]
    r = runner.invoke(app, [*args, "--json"])
    assert r.exit_code == 0, r.output
    (task,) = json.loads(r.stdout)["queue"]
    drinks = {"red_cup", "green_cup", "blue_cup", "yellow_cup", "white_mug", "water_bottle", "soda_can"}
    assert task["method"] == "semantic" and task["label"] in drinks
    assert task["ambiguous"] and set(task["alternatives"]) <= drinks
    text = runner.invoke(app, [*args, "--yes"])
    assert text.exit_code == 0 and task["label"] in text.stdout and "seeded layout" in text.stdout


@needs_model
def test_nothing_matching_exits_1_listing_what_is_there():
    r = runner.invoke(app, ["intent", "bring me the unicorn", "--seed", "3", "--json"])
    assert r.exit_code == 1
    (task,) = json.loads(r.stdout)["queue"]
    assert task["label"] is None and "unicorn" in task["reason"] and "red cup" in task["reason"]


def test_bad_prompt_or_world_exits_2_with_one_line():
    r = runner.invoke(app, ["intent", "put the book on the moon"])
    assert r.exit_code == 2 and "unknown place 'moon'" in r.output
    r = runner.invoke(app, ["intent", "bring me the red cup", "--world", "nope.yaml"])
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_terminal_chooser_reads_a_number_and_times_out_to_the_best(monkeypatch):
    import io
    import os

    from rich.console import Console

    from dronevla_cli.intent.plan import parse_plan
    from dronevla_cli.intent.resolve import Candidate
    from dronevla_cli.intent_cli import terminal_chooser

    request = parse_plan("bring me a cup").requests[0]
    options = [Candidate("red_cup", "red cup", 1.0, "any"), Candidate("blue_cup", "blue cup", 1.0, "any")]
    shown = io.StringIO()
    read_end, write_end = os.pipe()
    with os.fdopen(read_end) as stdin, os.fdopen(write_end, "w") as feed:
        monkeypatch.setattr("sys.stdin", stdin)
        feed.write("7\n2\n")  # out of range, then a valid choice
        feed.flush()
        assert terminal_chooser(Console(file=shown), timeout_s=5.0)(request, options) == 1
        assert "1. red cup" in shown.getvalue() and "from 1 to 2" in shown.getvalue()
        assert terminal_chooser(Console(file=shown), timeout_s=0.2)(request, options) == 0  # no answer
    assert "no answer: taking 1" in shown.getvalue()
