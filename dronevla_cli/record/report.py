"""The terminal report of `dronevla replay`: header, state timeline, faults, metrics beside the paper's."""

from __future__ import annotations

from typing import Literal

from rich.console import Console
from rich.table import Table

from dronevla_cli.record.metrics import PAPER_TRACKING_M
from dronevla_cli.record.replay import Analysis


def _m(x, unit: str = "m") -> str:
    return "-" if x is None else f"{x:.3f} {unit}"


_TIMELINE_COLUMNS: tuple[tuple[str, Literal["left", "right"]], ...] = (
    ("t enter", "right"),
    ("state", "left"),
    ("duration", "right"),
    ("ended by", "left"),
)


def print_replay(console: Console, a: Analysis) -> None:
    h, s, m = a.header, a.summary, a.summary["metrics"]
    colour = "green" if s["success"] else "red" if s["outcome"] in ("failed", "incomplete") else "yellow"
    console.print(
        f'[bold]"{h["prompt"]}"[/]  seed {h["seed"]}  backend {h["backend"]}'
        + (f'  realism {h["realism"]}' if h.get("realism") else "") + f'  {h["start_time"]}',
        highlight=False,
    )
    console.print(f"mission file {h['mission_file']}", highlight=False)
    console.print(f"[bold {colour}]{s['outcome'].upper()}[/] after {h['duration_s']:.1f} s  {s['reason']}".rstrip(),
                  highlight=False)  # fmt: skip
    if a.truncated:
        console.print(
            f"[bold red]truncated log[/]: read up to t = {a.end_t:.2f} s; {a.error}", highlight=False
        )
    for topic, n in a.extra.get("gaps", {}).items():
        console.print(f"[bold red]gap[/]: {n} message(s) on {topic} could not be read (left out)",
                      highlight=False)  # fmt: skip

    tl = Table(title="state timeline", header_style="bold")
    for col, just in _TIMELINE_COLUMNS:
        tl.add_column(col, justify=just)
    for span in a.timeline:
        dur = "-" if span.duration_s is None else f"{span.duration_s:.2f} s"
        tl.add_row(
            f"{span.t_enter:.2f}", span.state, dur, span.ended_by or ("(log ends)" if a.truncated else "")
        )
    console.print(tl)

    if a.summary.get("tasks"):
        qt = Table(title="task queue", header_style="bold")
        for col in ("#", "request", "object", "outcome", "why"):
            qt.add_column(col)
        for k, task in enumerate(a.summary["tasks"], 1):
            why = "; ".join(x for x in (task.get("why_priority"), task.get("reason")) if x)
            qt.add_row(str(k), str(task.get("request", "")), str(task.get("target") or "-"),
                       str(task.get("outcome", "")), why)  # fmt: skip
        console.print(qt)

    if a.faults:
        ft = Table(title="faults, guards and recoveries", header_style="bold")
        ft.add_column("t", justify="right")
        ft.add_column("state")
        ft.add_column("what")
        for e in a.faults:
            details = {k: v for k, v in e.items() if k not in ("t", "kind", "state")}
            text = ", ".join(f"{k}={_short(v)}" for k, v in details.items())
            ft.add_row(f"{e['t']:.2f}", str(e.get("state", "")), f"[bold]{e['kind']}[/] {text}")
        console.print(ft)
    else:
        console.print("no faults, guards or recoveries")

    console.print(_metrics_table(m))

    pt = Table(title="time per phase", header_style="bold")
    pt.add_column("phase")
    pt.add_column("time", justify="right")
    for phase, secs in a.phase_times.items():
        pt.add_row(phase, f"{secs:.1f} s")
    console.print(pt)


def _metrics_table(m: dict) -> Table:
    """The replay's metrics beside the paper's (only figures measured the paper's way have one)."""
    mt = Table(title="metrics (recomputed from the log)", header_style="bold")
    mt.add_column("")
    mt.add_column("this mission", justify="right")
    mt.add_column("paper", justify="right")
    # Only the tracking error is measured the paper's way (true position against the reference at t).
    mt.add_row("tracking error max", _m(m["tracking_error_max_m"]), _m(PAPER_TRACKING_M["max"]))
    mt.add_row("tracking error mean", _m(m["tracking_error_mean_m"]), _m(PAPER_TRACKING_M["mean"]))
    mt.add_row("tracking error RMSE", _m(m["tracking_error_rmse_m"]), _m(PAPER_TRACKING_M["rmse"]))
    for leg, st in m["tracking_by_leg"].items():
        mt.add_row(
            f"  {leg} (max / mean / RMSE)", f"{_m(st['max'])} / {_m(st['mean'])} / {_m(st['rmse'])}", ""
        )
    cross = f"{_m(m.get('cross_track_error_max_m'))} / {_m(m.get('cross_track_error_mean_m'))}"
    mt.add_row("cross-track to the path (max / mean)", cross, "")
    est = f"{_m(m.get('state_estimation_error_m'))} / {_m(m.get('state_estimation_error_max_m'))}"
    mt.add_row("state-estimation error (mean / max)", est, "")
    mt.add_row("object localisation error", _m(m["localization_error_m"]), "")
    mt.add_row("min clearance to person (outside handover)", _m(m["min_human_clearance_m"]), ">= 1.000 m")
    mt.add_row("min clearance during handover", _m(m["min_human_clearance_handover_m"]), "")
    mt.add_row("handover pose error (position / facing)",
               f"{_m(m['handover_error_m'])} / {_m(m['handover_yaw_error_deg'], 'deg')}", "")  # fmt: skip
    if m.get("handover_bearing_deg") is not None:
        mt.add_row(f"  at its bearing round the person ({m['handover_bearing_deg']:+.0f} deg)",
                   f"{_m(m['handover_error_at_bearing_m'])} / "
                   f"{_m(m['handover_yaw_error_at_bearing_deg'], 'deg')}", "")  # fmt: skip
    mt.add_row("collisions", str(m["collisions"]), "0")
    mt.add_row("grasp attempts", str(m["grasp_attempts"]), "")
    return mt


def _short(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list) and len(v) > 4:
        return f"[{len(v)} items]"
    if isinstance(v, list):
        return "[" + ", ".join(_short(x) for x in v) + "]"
    return str(v)


def print_reprocess(console: Console, r: dict) -> None:
    """Agreement of a re-run component with what the mission logged, and the frames that differ."""
    share = "-" if r["agreement"] is None else f"{100 * r['agreement']:.1f}%"
    console.print(f"[bold]reprocess {r['component']}[/]: {r['agreed']}/{r['compared']} frames agree ({share})",
                  highlight=False)  # fmt: skip
    for d in r["differences"][:20]:
        console.print(f"  t = {d['t']:.2f} s  {d['what']}: logged {d['logged']}, now {d['reprocessed']}",
                      highlight=False)  # fmt: skip
    if len(r["differences"]) > 20:
        console.print(f"  ... and {len(r['differences']) - 20} more")
