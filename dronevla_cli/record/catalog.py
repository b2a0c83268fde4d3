"""`dronevla logs list`: one row per mission log in a folder, read from each file's index only.

A complete MCAP file has a summary section (metadata and chunk indexes), so the prompt, the outcome
and the duration come without reading the whole file. A file that cannot be read is listed as broken,
with the reason; a killed run's file is listed as truncated.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path


@dataclass
class LogEntry:
    path: Path
    size_bytes: int
    date: str
    prompt: str
    outcome: str
    duration_s: float | None
    status: str  # "ok", "truncated" or "broken"
    reason: str = ""

    def as_dict(self) -> dict:
        return {
            "path": str(self.path),
            "size_bytes": self.size_bytes,
            "date": self.date,
            "prompt": self.prompt,
            "outcome": self.outcome,
            "duration_s": self.duration_s,
            "status": self.status,
            "reason": self.reason,
        }


def _entry(path: Path) -> LogEntry:
    from mcap.reader import make_reader

    size = path.stat().st_size
    mtime = datetime.fromtimestamp(path.stat().st_mtime, tz=UTC).strftime("%Y-%m-%d %H:%M")
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            meta = {}
            for rec in reader.iter_metadata():
                if rec.name == "dronevla.mission":
                    meta = json.loads(rec.metadata.get("metadata_json", "{}"))
            summary = None
            for _, _, message in reader.iter_messages(topics=["/mission/summary"]):
                summary = json.loads(message.data)
            stats = reader.get_summary().statistics if reader.get_summary() else None
    except Exception as exc:  # noqa: BLE001 - any failure to read the index is "not a complete log"
        return _fallback(path, size, mtime, exc)
    start = meta.get("start_epoch_ns")
    date = datetime.fromtimestamp(start / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M") if start else mtime
    if not str(meta.get("format", "")).startswith("dronevla-mcap/"):
        return LogEntry(
            path, size, date, "", "-", None, "broken", "an MCAP file, but not a dronevla mission log"
        )
    duration = summary.get("sim_time_s") if summary else None
    if duration is None and stats is not None and stats.message_count:
        duration = (stats.message_end_time - stats.message_start_time) / 1e9
    outcome = summary.get("outcome", "-") if summary else "no summary"
    return LogEntry(path, size, date, meta.get("prompt", ""), outcome, duration, "ok")


def _fallback(path: Path, size: int, mtime: str, exc: Exception) -> LogEntry:
    """No readable index: a killed run (truncated, still replayable) or not a mission log at all."""
    from dronevla_cli.record.reader import LogError, read_log

    try:
        log = read_log(path)
    except LogError as err:
        return LogEntry(path, size, mtime, "", "-", None, "broken", str(err).split(": ", 1)[-1])
    except Exception as err:  # noqa: BLE001
        return LogEntry(path, size, mtime, "", "-", None, "broken", f"{type(err).__name__}: {err}")
    if not str(log.metadata.get("format", "")).startswith("dronevla-mcap/"):
        return LogEntry(path, size, mtime, "", "-", None, "broken", "not a dronevla mission log")
    ends = [msgs[-1][0] for msgs in log.messages.values() if msgs]
    start = log.start_epoch_ns
    date = datetime.fromtimestamp(start / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M") if start else mtime
    reason = log.error or f"{type(exc).__name__}: {exc}"
    return LogEntry(path, size, date, log.metadata.get("prompt", ""), "incomplete", max(ends) if ends else None,
                    "truncated", reason)  # fmt: skip


def list_logs(folder: str | Path) -> list[LogEntry]:
    """Every *.mcap file under `folder` (not recursive), newest first."""
    folder = Path(folder)
    files = sorted(folder.glob("*.mcap"), key=lambda p: p.stat().st_mtime, reverse=True)
    return [_entry(p) for p in files]
