"""What a mission log says happened: header, state timeline, faults and recoveries, metrics.

Needs only the MCAP file: everything needed to interpret it (prompt, mission, platform, world) is in
its metadata, and the metrics are recomputed from its messages with the code the run used.

    >>> # report = analyse(open_log("logs/<mission>.mcap"))
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dronevla_cli.record import metrics as log_metrics
from dronevla_cli.record.reader import LogError, MissionLog, read_log
from dronevla_cli.record.shapes import drop_malformed

FORMAT_PREFIX = "dronevla-mcap/"
FORMAT_VERSION = 2  # 2: depth and segmentation as RawImage; Foxglove views (/tf, /scene, ...)
# Events that are faults, guards or the recoveries they triggered.
FAULT_KINDS = {"guard", "timeout", "reacquire", "reacquire_timeout", "back_off", "grasp_missed", "grasp_overshoot",
               "interrupt", "vehicle_error", "collision", "failsafe", "hold", "planning_failed", "replan",
               "planned_tight", "target_not_found", "person_not_found", "preflight_failed", "fault"}  # fmt: skip


class ReplayError(Exception):
    """The log cannot be replayed (missing, not MCAP, not a dronevla log, a newer format)."""


def open_log(path: str | Path) -> MissionLog:
    """Read a mission log, refusing files that are not dronevla logs or come from a newer format."""
    path = Path(path)
    if not path.exists():
        raise ReplayError(f"{path}: no such file")
    if path.is_dir():
        raise ReplayError(
            f"{path}: is a folder; give a .mcap file (or use `dronevla logs list --dir {path}`)"
        )
    if not path.is_file():  # a FIFO or a device would block or never end
        raise ReplayError(f"{path}: not a regular file")
    try:
        log = read_log(path)
    except LogError as exc:
        raise ReplayError(str(exc)) from None
    fmt = str(log.metadata.get("format", ""))
    if not fmt.startswith(FORMAT_PREFIX):
        raise ReplayError(
            f"{path}: an MCAP file, but not a dronevla mission log (no '{FORMAT_PREFIX}N' format tag)"
        )
    try:
        version = int(fmt[len(FORMAT_PREFIX) :])
    except ValueError:
        raise ReplayError(f"{path}: unreadable format tag {fmt!r}") from None
    if version > FORMAT_VERSION:
        raise ReplayError(f"{path}: written by a newer dronevla (log format {version}; this one reads up to "
                          f"{FORMAT_VERSION}): upgrade dronevla to replay it")  # fmt: skip
    log.gaps = drop_malformed(log)
    return log


def _msgs(log: MissionLog, topic: str) -> list[tuple[float, Any]]:
    return log.messages.get(topic, [])


def metrics_from_log(log: MissionLog) -> dict:
    """The metrics of `dronevla run --json`, recomputed from the log alone."""
    m = log_metrics.MissionMetrics.for_mission(log.metadata.get("mission", {}))
    truth_by_t = {t: msg for t, msg in _msgs(log, log_metrics.TRUTH_PERSON)}
    vehicle_by_t = {t: msg for t, msg in _msgs(log, log_metrics.TRUTH_VEHICLE)}  # older logs: none
    # The reference trajectory's point at each tick: the position setpoint sent then.
    reference_by_t = {t: msg.get("p_world") for t, msg in _msgs(log, log_metrics.SETPOINT)
                      if msg.get("mode") == "position"}  # fmt: skip
    # Non-tick messages logged at a tick's time were logged before that tick's telemetry.
    timeline: list[tuple[float, int, str, Any]] = []
    for topic in (log_metrics.PATH, log_metrics.EVENT, log_metrics.TRUTH_TARGET, log_metrics.TRUTH_HANDOVER,
                  log_metrics.TRUTH_GRASP):
        timeline += [(t, 0, topic, msg) for t, msg in _msgs(log, topic)]
    timeline += [(t, 1, log_metrics.TELEMETRY, msg) for t, msg in _msgs(log, log_metrics.TELEMETRY)]
    timeline.sort(key=lambda x: (x[0], x[1]))
    for t, _, topic, msg in timeline:
        if topic == log_metrics.TELEMETRY:
            m.on_tick(msg, truth_by_t.get(t), vehicle_by_t.get(t), reference_by_t.get(t))
        else:
            m.on_message(topic, msg)
    return m.as_dict()


@dataclass
class StateSpan:
    state: str
    t_enter: float
    duration_s: float | None  # None: the log ends in this state
    ended_by: str | None  # the event that ended it


@dataclass
class Analysis:
    """Everything the replay report shows."""

    summary: dict  # the same keys as `dronevla run --json`
    header: dict
    timeline: list[StateSpan]
    faults: list[dict]
    phase_times: dict[str, float]
    truncated: bool
    error: str | None
    end_t: float
    extra: dict = field(default_factory=dict)


def _end_time(log: MissionLog) -> float:
    ends = [msgs[-1][0] for msgs in log.messages.values() if msgs]
    return max(ends) if ends else 0.0


def state_timeline(log: MissionLog) -> list[StateSpan]:
    changes = _msgs(log, "/mission/state")
    end = _end_time(log)
    spans = []
    for i, (t, msg) in enumerate(changes):
        nxt = changes[i + 1] if i + 1 < len(changes) else None
        terminal = msg["to"] in ("done", "aborted")
        duration = (nxt[0] - t) if nxt else (0.0 if terminal else None)
        spans.append(StateSpan(msg["to"], t, duration, nxt[1]["event"] if nxt else None))
    if spans and spans[-1].duration_s is None:
        spans[-1].duration_s = end - spans[-1].t_enter
        spans[-1].ended_by = None
    return spans


def analyse(log: MissionLog) -> Analysis:
    """Summarise a log: the run's JSON keys (outcome, metrics, ...), a state timeline, faults."""
    meta = log.metadata
    timeline = state_timeline(log)
    events = [{"t": t, **msg} for t, msg in _msgs(log, log_metrics.EVENT)]
    faults = [e for e in events if e.get("kind") in FAULT_KINDS]
    recorded = _msgs(log, "/mission/summary")
    summary_rec = recorded[-1][1] if recorded else {}
    metrics = metrics_from_log(log)
    final_state = timeline[-1].state if timeline else None
    end_t = _end_time(log)
    if summary_rec:
        outcome, reason = summary_rec.get("outcome"), summary_rec.get("reason", "")
    elif log.truncated:
        outcome, reason = (
            "incomplete",
            f"the log ends at t = {end_t:.1f} s in state {final_state} ({log.error})",
        )
    else:
        outcome, reason = "unknown", "the log has no mission summary"
    target = next((e.get("label") for e in events if e.get("kind") == "target_located"), None)
    seen: list[str] = next(
        (e.get("seen") for e in reversed(events) if e.get("kind") in ("survey_done", "target_not_found")), []
    )
    phase_times: dict[str, float] = {}
    for span in timeline:
        phase = span.state.split("_")[0] if span.state not in ("back_off",) else span.state
        phase_times[phase] = phase_times.get(phase, 0.0) + (span.duration_s or 0.0)
    summary = {
        "outcome": outcome,
        "success": bool(summary_rec.get("success", False)),
        "reason": reason,
        "seed": meta.get("seed"),
        "prompt": meta.get("prompt"),
        "target": summary_rec.get("target", target),
        "sim_time_s": summary_rec.get("sim_time_s", round(end_t, 3)),
        "wall_time_s": summary_rec.get("wall_time_s"),
        "realtime_factor": summary_rec.get("realtime_factor"),
        "realism": meta.get("realism"),  # the sim's realism profile; None: a real vehicle or an older log
        "log": str(log.path),
        "final_state": final_state,
        "seen": summary_rec.get("seen", seen),
        "metrics": metrics,
    }
    tasks = summary_rec.get("tasks") or _tasks_from_events(events)
    if tasks:
        summary["tasks"] = tasks
    header = {
        "prompt": meta.get("prompt"), "mission_file": meta.get("mission_file"), "backend": meta.get("backend"),
        "realism": meta.get("realism"), "seed": meta.get("seed"), "start_time": _start_time(log), "outcome": outcome, "duration_s": round(end_t, 2),
    }  # fmt: skip
    return Analysis(summary, header, timeline, faults, phase_times, log.truncated, log.error, end_t,
                    extra={"gaps": dict(log.gaps)})


