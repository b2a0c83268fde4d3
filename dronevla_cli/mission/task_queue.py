"""The mission's task queue: one object per flight leg, worked through in priority order.

The runner holds one `TaskQueue` when the prompt needs more than the vertical slice's single named
target (several objects, a spatial qualifier, or a request that names no object). The machine is the
same: `locate` resolves the current request against what the survey saw, the fetch phases fly it,
and after a completed hand-over (or put-down) `next_task` re-enters `locate` for the next request
instead of returning home. Every decision is logged: the queue with its priorities at take-off,
each resolution with its ranked candidates, each task's outcome.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from dronevla_cli.intent.plan import IntentPlan, TaskRequest
from dronevla_cli.intent.resolve import (
    Chooser,
    Resolution,
    Scene,
    SeenObject,
    catalogue,
    resolve_request,
)
from dronevla_cli.intent.semantic import SemanticMatcher
from dronevla_cli.types import ObjectInfo, Task

if TYPE_CHECKING:
    from dronevla_cli.config import WorldSpec
    from dronevla_cli.mission.context import MissionContext
    from dronevla_cli.mission.world_model import WorldModel


@dataclass
class TaskRecord:
    """One request and what became of it."""

    request: TaskRequest
    resolution: Resolution | None = None
    outcome: str = "pending"  # pending / active / delivered / not_found / aborted
    t_start: float | None = None
    t_end: float | None = None

    def as_dict(self) -> dict:
        d = {
            "priority": self.request.priority,
            "request": self.request.clause,
            "target": None,
            "outcome": self.outcome,
            "why_priority": self.request.why_priority,
        }
        if self.resolution is not None:
            d.update(
                target=self.resolution.label,
                method=self.resolution.method,
                reason=self.resolution.reason,
                alternatives=self.resolution.alternatives,
            )
        if self.t_start is not None and self.t_end is not None:
            d["duration_s"] = round(self.t_end - self.t_start, 2)
        return d


@dataclass
class TaskQueue:
    """The requests of one prompt and which one the mission is working on."""

    plan: IntentPlan
    matcher: SemanticMatcher | None = None  # None when semantic matching is off
    choose: Chooser | None = None
    records: list[TaskRecord] = field(default_factory=list)
    index: int = 0

    def __post_init__(self) -> None:
        self.records = [TaskRecord(r) for r in self.plan.requests]

    @property
    def current(self) -> TaskRecord | None:
        return self.records[self.index] if self.index < len(self.records) else None

    def taken(self) -> frozenset[str]:
        return frozenset(
            r.resolution.label
            for r in self.records[: self.index]
            if r.resolution is not None and r.outcome == "delivered"
        )

    def locate(self, ctx: MissionContext) -> str | None:
        """Resolve the current request against the survey's inventory; its label, or None (reason logged)."""
        rec = self.current
        if rec is None:
            return None
        if rec.t_start is None:
            rec.t_start = ctx.t
        rec.outcome = "active"
        seen = seen_from_world_model(ctx.beliefs.wm, ctx.world)
        person = (
            None if ctx.beliefs.wm.person is None else tuple(float(v) for v in ctx.beliefs.wm.person.p_xy)
        )
        scene = Scene(person, tuple(ctx.world.table.center_m), viewer_xy=tuple(float(v) for v in ctx.p[:2]))
        res = resolve_request(rec.request, seen, scene, self.matcher, self.choose, self.taken())
        rec.resolution = res
        ctx.log.event("task_resolved", **res.as_dict())
        return res.label

    def task_for(self, ctx: MissionContext, label: str) -> Task:
        """The Task the fetch phases fly for the current request: the detector's query is its description."""
        req = self.current.request
        description = ctx.beliefs.wm.seen_descriptions.get(label, label.replace("_", " "))
        return Task(req.kind, description, place=req.place or ctx.mission.place, prompt=self.plan.prompt)

    def finish_current(self, ctx: MissionContext, outcome: str) -> bool:
        """Close the current task; True when another one follows (the mission goes on to it)."""
        rec = self.current
        if rec is None:
            return False
        rec.outcome, rec.t_end = outcome, ctx.t
        ctx.log.event(
            "task_finished",
            priority=rec.request.priority,
            outcome=outcome,
            target=None if rec.resolution is None else rec.resolution.label,
        )
        self.index += 1
        if self.current is None:
            return False
        _reset_target(ctx)
        return True

    def close_open(self, t: float, outcome: str) -> None:
        """At the end of the mission: the active task gets `outcome`, the untouched ones 'not_started'."""
        for rec in self.records:
            if rec.outcome == "active":
                rec.outcome, rec.t_end = outcome, t
            elif rec.outcome == "pending":
                rec.outcome = "not_started"

    @property
    def all_delivered(self) -> bool:
        return all(r.outcome == "delivered" for r in self.records)

    def summary(self) -> list[dict]:
        return [r.as_dict() for r in self.records]

    def log_queue(self, ctx: MissionContext) -> None:
        ctx.log.event("task_queue", tasks=[r.as_dict() for r in self.plan.requests])


def _reset_target(ctx: MissionContext) -> None:
    """Forget the delivered target so `locate` and the fetch phases start afresh for the next object."""
    wm = ctx.beliefs.wm
    wm.clear_target()
    ctx.book.grasp_failures = 0
    ctx.book.reacquire_count = 0
    ctx.beliefs.approach_normal = None
    ctx.task = replace(ctx.task, target_query=None)


def seen_from_world_model(wm: WorldModel, world: WorldSpec, min_views: int = 3) -> list[SeenObject]:
    """What the survey's inventory saw in at least `min_views` frames, with fused positions."""
    cat = catalogue(world)
    out = []
    for label, description in wm.seen_descriptions.items():
        est = wm.objects.estimate(label)
        if est is None or est[1] < min_views:
            continue
        info, graspable = cat.get(label) or _by_description(world, label, description)
        p = est[0]
        out.append(
            SeenObject(
                label, description, (float(p[0]), float(p[1]), float(p[2])), info, graspable, int(est[1])
            )
        )
    return out


def _by_description(world: WorldSpec, label: str, description: str) -> tuple[ObjectInfo, bool]:
    """What a track seen as `description` ("red cup") is, from the kinds of object the world file lists:
    the first whose description it is, renamed `label` (a track is not an instance); else its last word."""
    from dronevla_cli.perception.oracle import describe

    for o in world.objects:
        info = ObjectInfo(label, o.category, o.color, tuple(o.synonyms))
        if describe(info) == description:
            return info, o.graspable
    return ObjectInfo(label, description.split()[-1]), True
