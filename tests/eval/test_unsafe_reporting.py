"""An unsafe trial is never hidden: `run` exits 3 and names the invariant; `eval` lists it with its log."""

from __future__ import annotations

import io
import json

from rich.console import Console

from dronevla_cli.cli import EXIT_FAILED, EXIT_NOT_DELIVERED, EXIT_OK, run_exit_code
from dronevla_cli.eval.batch import markdown, summarise, write_trials_jsonl
from dronevla_cli.ui import print_summary

CLEARANCE = {"kind": "clearance", "t": 57.78, "state": "deliver_transit", "distance_m": 0.996, "limit_m": 1.0}


def _trial(seed: int, success: bool, violations: list[dict], outcome: str = "delivered") -> dict:
    metrics = {"tracking_samples": 0, "min_human_clearance_m": 0.996, "localization_error_m": None,
               "tracking_error_max_m": None, "tracking_error_mean_m": None, "tracking_error_rmse_m": None,
               "handover_error_m": None, "collisions": 0, "grasp_attempts": 1}  # fmt: skip
    return {"outcome": outcome, "success": success, "reason": "", "seed": seed, "prompt": "bring me the red cup",
            "target": "red_cup", "sim_time_s": 80.0, "wall_time_s": 40.0, "realtime_factor": 2.0,
            "log": f"/tmp/x_seed{seed}.mcap", "final_state": "done", "seen": [], "metrics": metrics,
            "invariant_violations": violations, "broken_invariants": [v["kind"] for v in violations],
            "faults": [], "faults_injected": ["person_moves"]}  # fmt: skip


def test_a_delivered_trial_that_broke_an_invariant_is_unsafe_everywhere(tmp_path):
    safe, unsafe = _trial(205, True, []), _trial(206, True, [CLEARANCE])
    assert run_exit_code(safe) == EXIT_OK and run_exit_code(unsafe) == EXIT_FAILED
    assert run_exit_code(_trial(7, False, [], outcome="aborted")) == EXIT_NOT_DELIVERED
    s = summarise([safe, unsafe], "bring me the red cup", None)
    assert s["delivered"] == 2 and s["unsafe"] == 1 and s["invariant_violations"] == 1
    (only,) = s["failures"]  # delivered, yet listed: with what broke, how to fly it again, and its log
    assert only["seed"] == 206 and only["unsafe"] and only["violations"] == [CLEARANCE]
    assert only["reproduce"] == 'dronevla run "bring me the red cup" --seed 206 --faults person_moves'
    assert only["log"] == "/tmp/x_seed206.mcap"
    assert "| 206 | delivered |  | clearance | /tmp/x_seed206.mcap |" in markdown(s)
    out = tmp_path / "trials.jsonl"
    write_trials_jsonl([safe, unsafe], out, "bring me the red cup", None)
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert [(x["seed"], x["unsafe"]) for x in lines] == [(205, False), (206, True)]
    assert lines[1]["reproduce"] == only["reproduce"]
    buf = io.StringIO()
    print_summary(Console(file=buf, width=200), unsafe)
    assert (
        "UNSAFE  invariant clearance broke at 57.8 s (state=deliver_transit, distance_m=0.996"
        in buf.getvalue()
    )


def test_a_delivery_of_the_wrong_object_is_neither_a_success_nor_a_safe_abort():
    wrong = _trial(31, False, [], outcome="wrong_object")
    assert run_exit_code(wrong) == EXIT_FAILED
    s = summarise([_trial(30, True, []), wrong], "bring me the red cup", None)
    assert s["delivered"] == 1 and s["aborted_safely"] == 0 and s["wrong_object"] == 1 and s["unsafe"] == 0
    assert [f["seed"] for f in s["failures"]] == [31]
    assert "| delivered the wrong object | 1 | |" in markdown(s)
