"""Where the grasp policy closed, per trial and over an eval: the numbers that score TinyVLA in flight.

    dronevla eval --trials 200 --seed 5000 --policy vla-only --json   # the summary's "grasp" object

Per trial (`trial_grasps`, from its log's `/truth/grasp`, `/grasp/decision` and events): the true
capture-zone margin at the first Close the gripper acted on, at TinyVLA's first Close (vetoed or
not), and where geometry would first have closed when it only watched (`--policy vla-only`); the
number of Closes and of missed grasps. Over an eval (`summarise_grasps`): margin percentiles
p5 / p50 / p95, early Closes (the target outside the zone), late Closes (deeper than `LATE_CLOSE_M`),
missed grasps and deliveries, labelled with the grasp policy flown.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dronevla_cli.record import topics as T  # noqa: N812

# A first Close with the target inside the zone by more than this is late: the 1-2 cm band was flown
# through without closing (the geometric policy itself closes at an estimated 1.2 cm inside).
LATE_CLOSE_M = 0.02


def _read(path: Path) -> tuple[list[dict], list[dict], list[dict]]:
    """(truth at each decision, the decisions, the events) of one MCAP log, reading only those topics."""
    from mcap.reader import make_reader

    out: dict[str, list[dict]] = {T.TRUTH_GRASP: [], T.GRASP_DECISION: [], T.EVENT: []}
    with Path(path).open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(out)):
            out[channel.topic].append(json.loads(message.data))
    return out[T.TRUTH_GRASP], out[T.GRASP_DECISION], out[T.EVENT]


def _first_margin(truths: list[dict], pick) -> float | None:
    for t in truths:
        if pick(t) and t.get("margin_m") is not None:
            return float(t["margin_m"])
    return None


def trial_grasps(log: Path | str) -> dict:
    """One trial's grasp record from its log (true margins in m; None where it never happened)."""
    truths, decisions, events = _read(Path(log))
    # Each truth is logged right after its decision, for the same frame.
    geometric = {round(d["frame_t"], 6): d.get("geometric_command") for d in decisions}
    for t in truths:
        t["geometric_command"] = geometric.get(round(t["frame_t"], 6))
    watched = bool(truths) and all(t["geometric_command"] is not None for t in truths)
    return {
        "first_close_margin_m": _first_margin(truths, lambda t: t["command"] == "close"),
        "first_vla_close_margin_m": _first_margin(truths, lambda t: t.get("vla_command") == "close"),
        # Only where geometry judged every frame (vla-only): where it would have closed.
        "first_geometric_close_margin_m": _first_margin(truths, lambda t: t["geometric_command"] == "close")
        if watched else None,
        "decisions": len(truths),
        "closes": sum(e.get("kind") == "gripper" and e.get("command") == "close" for e in events),
        "missed_grasps": sum(e.get("kind") == "grasp_missed" for e in events),
    }  # fmt: skip


def _percentiles(values: list[float]) -> dict:
    if not values:
        return {"p5": None, "p50": None, "p95": None, "min": None, "max": None}
    v = np.asarray(values, dtype=float)
    return {"p5": float(np.percentile(v, 5)), "p50": float(np.percentile(v, 50)),
            "p95": float(np.percentile(v, 95)), "min": float(v.min()), "max": float(v.max())}  # fmt: skip


def summarise_grasps(trials: list[dict], policy: str | None) -> dict:
    """The eval's "grasp" object from trials carrying `trial_grasps` under "grasp" (others, e.g. crashed
    trials or unreadable logs, are left out: `trials` says how many count)."""
    recs = [(t, t["grasp"]) for t in trials if t.get("grasp") and "error" not in t["grasp"]]
    first = [g["first_close_margin_m"] for _, g in recs if g["first_close_margin_m"] is not None]
    pairs = [(g["first_close_margin_m"], g["first_geometric_close_margin_m"]) for _, g in recs]
    geo = [b for _, b in pairs if b is not None]
    vla_vs_geo = [a - b for a, b in pairs if a is not None and b is not None]
    return {
        "policy": policy or "config",
        "trials": len(recs),
        "delivered": sum(bool(t["success"]) for t, _ in recs),
        "trials_with_a_close": len(first),
        "first_close_margin_m": _percentiles(first),
        "early_closes": sum(m < 0 for m in first),
        "late_closes": sum(m > LATE_CLOSE_M for m in first),
        "late_close_m": LATE_CLOSE_M,
        "closes": sum(g["closes"] for _, g in recs),
        "missed_grasps": sum(g["missed_grasps"] for _, g in recs),
        "trials_with_a_missed_grasp": sum(g["missed_grasps"] > 0 for _, g in recs),
        # Where geometry only watched: its own first Close, and how much deeper the policy closed.
        "geometric_first_close_margin_m": _percentiles(geo) if geo else None,
        "deeper_than_geometry_m": _percentiles(vla_vs_geo) if vla_vs_geo else None,
    }  # fmt: skip


def markdown_lines(g: dict) -> list[str]:
    """Rows for eval's Markdown table (cm, as the README quotes them)."""

    def cm(x):
        return "-" if x is None else f"{100 * x:+.2f} cm"

    m = g["first_close_margin_m"]
    rows = [
        f"| first Close's true margin p5 / p50 / p95 ({g['policy']}) | {cm(m['p5'])} / {cm(m['p50'])} / "
        f"{cm(m['p95'])} | inside (> 0) |",
        f"| early Closes (outside the zone) / late (> {100 * g['late_close_m']:.0f} cm inside) | "
        f"{g['early_closes']} / {g['late_closes']} of {g['trials_with_a_close']} | 0 / - |",
        f"| missed grasps (trials with one) | {g['missed_grasps']} ({g['trials_with_a_missed_grasp']}) | |",
    ]
    geo = g.get("geometric_first_close_margin_m")
    if geo:
        rows.append(f"| geometry's would-be first Close p5 / p50 / p95 | {cm(geo['p5'])} / "
                    f"{cm(geo['p50'])} / {cm(geo['p95'])} | |")  # fmt: skip
    return rows
