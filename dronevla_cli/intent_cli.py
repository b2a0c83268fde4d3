"""`dronevla intent`: show the task queue a prompt makes, without flying.

dronevla intent "bring me something to drink" --world config/worlds/lab.yaml --seed 3
dronevla intent "bring me the red cup and then the apple" --json

No survey runs: the objects "seen" are every object of the world's layout for that seed (what a
survey that missed nothing would report), and the person stands where the seed puts them.
"""

from __future__ import annotations

import json
import os
import select
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

CHOICE_TIMEOUT_S = 60.0


def terminal_chooser(console: Console, timeout_s: float = CHOICE_TIMEOUT_S):
    """A Chooser that asks on the terminal with a numbered list; no answer in `timeout_s` takes the best."""

    pending: list[str] = []

    def next_line() -> str | None:
        """One typed line, or None after `timeout_s` without input (raw reads: no hidden buffering)."""
        if pending:
            return pending.pop(0)
        ready, _, _ = select.select([sys.stdin], [], [], timeout_s)
        if not ready:
            return None
        data = os.read(sys.stdin.fileno(), 4096).decode(errors="replace")
        lines = data.splitlines() or [""]  # EOF reads as Enter
        pending.extend(lines[1:])
        return lines[0]

    def choose(request, candidates) -> int:
        console.print(f"[bold]{escape(request.clause)!s}[/]: {len(candidates)} objects fit about as well:")
        for k, c in enumerate(candidates, 1):
            console.print(f"  {k}. {escape(c.description)} ({c.label}): {escape(c.why)}", highlight=False)
        while True:
            console.print(escape(f"which one? [1-{len(candidates)}, Enter = 1, {timeout_s:g} s] "), end="")
            answer = next_line()
            if answer is None:
                console.print("\nno answer: taking 1", highlight=False)
                return 0
            answer = answer.strip()
            if not answer:
                return 0
            if answer.isdigit() and 1 <= int(answer) <= len(candidates):
                return int(answer) - 1
            console.print(f"please type a number from 1 to {len(candidates)}")

    return choose


def seeded_layout(world, seed: int):
    """The layout the simulator draws for `seed` (`Simulation` takes the first of three spawned streams)."""
    import numpy as np

    from dronevla_cli.sim.layout import sample_layout

    return sample_layout(world, np.random.default_rng(seed).spawn(3)[0])


def interactive(console: Console, yes: bool, as_json: bool) -> bool:
    """Whether to ask the user about ambiguous matches: a terminal on both ends, and not --yes / --json."""
    return not yes and not as_json and console.is_terminal and sys.stdin.isatty()


