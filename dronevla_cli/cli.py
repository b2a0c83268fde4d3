"""The `dronevla` command line: thin; it parses, loads config and calls one function of a component.

    dronevla run "bring me the red cup"
    dronevla run "bring me the red cup" --seed 7 --json
    dronevla missions validate missions/fetch_and_handover.yaml
    dronevla missions show missions/fetch_and_handover.yaml --graph
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from dronevla_cli import __version__

app = typer.Typer(
    rich_markup_mode="rich",
    no_args_is_help=True,
    help="Language-commanded aerial manipulation: fetch an object named in plain language and hand it over.",
)
missions_app = typer.Typer(rich_markup_mode="rich", no_args_is_help=True, help="Check and inspect mission files.")
app.add_typer(missions_app, name="missions")

err = Console(stderr=True, soft_wrap=True)

EXIT_OK, EXIT_NOT_DELIVERED, EXIT_USAGE, EXIT_FAILED = 0, 1, 2, 3


def _version(value: bool) -> None:
    if value:
        typer.echo(f"dronevla {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")] = False,
) -> None:
    """dronevla: dry-run in MuJoCo, fly over MAVLink, explain afterwards."""


def _fail_usage(message: str) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(EXIT_USAGE)


@app.command()
def run(
    prompt: Annotated[str, typer.Argument(help='What to do, e.g. "bring me the red cup".')],
    seed: Annotated[int, typer.Option(help="Fixes the object arrangement, the person and all noise.")] = 0,
    mission: Annotated[
        Path | None, typer.Option(help="Mission file; default: chosen from the prompt (missions/*.yaml).")
    ] = None,
    config: Annotated[Path | None, typer.Option(help="Platform config; default: config/default.yaml.")] = None,
    world: Annotated[Path | None, typer.Option(help="World file; default: the config's world.")] = None,
    backend: Annotated[str, typer.Option(help="Where to fly: 'sim' (the built-in MuJoCo dry-run).")] = "sim",
    log_dir: Annotated[Path | None, typer.Option(help="Folder for the mission log; default: the config's.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print exactly one JSON object on stdout.")] = False,
    live: Annotated[bool, typer.Option(help="Show the live panel (on a terminal).")] = True,
) -> None:
    """Fly one mission: take off, survey, find the object, fetch it, hand it over, return and land.

    Exit codes: [bold]0[/] delivered and landed; [bold]1[/] ended safely without delivering (aborted,
    object not found); [bold]2[/] usage, config or mission-file errors; [bold]3[/] the mission failed
    (did not end safely on the ground).
    """
    from dronevla_cli.mission.launch import LaunchError, launch

    try:
        result = launch(prompt, seed=seed, mission_path=mission, config_path=config, world_path=world,
                        backend=backend, log_dir=log_dir, live=live and not as_json, console=err)  # fmt: skip
    except LaunchError as exc:
        _fail_usage(str(exc))
        return
    if as_json:
        sys.stdout.write(json.dumps(result.as_dict(), default=_json_default) + "\n")
    else:
        from dronevla_cli.ui import print_summary

        print_summary(Console(), result)
    if result.success:
        raise typer.Exit(EXIT_OK)
    raise typer.Exit(EXIT_FAILED if result.outcome == "failed" else EXIT_NOT_DELIVERED)


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


@missions_app.command("validate")
def missions_validate(
    files: Annotated[list[Path], typer.Argument(help="Mission files to check.")],
) -> None:
    """Check mission files: every problem with file:line and field; exit 2 if any is wrong."""
    from dronevla_cli.config import ConfigError, load_mission

    bad = 0
    for f in files:
        try:
            m = load_mission(f)
        except ConfigError as exc:
            bad += 1
            for problem in exc.problems:
                err.print(f"[red]✗[/] {escape(problem)}", highlight=False)
            continue
        typer.echo(f"✓ {f}: mission {m.name!r} ({m.task}, {len(m.phases)} phases) is valid")
    if bad:
        raise typer.Exit(EXIT_USAGE)


@missions_app.command("show")
def missions_show(
    file: Annotated[Path, typer.Argument(help="Mission file.")],
    graph: Annotated[bool, typer.Option("--graph", help="Print the state machine as a Mermaid diagram.")] = False,
) -> None:
    """Show a mission: phases, limits, retries and timeouts, or its state diagram (--graph)."""
    from dronevla_cli.config import ConfigError, load_mission

    try:
        m = load_mission(file)
    except ConfigError as exc:
        for problem in exc.problems:
            err.print(f"[red]✗[/] {escape(problem)}", highlight=False)
        raise typer.Exit(EXIT_USAGE) from None
    if graph:
        from dronevla_cli.mission.states import mermaid_diagram

        typer.echo(mermaid_diagram(m))
        return
    from dronevla_cli.ui import print_mission

    print_mission(Console(), m)


def main() -> None:
    app()
