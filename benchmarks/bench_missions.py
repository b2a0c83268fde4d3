"""The paper's N = 10 table: fly `bring me the red cup` for seeds 0..9 and print one row per seed.

    python benchmarks/bench_missions.py                      # seeds 0..9
    python benchmarks/bench_missions.py --seeds 0-19 --prompt "fetch the green cup"

Tracking error is over the transit legs (home->object, object->person, person->home), pooled over
all runs, and set beside the paper's real-flight figures (max 0.164 m, mean 0.070 m, RMSE 0.084 m)
as ratios; the real-time factor compares sim time with this machine's wall time.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from dronevla_cli.mission.launch import launch  # noqa: E402
from dronevla_cli.record.metrics import PAPER_TRACKING_M  # noqa: E402


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def _f(x, digits=3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--prompt", default="bring me the red cup")
    ap.add_argument("--log-dir", default=None, help="keep the logs here (default: a temporary folder)")
    args = ap.parse_args()
    log_dir = Path(args.log_dir) if args.log_dir else Path(tempfile.mkdtemp(prefix="dronevla-bench-"))
    rows, pooled_n, pooled_sum, pooled_sq, pooled_max = [], 0, 0.0, 0.0, 0.0
    t0 = time.perf_counter()
    print(
        "| seed | outcome | sim s | wall s | RTF | track max m | track mean m | track RMSE m | loc err m "
        "| min clearance m | handover err m | collisions | grasps |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for seed in _seeds(args.seeds):
        r = launch(args.prompt, seed=seed, log_dir=log_dir)
        m = r.metrics
        n = m["tracking_samples"]
        if n:
            pooled_n += n
            pooled_sum += m["tracking_error_mean_m"] * n
            pooled_sq += m["tracking_error_rmse_m"] ** 2 * n
            pooled_max = max(pooled_max, m["tracking_error_max_m"])
        rows.append(r)
        print(
            f"| {seed} | {r.outcome} | {r.sim_time_s:.1f} | {r.wall_time_s:.1f} | {r.realtime_factor:.1f} "
            f"| {_f(m['tracking_error_max_m'])} | {_f(m['tracking_error_mean_m'])} | {_f(m['tracking_error_rmse_m'])} "
            f"| {_f(m['localization_error_m'])} | {_f(m['min_human_clearance_m'])} | {_f(m['handover_error_m'])} "
            f"| {m['collisions']} | {m['grasp_attempts']} |",
            flush=True,
        )
    ok = sum(r.success for r in rows)
    print()
    print(
        f"delivered and landed: {ok}/{len(rows)}; no collision: {sum(r.metrics['collisions'] == 0 for r in rows)}"
        f"/{len(rows)}; min clearance >= 1.0 m: "
        f"{sum((r.metrics['min_human_clearance_m'] or 0) >= 1.0 for r in rows)}/{len(rows)}"
    )
    if pooled_n:
        mean, rmse = pooled_sum / pooled_n, math.sqrt(pooled_sq / pooled_n)
        print()
        print("| transit tracking error (pooled) | dronevla sim | paper (real flight) | ratio |")
        print("|---|---|---|---|")
        for name, ours in (("max", pooled_max), ("mean", mean), ("rmse", rmse)):
            paper = PAPER_TRACKING_M[name]
            print(f"| {name} | {ours:.3f} m | {paper:.3f} m | {ours / paper:.2f} |")
    rtf = sum(r.sim_time_s for r in rows) / sum(r.wall_time_s for r in rows)
    print()
    print(
        f"real-time factor over all runs: {rtf:.1f}x (sim {sum(r.sim_time_s for r in rows):.0f} s in "
        f"{sum(r.wall_time_s for r in rows):.0f} s wall); total bench time {time.perf_counter() - t0:.0f} s; "
        f"logs in {log_dir}"
    )
    return 0 if ok == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
