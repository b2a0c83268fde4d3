"""eval's grasp statistics: the first Close's true margin, early / late Closes, missed grasps, per policy."""

from __future__ import annotations

import json

import pytest
from mcap.writer import Writer

from dronevla_cli.eval.batch import markdown, summarise
from dronevla_cli.eval.grasp_stats import LATE_CLOSE_M, summarise_grasps, trial_grasps
from dronevla_cli.record import topics as T  # noqa: N812


def _log(path, frames: list[tuple[str, str | None, float]], missed: int = 0):
    """A log with one decision + truth per frame: (command, geometry's command or None, true margin m)."""
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("json", "jsonschema", b"{}")
        ch = {t: w.register_channel(t, "json", sid) for t in (T.GRASP_DECISION, T.TRUTH_GRASP, T.EVENT)}

        def put(topic, msg, k):
            w.add_message(ch[topic], log_time=k, publish_time=k, data=json.dumps(msg).encode())

        for k, (cmd, geo, margin) in enumerate(frames):
            t = 40.0 + 0.07 * k
            put(T.GRASP_DECISION, {"frame_t": t, "command": cmd, "vla_command": cmd,
                                   **({"geometric_command": geo} if geo else {})}, 3 * k)  # fmt: skip
            put(T.TRUTH_GRASP, {"frame_t": t, "command": cmd, "vla_command": cmd, "veto": False,
                                "in_zone": margin >= 0, "margin_m": margin}, 3 * k + 1)  # fmt: skip
            if cmd == "close":
                put(T.EVENT, {"kind": "gripper", "command": "close"}, 3 * k + 2)
        for j in range(missed):
            put(T.EVENT, {"kind": "grasp_missed", "attempt": j + 1}, 10_000 + j)
        w.finish()
    return path


def test_a_trial_record_reads_the_first_close_and_what_geometry_would_have_done(tmp_path):
    frames = [("open", "open", -0.02), ("open", "close", 0.004), ("close", "close", 0.009),
              ("close", "close", 0.011)]  # fmt: skip
    log = _log(tmp_path / "a.mcap", frames, missed=1)
    g = trial_grasps(log)
    assert g["first_close_margin_m"] == 0.009 and g["first_vla_close_margin_m"] == 0.009
    assert g["first_geometric_close_margin_m"] == 0.004
    assert (g["decisions"], g["closes"], g["missed_grasps"]) == (4, 2, 1)
    # Geometry asked only on Closes (the veto's way): it cannot say where it would first have closed.
    vetoed = trial_grasps(_log(tmp_path / "b.mcap", [("open", None, -0.02), ("close", "close", 0.009)]))
    assert vetoed["first_geometric_close_margin_m"] is None


def test_the_summary_counts_early_late_and_missed_and_the_eval_table_shows_them(tmp_path):
    margins = [-0.004, 0.006, 0.007, 0.008, LATE_CLOSE_M + 0.005]
    trials = []
    for k, m in enumerate(margins):
        frames = [("open", "open", m - 0.03), ("close", "close", m)]
        log = _log(tmp_path / f"{k}.mcap", frames, missed=int(m < 0))
        trials.append({"seed": k, "success": m >= 0, "grasp": trial_grasps(log)})
    trials.append({"seed": 9, "success": False, "grasp": {"error": "OSError: gone"}})  # left out, not a crash
    g = summarise_grasps(trials, "vla-only")
    assert (g["policy"], g["trials"], g["delivered"], g["trials_with_a_close"]) == ("vla-only", 5, 4, 5)
    assert (g["early_closes"], g["late_closes"]) == (1, 1)
    assert (g["missed_grasps"], g["trials_with_a_missed_grasp"]) == (1, 1)
    assert g["first_close_margin_m"]["p50"] == pytest.approx(0.007)
    assert g["first_close_margin_m"]["min"] == pytest.approx(-0.004)
    assert g["deeper_than_geometry_m"]["p50"] == pytest.approx(0.0)
    full = [t | {"outcome": "delivered" if t["success"] else "aborted", "faults_injected": [], "reason": "",
                 "invariant_violations": [], "sim_time_s": 80.0, "wall_time_s": 8.0, "log": "",
                 "final_state": "landed", "metrics": {"tracking_samples": 0, "min_human_clearance_m": None,
                                                      "localization_error_m": None}}
            for t in trials]  # fmt: skip
    table = markdown(summarise(full, "bring me the red cup", None, "vla-only"))
    assert "first Close's true margin p5 / p50 / p95 (vla-only)" in table and "| 1 / 1 of 5 |" in table
