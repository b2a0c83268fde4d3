"""`dronevla eval`: many seeded missions with faults, over local worker processes, and their table.

    dronevla eval --trials 100 --seed 0 --faults all --workers 2

Trial k flies seed `seed + k`; its faults are drawn from that seed alone, so a trial's result does not
depend on the worker count (or on Ray), and `dronevla run ... --seed S --faults F` reproduces it.

For thousands of trials, `--ray ADDRESS` hands the trials to a Ray cluster (`pip install
'dronevla[ray]'`; dronevla must be installed on every node): Ray schedules one trial per CPU, and the
logs of failed trials travel back with their results.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from dronevla_cli.eval.faults import FAULTS, SAFE_ABORT_OK, faults_for_trial
from dronevla_cli.eval.grasp_stats import markdown_lines, summarise_grasps, trial_grasps
from dronevla_cli.record.metrics import PAPER_TRACKING_M


@dataclass(frozen=True)
class TrialSpec:
    seed: int
    prompt: str
    faults: tuple[str, ...]
    mission: str | None
    log_dir: str
    policy: str | None = None  # grasp policy override (vla / geometric); None: the platform config's
    world: str | None = None  # world file override (e.g. config/worlds/unseen.yaml); None: the config's
    realism: str | None = None  # the realism profile (config/realism.py); None: the config's


def _run_trial(spec: TrialSpec) -> dict:
    """One trial's `run --json` dict; a trial that raises is reported as `crashed`, not lost with the batch."""
    import time
    import traceback

    from dronevla_cli.mission.launch import launch

    t0 = time.monotonic()
    try:
        r = launch(spec.prompt, seed=spec.seed, mission_path=Path(spec.mission) if spec.mission else None,
                   log_dir=Path(spec.log_dir), faults=list(spec.faults), policy=spec.policy,
                   world_path=Path(spec.world) if spec.world else None, realism=spec.realism)  # fmt: skip
        out = r.as_dict()
        out["grasp"] = _grasps(out["log"])
    except Exception as exc:  # noqa: BLE001 - a bug in one trial must not discard the others' results
        d = Path(spec.log_dir)
        logs = sorted([*d.glob(f"*_seed{spec.seed}.mcap"), *d.glob(f"*_seed{spec.seed}_*.mcap")],
                      key=lambda p: p.stat().st_mtime)  # fmt: skip
        out = {
            "outcome": "crashed", "success": False, "reason": f"{type(exc).__name__}: {exc}",
            "seed": spec.seed, "prompt": spec.prompt, "target": None, "sim_time_s": 0.0,
            "wall_time_s": round(time.monotonic() - t0, 3), "realtime_factor": 0.0,
            "log": str(logs[-1]) if logs else "", "final_state": "crashed", "seen": [],
            "metrics": {"tracking_samples": 0, "min_human_clearance_m": None, "localization_error_m": None},
            "invariant_violations": [], "broken_invariants": [], "faults": [],
            "traceback": traceback.format_exc(),
        }  # fmt: skip
    out["faults_injected"] = list(spec.faults)
    return out


def _grasps(log: str) -> dict:
    """Where the trial's grasp policy closed (`grasp_stats.trial_grasps`), or why its log could not say."""
    try:
        return trial_grasps(log)
    except (OSError, ValueError, KeyError) as exc:  # the trial's result stands without it
        return {"error": f"{type(exc).__name__}: {exc}"}


# Waits on a Ray cluster: a trial that returns nothing for this long is reported, never waited on for ever.
RAY_TRIAL_TIMEOUT_S = 1800.0


class RayBackendError(RuntimeError):
    """Ray is not installed or the cluster cannot be reached."""


def _run_trial_on_node(spec: TrialSpec, ship_every_log: bool) -> dict:
    """A Ray task: fly the trial in a node-local folder; its log comes back as bytes when it failed
    (or always, when the caller keeps every log)."""
    node_dir = Path(tempfile.mkdtemp(prefix="dronevla-ray-"))
    try:
        out = _run_trial(replace(spec, log_dir=str(node_dir)))
        if ship_every_log or needs_a_look(out):
            out["log_bytes"] = Path(out["log"]).read_bytes()
        return out
    finally:
        shutil.rmtree(node_dir, ignore_errors=True)


RAY_CONNECT_TIMEOUT_S = 5.0


def _check_reachable(address: str) -> None:
    """Fail fast on a head node that does not answer: Ray itself waits minutes for a missing GCS."""
    import socket

    if address in ("auto", "local"):
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # not host:port; Ray's own parser says what is wrong with it
    try:
        socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise RayBackendError(f"cannot reach the Ray cluster at {address!r}: {exc.strerror or exc}") from None


