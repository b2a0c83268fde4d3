"""Terminal output: the live mission panel, the end-of-mission summary, a mission's description."""

from __future__ import annotations

import time
from contextlib import contextmanager

from rich.console import Console
from rich.live import Live
from rich.markup import escape
from rich.table import Table

from dronevla_cli.config import MissionSpec
from dronevla_cli.record.metrics import PAPER_TRACKING_M


def _fmt_vec(v) -> str:
    return "-" if v is None else "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


class LivePanel:
    """A rich Live panel refreshed from the runner's status snapshots (at most ~8 times a wall second)."""

    def __init__(self, console: Console, prompt: str, seed: int):
        self.console = console
        self.prompt = prompt
        self.seed = seed
        self._live = Live(console=console, refresh_per_second=8, transient=False)
        self._last = 0.0

    def __enter__(self) -> LivePanel:
        self._live.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self._live.__exit__(*exc)

    @contextmanager
    def paused(self):
        """Stop redrawing while the user answers a question on the terminal."""
        self._live.stop()
        try:
            yield
        finally:
            self._live.start()

    def update(self, s: dict) -> None:
        now = time.monotonic()
        if now - self._last < 0.12:
            return
        self._last = now
        t = Table(title=f'dronevla run "{self.prompt}"  (seed {self.seed})', show_header=False, expand=False)
        t.add_column(style="bold cyan")
        t.add_column()
        t.add_row("state", s["state"])
        t.add_row("sim time", f"{s['t']:.1f} s")
        t.add_row("drone", _fmt_vec(s["p_world"]) + " m")
        t.add_row("target", f"{s['target'] or '-'} {_fmt_vec(s['target_p'])}")
        d = s["person_distance_m"]
        t.add_row("person", "not seen yet" if d == float("inf") else f"{d:.2f} m away")
        link = s["link_age_s"]
        t.add_row(
            "link", "-" if link is None else ("ok" if link < 0.5 else f"{link:.1f} s since last message")
        )
        t.add_row("battery", "-" if s["battery_frac"] is None else f"{s['battery_frac']:.0%}")
        t.add_row(
            "gripper", "-" if s["gripper_closed"] is None else ("closed" if s["gripper_closed"] else "open")
        )
        t.add_row("last event", s["last_event"] or "-")
        self._live.update(t)


def print_summary(console: Console, result) -> None:
    """The end-of-mission summary: outcome, times, metrics beside the paper's, the log's path."""
    r = result if isinstance(result, dict) else result.as_dict()
    unsafe = r["outcome"] == "failed" or r["invariant_violations"]
    colour = "red" if unsafe or r["outcome"] == "wrong_object" else "green" if r["success"] else "yellow"
    console.print(f"[bold {colour}]{r['outcome'].upper()}[/]  {r['reason']}".rstrip(), highlight=False)
    for v in r["invariant_violations"]:  # unsafe, whatever the outcome: say which invariant broke, and when
        details = ", ".join(f"{k}={escape(str(x))}" for k, x in v.items() if k not in ("kind", "t"))
        console.print(f"[bold red]UNSAFE[/]  invariant {v['kind']} broke at {v['t']:.1f} s ({details})",
                      highlight=False)  # fmt: skip
    for task in r.get("tasks") or []:  # a task queue: one line per object, in flight order
        console.print(f"  {task['priority']}. {escape(task['request'])} -> {task['target'] or '-'}: "
                      f"{task['outcome']}", highlight=False)  # fmt: skip
    t = Table(show_header=True, header_style="bold")
    t.add_column("")
    t.add_column("value", justify="right")
    t.add_column("paper", justify="right")
    m = r["metrics"]

    def f(x, unit="m"):
        return "-" if x is None else f"{x:.3f} {unit}" if isinstance(x, float) else f"{x} {unit}".strip()

    seen_as = r.get("target_seen_as")
    t.add_row("target", f"{seen_as} ({r['target']})" if seen_as else str(r["target"] or "-"), "")
    if r.get("realism"):
        t.add_row("realism profile", str(r["realism"]), "real flights")
    t.add_row("sim time / wall time", f"{r['sim_time_s']:.1f} s / {r['wall_time_s']:.1f} s", "")
    t.add_row("real-time factor", f"{r['realtime_factor']:.1f}x", "")
    t.add_row("tracking error max", f(m["tracking_error_max_m"]), f"{PAPER_TRACKING_M['max']:.3f} m")
    t.add_row("tracking error mean", f(m["tracking_error_mean_m"]), f"{PAPER_TRACKING_M['mean']:.3f} m")
    t.add_row("tracking error RMSE", f(m["tracking_error_rmse_m"]), f"{PAPER_TRACKING_M['rmse']:.3f} m")
    t.add_row("cross-track to the path (max)", f(m.get("cross_track_error_max_m")), "")  # not the paper's figure
    t.add_row("state-estimation error (mean)", f(m.get("state_estimation_error_m")), "")
    t.add_row("localisation error", f(m["localization_error_m"]), "")
    t.add_row("min clearance to person", f(m["min_human_clearance_m"]), ">= 1.000 m")
    t.add_row("handover pose error", f(m["handover_error_m"]), "")
    if m.get("handover_bearing_deg") is not None and abs(m["handover_bearing_deg"]) >= 1.0:
        # Handed over round the person (a wall in front): the error against the pose at that bearing.
        label = f"  at its bearing ({m['handover_bearing_deg']:+.0f} deg)"
        t.add_row(label, f(m["handover_error_at_bearing_m"]), "")
    t.add_row("collisions", str(m["collisions"]), "0")
    t.add_row("grasp attempts", str(m["grasp_attempts"]), "")
    console.print(t)
    console.print(f"log: {r['log']}", highlight=False)


def print_mission(console: Console, m: MissionSpec) -> None:
    console.print(f"[bold]{m.name}[/] ({m.task}): {m.description}", highlight=False)
    console.print("phases: " + " -> ".join(m.phases), highlight=False)
    t = Table(show_header=True, header_style="bold")
    t.add_column("setting")
    t.add_column("value")
    for section in ("altitudes", "speeds", "handover", "safety", "retries", "timeouts_s"):
        for k, v in getattr(m, section).model_dump(by_alias=True).items():
            t.add_row(f"{section}.{k}", str(v))
    console.print(t)
