"""What Foxglove's views (/tf, /scene, ...) cost the mission's recorder, against it without them.

    python benchmarks/bench_log_views.py [LOG.mcap] [--reps 5] [--json]   # from the repository root; ~15 s

Re-logs one real mission's JSON and pose messages (those the control loop logs; a dry-run with the
geometric policy, seed 0, is flown first if no log is given) through `McapRecorder` twice per
repetition: with the mission's world and platform in the metadata (the views on) and without (off).
Prints the best time of each, per control tick, and the difference: the views' cost in the loop.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dronevla_cli.record import topics as tp  # noqa: E402
from dronevla_cli.record.reader import read_log  # noqa: E402
from dronevla_cli.record.recorder import McapRecorder  # noqa: E402


def _a_log(tmp: Path) -> Path:
    cmd = [sys.executable, "-m", "dronevla_cli", "run", "bring me the red cup", "--seed", "0", "--policy",
           "geometric", "--json", "--log-dir", str(tmp)]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True)
    return Path(json.loads(out.stdout)["log"])


def _relog(meta: dict, messages: list, poses: dict, path: Path) -> float:
    with McapRecorder(path, meta) as rec:
        t0 = time.perf_counter()
        for t, topic, m in messages:
            if topic == tp.POSE:
                rec.log_pose(topic, *poses[t], t)
            else:
                rec.log(topic, m, t)
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", nargs="?", type=Path)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log = read_log(args.log or _a_log(Path(tmp) / "run"))
        skip = tp.VIEWS | {tp.META}
        messages = sorted(((t, topic, m) for topic, items in log.messages.items() if topic not in skip
                           for t, m in items if isinstance(m, dict)), key=lambda x: x[0])  # fmt: skip
        poses = {t: (p, q) for t, p, q in log.poses(tp.POSE)}
        meta = {k: v for k, v in log.metadata.items() if k not in ("format", "start_epoch_ns")}
        bare = {k: v for k, v in meta.items() if k not in ("world", "platform")}
        times: dict[str, list[float]] = {"views_on": [], "views_off": []}
        for i in range(args.reps):
            times["views_off"].append(_relog(bare, messages, poses, Path(tmp) / f"off{i}.mcap"))
            times["views_on"].append(_relog(meta, messages, poses, Path(tmp) / f"on{i}.mcap"))
    ticks = len(poses)
    best = {k: min(v) for k, v in times.items()}
    report = {"ticks": ticks, "messages": len(messages), "reps": args.reps,
              **{f"{k}_us_per_tick": round(v / ticks * 1e6, 1) for k, v in best.items()},
              "views_us_per_tick": round((best["views_on"] - best["views_off"]) / ticks * 1e6, 1),
              "ratio_on_off": round(best["views_on"] / best["views_off"], 2)}  # fmt: skip
    if args.json:
        print(json.dumps(report))
        return
    print(f"| recorder, {ticks} ticks, {len(messages)} messages | best of {args.reps} | per control tick |")
    print("|---|---|---|")
    for k, v in best.items():
        print(f"| {k.replace('_', ' ')} | {v * 1e3:.0f} ms | {v / ticks * 1e6:.0f} us |")
    print(f"\nthe views add {report['views_us_per_tick']} us per control tick (x{report['ratio_on_off']}); "
          f"a tick is 20 ms at 50 Hz")


if __name__ == "__main__":
    main()