def _run_on_ray(specs: list[TrialSpec], address: str, results: dict[int, dict], progress, log_dir: Path,
                ship_every_log: bool) -> None:  # fmt: skip
    try:
        import ray
    except ImportError as exc:
        raise RayBackendError("the Ray backend needs Ray: pip install 'dronevla[ray]'") from exc
    started_here = not ray.is_initialized()
    if started_here:
        _check_reachable(address)
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise RayBackendError(f"cannot reach the Ray cluster at {address!r}: {exc}") from exc
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_run_trial_on_node)
        pending = {task.remote(spec, ship_every_log): spec for spec in specs}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=RAY_TRIAL_TIMEOUT_S)
            if not done:
                waiting = sorted(s.seed for s in pending.values())
                raise RayBackendError(f"no trial finished in {RAY_TRIAL_TIMEOUT_S:.0f} s; seeds waiting: {waiting}")
            for ref in done:
                spec = pending.pop(ref)
                res = ray.get(ref, timeout=60)
                blob = res.pop("log_bytes", None)
                res["log"] = str(log_dir / Path(res["log"]).name)
                if blob is not None:
                    Path(res["log"]).write_bytes(blob)
                results[spec.seed] = res
                if progress:
                    progress(len(results), len(specs))
    finally:
        if started_here:
            ray.shutdown()


def reproduce_command(prompt: str, seed: int, faults: list[str], mission: str | None,
                      policy: str | None = None, world: str | None = None,
                      realism: str | None = None) -> str:  # fmt: skip
    cmd = f'dronevla run "{prompt}" --seed {seed} --faults {",".join(faults) or "none"}'
    cmd += f" --world {world}" if world else ""
    cmd += f" --realism {realism}" if realism else ""
    return cmd + (f" --mission {mission}" if mission else "") + (f" --policy {policy}" if policy else "")


def is_unsafe(trial: dict) -> bool:
    """Broke an invariant (delivered or not), or did not end safely on the ground (failed, crashed)."""
    return bool(trial["invariant_violations"]) or trial["outcome"] in ("failed", "crashed")


def needs_a_look(trial: dict) -> bool:
    """A trial listed under `failures`, its log kept: not delivered, or unsafe."""
    return not trial["success"] or is_unsafe(trial)


def write_trials_jsonl(trials: list[dict], path: Path, prompt: str, mission: str | None,
                       policy: str | None = None, world: str | None = None) -> None:  # fmt: skip
    """One JSON line per trial: its `run --json` dict, whether unsafe, the command that reproduces it."""
    import json

    with path.open("w") as f:
        for t in trials:
            again = reproduce_command(prompt, t["seed"], t["faults_injected"], mission, policy, world,
                                      t.get("realism"))
            line = t | {"unsafe": is_unsafe(t), "reproduce": again}
            f.write(json.dumps(line, default=_plain) + "\n")


