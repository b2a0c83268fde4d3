"""A two-object prompt flown as a task queue in the real MuJoCo world: both delivered, in order."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.mission.launch import launch
from dronevla_cli.record.reader import read_log

pytestmark = pytest.mark.timeout(240)


def test_red_cup_then_apple_are_both_handed_over_in_that_order(tmp_path, quick_mission):
    r = launch(
        "bring me the red cup and then the apple", seed=3, log_dir=tmp_path, mission_path=quick_mission,
        policy="geometric", realism="ideal",  # the queue's order and bookkeeping; objects named by instance
    )
    assert r.success and r.outcome == "delivered" and r.final_state == "done", r.reason
    assert [(t["priority"], t["target"], t["outcome"]) for t in r.as_dict()["tasks"]] == [
        (1, "red_cup", "delivered"), (2, "apple", "delivered")]  # fmt: skip
    log = read_log(r.log)
    events = [m for _, m in log.json("/mission/event")]
    kinds = [e["kind"] for e in events]
    queue = events[kinds.index("task_queue")]
    assert [(t["priority"], t["phrase"], t["why_priority"]) for t in queue["tasks"]] == [
        (1, "red cup", "mentioned first of 2"), (2, "apple", "mentioned second of 2")]  # fmt: skip
    resolved = [e for e in events if e["kind"] == "task_resolved"]
    assert [(e["label"], e["method"]) for e in resolved] == [("red_cup", "names"), ("apple", "names")]
    assert [e["label"] for e in events if e["kind"] == "grasped"] == ["red_cup", "apple"]
    assert [e["where"] for e in events if e["kind"] == "released"] == ["person", "person"]
    # One object per leg: the second grasp comes after the first hand-over, with no landing between.
    states = [m["to"] for _, m in log.json("/mission/state")]
    assert states.count("locate") >= 2 and states.count("land") == 1
    first_release = kinds.index("released")
    assert kinds.index("grasped", first_release) > first_release
    # Ground truth: both objects really left the table.
    truth = [m for _, m in log.json("/truth/objects")]
    start, end = truth[0]["objects"], truth[-1]["objects"]
    for name in ("red_cup", "apple"):
        assert np.linalg.norm(np.array(end[name][:2]) - np.array(start[name][:2])) > 0.5, name
    assert r.invariant_violations == [] and r.metrics["collisions"] == 0
    # Metrics follow the last leg: its target's truth and its hand-over were logged for it.
    assert [m["label"] for _, m in log.json("/truth/target")] == ["red_cup", "apple"]
    assert len(log.json("/truth/handover")) == 2
    assert r.metrics["localization_error_m"] < 0.05 and r.metrics["handover_error_m"] < 0.1
    # Replay shows the queue from the log alone: in the JSON, and as a table in the report.
    from typer.testing import CliRunner

    from dronevla_cli.cli import app
    from dronevla_cli.record.replay import _tasks_from_events, analyse, open_log

    a = analyse(open_log(r.log))
    assert a.summary["tasks"] == r.as_dict()["tasks"]
    # A log cut before its summary still has the queue, from its events.
    rebuilt = _tasks_from_events([{"t": t, **m} for t, m in log.json("/mission/event")])
    assert [(t["target"], t["outcome"]) for t in rebuilt] == [
        ("red_cup", "delivered"), ("apple", "delivered")]  # fmt: skip
    out = CliRunner().invoke(app, ["replay", r.log]).output
    assert "task queue" in out and "red_cup" in out and "apple" in out
