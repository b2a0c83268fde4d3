"""`dronevla logs export LOGS --lerobot OUT`: the command's side of `vla.flight_episodes`.

    dronevla logs export logs/*.mcap --lerobot data/flights
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape


def lerobot_command(logs: list[Path], out: Path, as_json: bool, fail: Callable[[str], None]) -> None:
    """Export the logs as flight episodes; `fail(message)` ends the command with exit 2."""
    from dronevla_cli.vla.dataset import DatasetError
    from dronevla_cli.vla.flight_episodes import export_flights

    try:
        report = export_flights(logs, out)
    except DatasetError as exc:
        fail(str(exc))
        return
    err = Console(stderr=True, soft_wrap=True)
    for log, why in report.skipped:
        err.print(f"[yellow]skipped[/] {escape(log)}: {escape(why)}", highlight=False)
    info = report.info
    if as_json:
        skipped = [{"log": f, "why": w} for f, w in report.skipped]
        sys.stdout.write(json.dumps({"dataset": str(out), "episodes": info["total_episodes"],
                                     "frames": info["total_frames"], "fps": info["fps"],
                                     "skipped": skipped}) + "\n")  # fmt: skip
        return
    delivered, n_skipped = info["dronevla"]["success"], len(report.skipped)
    typer.echo(f"wrote {out}: {info['total_episodes']} flights, {info['total_frames']} frames at "
               f"{info['fps']} Hz ({delivered} delivered); {n_skipped} logs skipped")
