"""Before take-off: decide whether a prompt needs the task queue, and check it can mean something here.

    planned = plan_tasks("bring me something to drink", world)   # None: the vertical slice's path

A plain prompt that names an object of the world's catalogue ("bring me the red cup") returns None
and flies exactly as before. Anything else (several objects, a spatial qualifier, a request that
names no known object) returns a Planned queue; when a request needs the semantic model it is loaded
now, on the ground, so that no mission state waits for it. A clause the grammar could not read and
that matches nothing in the world's catalogue is refused here with the parser's usual message.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from dronevla_cli.config import WorldSpec
from dronevla_cli.intent.grammar import EXAMPLES, IntentError
from dronevla_cli.intent.plan import IntentPlan, parse_plan
from dronevla_cli.intent.resolve import Scene, SeenObject, catalogue, needs_matcher, resolve_request
from dronevla_cli.intent.semantic import SemanticMatcher, shared_matcher, unavailable_reason
from dronevla_cli.types import Task, TaskKind

if TYPE_CHECKING:
    from rich.console import Console


@dataclass(frozen=True)
class Planned:
    """A prompt that runs as a task queue: its plan, the matcher it needs (or None) and the first Task."""

    plan: IntentPlan
    matcher: SemanticMatcher | None
    first_task: Task


def plan_tasks(prompt: str, world: WorldSpec, console: Console | None = None) -> Planned | None:
    """The queue for `prompt`, or None when the rule-based single-task path decides it; IntentError if
    the prompt is empty, names an unknown place, mixes task kinds, or means nothing in this world."""
    plan = parse_plan(prompt, tuple(world.places))
    if plan.kind == TaskKind.SURVEY:
        return None
    semantic = needs_matcher(plan, world)
    if plan.is_plain and not semantic:
        return None
    kinds = {r.kind for r in plan.requests}
    if len(kinds) > 1:
        raise IntentError(
            "one prompt can fetch several objects for one kind of task, not "
            + " and ".join(sorted(k.value for k in kinds))
            + "; give them as separate runs"
        )
    matcher = None
    if semantic:
        why_not = unavailable_reason()
        unread = [r for r in plan.requests if not r.rule_parsed]
        if why_not and unread:
            raise IntentError(
                f"cannot understand the prompt {prompt!r} without the semantic matcher ({why_not}); "
                "try e.g. " + " / ".join(f'"{e}"' for e in EXAMPLES)
            )
        if not why_not:
            matcher = shared_matcher()
            if console is not None and not matcher.loaded:
                console.print(
                    "loading the semantic intent model (all-MiniLM-L6-v2, offline) ...", highlight=False
                )
            matcher.load()
        _check_meaningful(plan, world, matcher)
    first = plan.requests[0]
    return Planned(plan, matcher, Task(first.kind, None, place=first.place, prompt=prompt))


def _check_meaningful(plan: IntentPlan, world: WorldSpec, matcher: SemanticMatcher | None) -> None:
    """Refuse clauses the grammar could not read that match no object the world knows of."""
    known = [
        SeenObject(label, label.replace("_", " "), (0.0, 0.0, 0.0), info, graspable)
        for label, (info, graspable) in catalogue(world).items()
    ]
    cx, cy = world.table.center_m
    scene = Scene(None, (float(cx), float(cy)))
    for req in plan.requests:
        if req.rule_parsed:
            continue
        if resolve_request(replace(req, qualifier=None), known, scene, matcher).label is None:
            raise IntentError(
                f"cannot understand the prompt {plan.prompt!r} (nothing in this world fits {req.clause!r}); "
                "try e.g. " + " / ".join(f'"{e}"' for e in EXAMPLES)
            )
