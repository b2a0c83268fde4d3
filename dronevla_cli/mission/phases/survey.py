"""Survey: a full turn at the first view, a sweep facing the table at each further view, moves between."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dronevla_cli.geometry import Geofence, wrap_angle
from dronevla_cli.mission.context import MissionContext
from dronevla_cli.mission.phases.base import Behaviour, settled, yaw_to
from dronevla_cli.mission.phases.transit import LegBehaviour
from dronevla_cli.types import Setpoint, TaskKind

VIEW_RADIUS_M = 1.9  # further views: this far from the table centre
FIRST_SPAN_RAD = 2 * math.pi
SWEEP_SPAN_RAD = math.radians(100)


@dataclass
class ScanState:
    p: np.ndarray  # where it scans from, at survey altitude
    start_yaw: float
    span_rad: float
    t_scan: float | None = None  # when the turn began (None: still flying to the start pose)


def view_keep_m(ctx: MissionContext) -> float:
    """How far a survey viewpoint stays from the person (m)."""
    return ctx.mission.safety.clearance_m + ctx.mission.safety.plan_margin_m + 0.3


def next_view_xy(ctx: MissionContext) -> np.ndarray | None:
    """The next survey viewpoint: near the table, clear of the person, far from home."""
    c = np.array(ctx.world.table.center_m)
    fence = Geofence.from_world(ctx.world, ctx.mission)
    keep_m = view_keep_m(ctx)
    candidates = []
    for k in range(16):
        a = 2 * math.pi * k / 16
        p = c + VIEW_RADIUS_M * np.array([math.cos(a), math.sin(a)])
        if not fence.contains_xy(p, inset_m=0.2) or ctx.person_distance(p) < keep_m:
            continue
        candidates.append((float(np.linalg.norm(p - ctx.beliefs.home_xy)), p))
    if not candidates:
        return None
    return max(candidates, key=lambda c: c[0])[1]


class SurveyScan(Behaviour):
    """Turn in place at survey altitude; `next` to the next view, `surveyed` after the last."""

    def enter(self) -> None:
        ctx = self.ctx
        p = np.array([ctx.p[0], ctx.p[1], ctx.mission.altitudes.survey_m])
        if ctx.book.survey_view == 0:
            self.s = ScanState(p, ctx.yaw, FIRST_SPAN_RAD)
        else:
            face = yaw_to(ctx.p, np.array(ctx.world.table.center_m))
            self.s = ScanState(p, face - 0.5 * SWEEP_SPAN_RAD, SWEEP_SPAN_RAD)
        ctx.log.event("survey_view", view=ctx.book.survey_view, at=p.round(2).tolist())

    def tick(self) -> str | None:
        ctx, s = self.ctx, self.s
        if s.t_scan is None:
            ctx.setpoint = Setpoint(s.p, s.start_yaw)
            if settled(ctx, s.p, s.start_yaw, tol_m=0.1):
                s.t_scan = ctx.t
            return None
        rate = ctx.mission.speeds.survey_yaw_rate_rad_s
        progress = min(s.span_rad, rate * (ctx.t - s.t_scan))
        ctx.setpoint = Setpoint(s.p, float(wrap_angle(s.start_yaw + progress)))
        if progress < s.span_rad:
            return None
        ctx.book.survey_view += 1
        if ctx.book.survey_view < ctx.mission.survey_views and next_view_xy(ctx) is not None:
            return "next"
        person = ctx.beliefs.wm.person
        ctx.log.event("survey_done", seen=ctx.beliefs.wm.seen_summary(),
                      person=None if person is None else person.p_xy.round(2).tolist())  # fmt: skip
        if ctx.task.kind == TaskKind.SURVEY:
            ctx.model.delivered = True
            ctx.model.outcome = "surveyed"
        return "surveyed"


class SurveyMove(LegBehaviour):
    """Fly to the next viewpoint facing the table; `next_view` there (or at once if none is clear)."""

    def __init__(self, ctx: MissionContext) -> None:
        super().__init__(ctx)
        self.goal: np.ndarray | None = None

    def enter(self) -> None:
        super().enter()
        self.goal = next_view_xy(self.ctx)

    def tick(self) -> str | None:
        ctx = self.ctx
        walled_m = ctx.mission.safety.clearance_m + ctx.mission.safety.plan_margin_m
        if self.goal is not None and ctx.person_distance(self.goal) < walled_m:
            # The person, first seen (or seen better) on the way, stands where their margin walls off the
            # viewpoint chosen before: choose again now, rather than fly a leg the planner must refuse.
            old, self.goal = self.goal, next_view_xy(ctx)
            ctx.log.event("survey_view_moved", was=old.round(2).tolist(),
                          to=None if self.goal is None else self.goal.round(2).tolist())  # fmt: skip
        if self.goal is None:  # no viewpoint clear of the person: scan from here
            return "next_view"
        face = yaw_to(self.goal, np.array(self.ctx.world.table.center_m))
        event = self.leg.tick("survey", self.goal, final_yaw=face)
        return "next_view" if event == "next" else event