def _tasks_from_events(events: list[dict]) -> list[dict]:
    """A task queue's per-task lines from its events, for a log cut before its summary was written."""
    queued = next((e["tasks"] for e in events if e.get("kind") == "task_queue"), None)
    if not queued:
        return []
    tasks = [dict(t) for t in queued]
    resolved = [e for e in events if e.get("kind") == "task_resolved"]
    finished = [e for e in events if e.get("kind") == "task_finished"]
    for task, res in zip(tasks, resolved, strict=False):
        task.update(target=res.get("label"), method=res.get("method"), reason=res.get("reason"))
    for task, fin in zip(tasks, finished, strict=False):
        task["outcome"] = fin.get("outcome")
    return tasks


def _start_time(log: MissionLog) -> str:
    from datetime import UTC, datetime

    return datetime.fromtimestamp(log.start_epoch_ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def as_json(a: Analysis) -> dict:
    """`dronevla replay --json`: the run's keys, plus the timeline, faults and where a cut log ends."""
    out = dict(a.summary)
    out["header"] = a.header
    out["timeline"] = [{"state": s.state, "t_enter_s": round(s.t_enter, 3),
                        "duration_s": None if s.duration_s is None else round(s.duration_s, 3), "ended_by": s.ended_by}
                       for s in a.timeline]  # fmt: skip
    out["faults"] = a.faults
    out["phase_times_s"] = {k: round(v, 3) for k, v in a.phase_times.items()}
    out["truncated"] = a.truncated
    out["truncated_at_s"] = round(a.end_t, 3) if a.truncated else None
    out["read_error"] = a.error
    out["gaps"] = a.extra.get("gaps", {})
    return out