def _plain(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def aborted_safely(trial: dict) -> bool:
    return (not trial["success"] and trial["outcome"] not in ("failed", "crashed", "wrong_object")
            and not trial["invariant_violations"])  # fmt: skip


def run_trials(n: int, seed: int, selection, prompt: str = "bring me the red cup", mission: str | None = None,
               workers: int = 1, keep_logs: Path | None = None, progress=None,
               ray_address: str | None = None, policy: str | None = None,
               world: str | None = None, realism: str | None = None) -> list[dict]:  # fmt: skip
    """Fly `n` trials (seeds seed..seed+n-1) and return their `run --json` dicts, in seed order.

    `workers` local processes, or a Ray cluster at `ray_address` ("auto", "ray://host:10001", or
    "local" to start one on this machine). From Ray, failed trials' logs come back, and every log when
    `keep_logs` is given."""
    tmp = None if keep_logs is not None else Path(tempfile.mkdtemp(prefix="dronevla-eval-"))
    log_dir = keep_logs if keep_logs is not None else tmp
    assert log_dir is not None
    specs = [TrialSpec(s, prompt, tuple(faults_for_trial(selection, s)), mission, str(log_dir), policy, world,
                       realism) for s in range(seed, seed + n)]  # fmt: skip
    results: dict[int, dict] = {}
    try:
        if ray_address is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            _run_on_ray(specs, ray_address, results, progress, log_dir, ship_every_log=keep_logs is not None)
        elif workers <= 1:
            for spec in specs:
                results[spec.seed] = _run_trial(spec)
                if progress:
                    progress(len(results), n)
        else:
            import multiprocessing as mp

            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
                for spec, res in zip(specs, pool.map(_run_trial, specs), strict=True):
                    results[spec.seed] = res
                    if progress:
                        progress(len(results), n)
        from dronevla_cli.resources import default_log_dir

        failed_dir = default_log_dir() / "eval-failures"  # kept: each failure's log, to replay it
        for r in results.values():
            if needs_a_look(r) and keep_logs is None and r["log"] and Path(r["log"]).exists():
                failed_dir.mkdir(parents=True, exist_ok=True)
                dest = failed_dir / Path(r["log"]).name
                shutil.copy2(r["log"], dest)
                r["log"] = str(dest)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return [results[s.seed] for s in specs]


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _pooled(trials: list[dict], name: str) -> dict:
    """`{name}_error_max_m / _mean_m / _rmse_m` over every sample of every trial (weighted by samples)."""
    n, total, sq, worst = 0, 0.0, 0.0, None
    for t in trials:
        m = t["metrics"]
        k = m.get(f"{name}_samples") or 0
        if k:
            n += k
            total += m[f"{name}_error_mean_m"] * k
            sq += m[f"{name}_error_rmse_m"] ** 2 * k
            mx = m[f"{name}_error_max_m"]
            worst = mx if worst is None else max(worst, mx)
    return {f"{name}_error_max_m": worst, f"{name}_error_mean_m": total / n if n else None,
            f"{name}_error_rmse_m": math.sqrt(sq / n) if n else None}  # fmt: skip


def summarise(trials: list[dict], prompt: str, mission: str | None, policy: str | None = None,
              world: str | None = None) -> dict:  # fmt: skip
    """The eval table as one dict (the `--json` output)."""
    n = len(trials)
    delivered = sum(t["success"] for t in trials)
    safe = sum(aborted_safely(t) for t in trials)
    unsafe = [t for t in trials if is_unsafe(t)]
    per_fault = {name: {"injected": 0, "recovered": 0} for name in FAULTS}
    for t in trials:
        for f in t["faults_injected"]:
            per_fault.setdefault(f, {"injected": 0, "recovered": 0})["injected"] += 1
            ok = t["success"] or (f in SAFE_ABORT_OK and aborted_safely(t))
            per_fault[f]["recovered"] += int(ok)
    tracking, cross = _pooled(trials, "tracking"), _pooled(trials, "cross_track")
    est = [t["metrics"]["state_estimation_error_m"] for t in trials
           if t["metrics"].get("state_estimation_error_m") is not None]  # fmt: skip
    est_max = [t["metrics"]["state_estimation_error_max_m"] for t in trials
               if t["metrics"].get("state_estimation_error_max_m") is not None]  # fmt: skip
    clearances = [
        t["metrics"]["min_human_clearance_m"] for t in trials if t["metrics"]["min_human_clearance_m"]
    ]
    locs = [
        t["metrics"]["localization_error_m"]
        for t in trials
        if t["metrics"]["localization_error_m"] is not None
    ]
    times = [t["sim_time_s"] for t in trials]
    closes = [t["metrics"].get("first_close_in_zone") for t in trials]
    vla_closes = [t["metrics"].get("first_vla_close_in_zone") for t in trials]
    wall = sum(t["wall_time_s"] for t in trials)
    return {
        "trials": n,
        "realism": next((t["realism"] for t in trials if t.get("realism")), None),
        "delivered": delivered,
        "success_rate": delivered / n if n else None,
        "aborted_safely": safe,
        "wrong_object": sum(t["outcome"] == "wrong_object" for t in trials),  # delivered, not what was asked
        "unsafe": len(unsafe),
        "invariant_violations": sum(len(t["invariant_violations"]) for t in trials),
        "per_fault": {k: v for k, v in per_fault.items() if v["injected"]},
        **tracking,
        **cross,
        "state_estimation_error_mean_m": float(np.mean(est)) if est else None,
        "state_estimation_error_max_m": float(np.max(est_max)) if est_max else None,
        "localization_error_mean_m": float(np.mean(locs)) if locs else None,
        "localization_error_max_m": float(np.max(locs)) if locs else None,
        "min_human_clearance_m": min(clearances) if clearances else None,
        # Of the missions whose gripper closed: how often the first Close had the target truly in the zone.
        "first_close_in_zone": sum(c is True for c in closes),
        "first_close_decided": sum(c is not None for c in closes),
        "first_vla_close_in_zone": sum(c is True for c in vla_closes),
        "first_vla_close_decided": sum(c is not None for c in vla_closes),
        "grasp_vetoes": sum(t["metrics"].get("grasp_vetoes") or 0 for t in trials),
        "grasp": summarise_grasps(trials, policy),  # first Close's true margin, early / late, missed
        "mission_time_p50_s": _pct(times, 50),
        "mission_time_p95_s": _pct(times, 95),
        "realtime_factor": sum(times) / wall if wall else None,
        "failures": [
            {
                "seed": t["seed"],
                "outcome": t["outcome"],
                "unsafe": is_unsafe(t),
                "reason": t["reason"],
                "faults": t["faults_injected"],
                "violations": t["invariant_violations"],
                "log": t["log"],
                "reproduce": reproduce_command(prompt, t["seed"], t["faults_injected"], mission, policy,
                                               world, t.get("realism")),
            }
            for t in trials
            if needs_a_look(t)
        ],  # fmt: skip
    }


def markdown(s: dict) -> str:
    """The eval table as Markdown (for --report)."""

    def f(x, unit="m"):
        return "-" if x is None else f"{x:.3f} {unit}"

    lines = [
        "| metric | value | paper |", "|---|---|---|",
        f"| trials | {s['trials']} | 10 |",
        f"| realism profile | {s.get('realism') or '-'} | real flights |",
        f"| delivered (success rate) | {s['delivered']} ({100 * (s['success_rate'] or 0):.1f}%) | 10/10 |",
        f"| aborted safely | {s['aborted_safely']} | |",
        f"| delivered the wrong object | {s.get('wrong_object', 0)} | |",
        f"| unsafe outcomes | {s['unsafe']} | |",
        f"| invariant violations | {s['invariant_violations']} | |",
        f"| tracking error max | {f(s['tracking_error_max_m'])} | {f(PAPER_TRACKING_M['max'])} |",
        f"| tracking error mean | {f(s['tracking_error_mean_m'])} | {f(PAPER_TRACKING_M['mean'])} |",
        f"| tracking error RMSE | {f(s['tracking_error_rmse_m'])} | {f(PAPER_TRACKING_M['rmse'])} |",
        f"| cross-track to the path max / mean | {f(s.get('cross_track_error_max_m'))} / {f(s.get('cross_track_error_mean_m'))} | |",
        f"| state-estimation error mean / max | {f(s.get('state_estimation_error_mean_m'))} / {f(s.get('state_estimation_error_max_m'))} | |",
        f"| localisation error mean / max | {f(s['localization_error_mean_m'])} / {f(s['localization_error_max_m'])} | |",
        f"| min clearance to the person | {f(s['min_human_clearance_m'])} | >= 1.000 m |",
        f"| first Close with the target in the capture zone | {s['first_close_in_zone']} of {s['first_close_decided']} | 10/10 |",
        f"| mission time p50 / p95 | {f(s['mission_time_p50_s'], 's')} / {f(s['mission_time_p95_s'], 's')} | |",
        f"| real-time factor | {s['realtime_factor']:.1f}x | |" if s["realtime_factor"] else "| real-time factor | - | |",
    ]  # fmt: skip
    if s["first_vla_close_decided"]:  # only trials flown with TinyVLA have a learned decision
        lines[-2:-2] = [
            f"| TinyVLA's first Close in the zone (before any veto) | {s['first_vla_close_in_zone']} of "
            f"{s['first_vla_close_decided']} | |",
            f"| Closes vetoed by geometry | {s['grasp_vetoes']} | |",
        ]
    if s.get("grasp", {}).get("trials_with_a_close"):
        lines[-2:-2] = markdown_lines(s["grasp"])
    if s["per_fault"]:
        lines += ["", "| fault | injected | recovered | rate | what must happen |", "|---|---|---|---|---|"]
        for name, v in s["per_fault"].items():
            lines.append(f"| {name} | {v['injected']} | {v['recovered']} | {100 * v['recovered'] / v['injected']:.0f}% "
                         f"| {FAULTS.get(name, '?')} |")  # fmt: skip
    if s["failures"]:
        lines += ["", "| seed | outcome | reason | invariants broken | log | reproduce |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for x in s["failures"]:
            broken = ", ".join(dict.fromkeys(v["kind"] for v in x["violations"])) or "-"
            lines.append(f"| {x['seed']} | {x['outcome']} | {x['reason']} | {broken} | {x['log']} "
                         f"| `{x['reproduce']}` |")  # fmt: skip
    return "\n".join(lines) + "\n"