def intent(
    prompt: Annotated[str, typer.Argument(help='What the person says, e.g. "bring me something to drink".')],
    world: Annotated[Path | None, typer.Option(help="World file; default: the config's world.")] = None,
    seed: Annotated[
        int, typer.Option(min=0, max=2**32 - 1, help="The layout seed: where objects and the person are.")
    ] = 0,
    config: Annotated[
        Path | None, typer.Option(help="Platform config; default: config/default.yaml.")
    ] = None,
    yes: Annotated[
        bool, typer.Option("--yes", help="Never ask: take the best match, list the others.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print exactly one JSON object on stdout.")] = False,
) -> None:
    """Parse a prompt into its prioritised task queue and match each task to an object, without flying.

    Exit codes: [bold]0[/] every task matched an object; [bold]1[/] some task matched nothing (the
    objects seen are listed); [bold]2[/] usage, config or prompt errors.
    """
    from dronevla_cli.config import ConfigError, load_platform, load_world
    from dronevla_cli.intent.grammar import IntentError
    from dronevla_cli.intent.plan import parse_plan
    from dronevla_cli.intent.resolve import Scene, needs_matcher, resolve_queue, seen_from_layout
    from dronevla_cli.intent.semantic import shared_matcher, unavailable_reason
    from dronevla_cli.sim.layout import LayoutError
    from dronevla_cli.types import TaskKind

    err = Console(stderr=True, soft_wrap=True)
    try:
        platform, platform_file = load_platform(config)
        world_spec = load_world(platform, platform_file, world)
        plan = parse_plan(prompt, tuple(world_spec.places))
        layout = seeded_layout(world_spec, seed)
    except ConfigError as exc:
        err.print(f"[bold red]error:[/] {escape(chr(10).join(exc.problems))}", highlight=False)
        raise typer.Exit(2) from None
    except (IntentError, LayoutError) as exc:
        err.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(2) from None
    seen = seen_from_layout(world_spec, layout)
    scene = Scene(tuple(layout.person_xy), tuple(world_spec.table.center_m))
    matcher, note = None, None
    if plan.kind == TaskKind.SURVEY:  # fetches nothing: what a survey would report is the answer
        queue, found = [_survey_entry(plan.requests[0], seen)], True
    else:
        if needs_matcher(plan, world_spec):
            note = unavailable_reason()
            matcher = None if note else shared_matcher()
        chooser = terminal_chooser(err) if interactive(err, yes, as_json) else None
        resolutions = resolve_queue(plan, seen, scene, matcher, chooser)
        queue, found = [r.as_dict() for r in resolutions], all(r.label is not None for r in resolutions)
    out = {
        "prompt": prompt,
        "seed": seed,
        "world": str(world or platform.world),
        "seen_from": f"the world's seeded layout (seed {seed}): every object, as if a survey saw them all",
        "person_xy": [round(v, 3) for v in layout.person_xy],
        "queue": queue,
        "matcher": None if matcher is None else {"model": "all-MiniLM-L6-v2", "load_s": matcher.load_s},
    }
    if note:
        out["note"] = note
    if as_json:
        sys.stdout.write(json.dumps(out) + "\n")
    else:
        _print_queue(Console(), out)
    raise typer.Exit(0 if found else 1)


def _survey_entry(request, seen) -> dict:
    """The queue entry of a survey prompt: no object to fetch; the survey reports every object it sees."""
    labels = sorted(s.label for s in seen)
    return {"priority": request.priority, "why_priority": request.why_priority, "request": "",
            "clause": request.clause, "task_kind": "survey", "place": None, "qualifier": None, "label": None,
            "method": "survey", "ambiguous": False, "asked": False, "alternatives": [], "candidates": [],
            "seen": labels, "reason": f"a survey fetches nothing: it flies over the table and reports the "
            f"{len(labels)} objects it sees"}  # fmt: skip


def _print_queue(console: Console, out: dict) -> None:
    console.print(f"[bold]{escape(out['prompt'])}[/]", highlight=False)
    console.print(f"seen: {escape(out['seen_from'])}", highlight=False)
    for r in out["queue"]:
        q = r["qualifier"]
        qual = "" if q is None else f"  ({q['kind']}" + (f" {q['anchor']}" if q.get("anchor") else "") + ")"
        if r["method"] == "survey":
            console.print(f"{r['priority']}. {escape(r['clause'])} -> survey: {escape(', '.join(r['seen']))}",
                          highlight=False)  # fmt: skip
            continue
        obj = f"[green]{r['label']}[/]" if r["label"] else "[red]not found[/]"
        console.print(f"{r['priority']}. {escape(r['clause'])}{escape(qual)} -> {obj}  \\[{r['method']}]",
                      highlight=False)  # fmt: skip
        console.print(f"   why: {escape(r['reason'])}", highlight=False)
        console.print(f"   priority: {escape(r['why_priority'])}", highlight=False)
        if r["alternatives"]:
            console.print(f"   also close: {', '.join(r['alternatives'])}", highlight=False)
    if out.get("note"):
        console.print(f"[yellow]note:[/] {escape(out['note'])}", highlight=False)
