"""`dronevla logs export`: mission logs in the formats other tools read.

    dronevla logs export logs/<mission>.mcap --rosbag2 out/bag        # ROS 2 bag (MCAP storage, CDR)
    dronevla logs export logs/*.mcap --lerobot data/flights           # each mission a LeRobot v3.0 episode
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

EXIT_USAGE, EXIT_FAILED = 2, 3
err = Console(stderr=True, soft_wrap=True)


def _fail(message: str, code: int = EXIT_USAGE) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(code)


def _rosbag2(log_path: Path, out: Path, as_json: bool) -> None:
    from dronevla_cli.record.replay import ReplayError, open_log
    from dronevla_cli.record.rosbag_export import ExportError, export_rosbag2

    try:
        log = open_log(log_path)
        written = export_rosbag2(log, out)
    except (ReplayError, ExportError) as exc:
        _fail(str(exc))
    if log.truncated:
        err.print(f"[yellow]note[/]: {escape(str(log_path))} is cut short ({escape(log.error or '')}); "
                  "exported what it holds", highlight=False)  # fmt: skip
    if as_json:
        report = {"bag": str(out), "topics": {t: {"type": ty, "count": n} for t, (ty, n) in written.items()}}
        sys.stdout.write(json.dumps(report) + "\n")
        return
    total = sum(n for _, n in written.values())
    typer.echo(f"wrote {out}: {total} messages on {len(written)} topics (rosbag2, MCAP storage)")


def export(
    logs: Annotated[list[Path], typer.Argument(help="Mission logs (.mcap), or folders of them.")],
    rosbag2: Annotated[
        Path | None, typer.Option("--rosbag2", help="Write a ROS 2 bag folder here (one log).")
    ] = None,
    lerobot: Annotated[
        Path | None,
        typer.Option("--lerobot", help="Write a LeRobotDataset v3.0 here: each mission an episode."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Export mission logs: a ROS 2 bag of one log (--rosbag2), or flight episodes (--lerobot)."""
    if (rosbag2 is None) == (lerobot is None):
        _fail("give exactly one of --rosbag2 OUT or --lerobot OUT")
    if rosbag2 is not None:
        if len(logs) != 1 or logs[0].is_dir():
            _fail("--rosbag2 exports one .mcap log at a time")
        _rosbag2(logs[0], rosbag2, as_json)
        return
    from dronevla_cli.record.lerobot_export import lerobot_command

    lerobot_command(logs, lerobot, as_json, _fail)
