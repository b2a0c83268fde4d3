"""`--backend sitl` against `--backend sim`: the same seeds, the same outcome, and what MAVLink costs.

    python benchmarks/bench_sitl.py                          # seeds 0,3; sim, sitl px4, sitl ardupilot
    python benchmarks/bench_sitl.py --seeds 0-4 --faults link_loss

One row per seed and backend: outcome, simulated mission time, wall time, real-time factor (sim s per
wall s: above 1 means the dry-run is faster than the mission it simulates) and the wall time as a ratio
of the sim backend's for the same seed (the baseline, run in the same process), plus whether the outcome
matches the sim backend's. CPU time (process time) is shown beside wall time: on a shared machine the
wall time also counts other people's work.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from dronevla_cli.mission.launch import launch  # noqa: E402

BACKENDS = (("sim", "auto"), ("sitl", "px4"), ("sitl", "ardupilot"))


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,3")
    ap.add_argument("--prompt", default="bring me the red cup")
    ap.add_argument("--faults", default=None, help="a fault for every run, e.g. link_loss")
    args = ap.parse_args()
    rows, mismatches = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for seed in _seeds(args.seeds):
            base = None
            for backend, autopilot in BACKENDS:
                cpu0 = time.process_time()
                r = launch(
                    args.prompt,
                    seed=seed,
                    backend=backend,
                    autopilot=autopilot,
                    log_dir=Path(tmp),
                    faults=[args.faults] if args.faults else None,
                )
                cpu = time.process_time() - cpu0
                if base is None:
                    base = (r.outcome, r.wall_time_s, cpu)
                same = r.outcome == base[0]
                mismatches += not same
                name = backend if backend == "sim" else f"sitl {autopilot}"
                rows.append(
                    (
                        seed,
                        name,
                        r.outcome,
                        r.sim_time_s,
                        r.wall_time_s,
                        cpu,
                        r.realtime_factor,
                        r.wall_time_s / base[1],
                        cpu / base[2],
                        same,
                    )
                )
                print(
                    f"seed {seed} {name}: {r.outcome}, {r.sim_time_s:.1f} s sim, {r.wall_time_s:.1f} s wall",
                    file=sys.stderr,
                    flush=True,
                )
    print(
        "| seed | backend | outcome | sim s | wall s | CPU s | real-time factor | wall / sim backend "
        "| CPU / sim backend | same outcome |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for seed, name, outcome, sim_s, wall, cpu, rtf, ratio, cpu_ratio, same in rows:
        print(
            f"| {seed} | {name} | {outcome} | {sim_s:.1f} | {wall:.1f} | {cpu:.1f} | {rtf:.2f} | {ratio:.2f} "
            f"| {cpu_ratio:.2f} | {'yes' if same else 'NO'} |"
        )
    return 1 if mismatches else 0


if __name__ == "__main__":
    sys.exit(main())
