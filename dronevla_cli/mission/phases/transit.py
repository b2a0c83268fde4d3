"""Flying a planned leg at transit altitude: plan, follow, replan when the person or the goal moved.

leg = LegFollower(ctx)          # one per transit state, reset on entry
event = leg.tick("to_home", ctx.beliefs.home_xy)   # "next" once settled at the end, "abort" if unplannable
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dronevla_cli.control.trajectory import PathFollower
from dronevla_cli.geometry import wrap_angle
from dronevla_cli.mission.context import MissionContext
from dronevla_cli.mission.guards import GUARD_MARGIN_M
from dronevla_cli.mission.phases.base import Behaviour, room_grid, settled, table_inflate_above_m, yaw_to
from dronevla_cli.mission.separation import (
    FOOTPRINT_HORIZON_S,
    footprint_gap_m,
    predicted_footprint,
    slow_factor,
    walking,
    watch_range_m,
)
from dronevla_cli.mission.world_model import PersonEstimate
from dronevla_cli.planning.planner import PlanningError
from dronevla_cli.types import Path

REPLAN_MOVED_M = 0.3  # the person or the goal moved this far since the plan: plan again
# With every way closed at the planning margin: people inflated by the clearance plus this (past the 1.08 m
# at which the guard acts on someone standing, and the 1.09 m where the governor stops the drone).
TIGHT_PEOPLE_MARGIN_M = 0.1
PLAN_RETRY_S = 5.0  # with no path, the leg hovers and tries again this long before it gives up
PLAN_RETRY_EVERY_S = 0.5
FOOTPRINT_REPLAN_MIN_S = 0.5  # a walk's footprint replans the leg at most this often


@dataclass
class LegState:
    """The leg being flown: its follower, what it was planned for, and how far its clock lags."""

    follower: PathFollower | None = None
    person_at_plan: np.ndarray | None = None
    goal_at_plan: np.ndarray | None = None
    lag_s: float = 0.0  # the leg's own clock runs this far behind the mission's (slowed near people)
    last_t: float = 0.0
    scale: float = 1.0  # the speed factor last applied
    footprint_end: np.ndarray | None = None  # where the walk planned around was predicted to end
    footprint_t: float = -np.inf  # when a footprint last replanned the leg
    bystanders_at_plan: list[np.ndarray] | None = None  # where the bystanders were when it was planned
    unplanned_since: float | None = None  # since when no path has been found (None: the leg has one)
    planned_try_t: float = -np.inf  # when a plan was last tried
    failed_reason: str = ""  # why the last plan failed


class LegFollower:
    """One transit state's leg: `reset()` on entry, `tick(leg, goal_xy)` every tick."""

    def __init__(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        self.s = LegState()

    def reset(self) -> None:
        self.s = LegState()

    def plan(self, leg: str, goal_xy: np.ndarray, final_yaw: float | None = None) -> PathFollower | None:
        """Plan from here to `goal_xy` at transit altitude and start following it; None if impossible.
        Around a walking person the plan keeps clear of where they are predicted to walk, if it can."""
        ctx = self.ctx
        alt = ctx.mission.altitudes.transit_m
        start = np.array([ctx.p[0], ctx.p[1], alt])
        goal = np.array([goal_xy[0], goal_xy[1], alt])
        footprint = predicted_footprint(ctx, FOOTPRINT_HORIZON_S)
        self.s.footprint_end = None if footprint is None else footprint[-1].copy()
        path: Path | None
        try:
            try:
                path = ctx.parts.planner.plan(room_grid(ctx, footprint), start, goal, alt, leg)
            except PlanningError:
                if footprint is None:
                    raise
                # The walk's footprint closes every way (it covers the goal, or the drone): plan around
                # the person alone; the slowing near S and the guard keep the clearance.
                self.s.footprint_end = None
                path = ctx.parts.planner.plan(room_grid(ctx), start, goal, alt, leg)
        except PlanningError as exc:
            path = self._plan_tight(leg, start, goal, alt, exc)
        if path is None:
            return None
        return self._follow(leg, path, final_yaw)

    def _plan_tight(self, leg: str, start: np.ndarray, goal: np.ndarray, alt: float,
                    exc: PlanningError) -> Path | None:  # fmt: skip
        """With every way closed at the planning margin (a bystander and the person who asks, their
        discs and the table walling off the goal: seeds 136 and 179), plan at TIGHT_PEOPLE_MARGIN_M:
        still beyond where the guard would act on people who stand; the slowing near S and the guard
        keep the clearance in flight. Still closed, and the leg's altitude high enough above the table's
        objects (`table_inflate_above_m`), beside the table within its margin, the people at the planning
        margin, then at the tight one (seeds 7473, 7707). None (the reason logged) when every one fails."""
        ctx = self.ctx
        beside = table_inflate_above_m(ctx, alt)
        tries: list[tuple[float | None, float | None]] = [(TIGHT_PEOPLE_MARGIN_M, None)]
        if beside is not None:
            tries += [(None, beside), (TIGHT_PEOPLE_MARGIN_M, beside)]
        for margin_m, table_m in tries:
            grid = room_grid(ctx, people_margin_m=margin_m, table_inflate_m=table_m)
            try:
                path = ctx.parts.planner.plan(grid, start, goal, alt, leg)
            except PlanningError:
                continue
            people_m = ctx.mission.safety.plan_margin_m if margin_m is None else margin_m
            ctx.log.event("planned_tight", leg=leg, people_margin_m=people_m, table_inflate_m=table_m,
                          reason=str(exc))  # fmt: skip
            self.s.footprint_end = None
            return path
        ctx.log.event("planning_failed", leg=leg, reason=str(exc))
        self.s.failed_reason = f"no safe path for the {leg} leg: {exc}"
        return None

    def _follow(self, leg: str, path: Path, final_yaw: float | None) -> PathFollower:
        """Start following a planned leg."""
        ctx = self.ctx
        # The planned polyline starts at transit altitude; begin it from where the drone is.
        far = np.linalg.norm(ctx.p - path.waypoints[0]) > 0.02
        wps = np.vstack([ctx.p, path.waypoints]) if far else path.waypoints
        path = Path(leg=leg, waypoints=wps, cost_m=path.cost_m)
        ctx.log.path(path)
        person = ctx.beliefs.wm.person
        self.s.person_at_plan = None if person is None else person.p_xy.copy()
        self.s.bystanders_at_plan = [b.p_xy.copy() for b in ctx.beliefs.wm.bystanders]
        ctx.book.active_leg = (leg, path.waypoints)
        return PathFollower(path, ctx.t, ctx.mission.speeds.cruise_m_s, final_yaw_rad=final_yaw)

    def _moved(self, goal_xy: np.ndarray) -> tuple[bool, bool]:
        """(the person moved, the goal moved) since the leg was planned."""
        s, person = self.s, self.ctx.beliefs.wm.person
        if s.follower is None:
            return False, False
        moved = False
        if person is not None:
            moved = (
                s.person_at_plan is None
                or float(np.linalg.norm(person.p_xy - s.person_at_plan)) > REPLAN_MOVED_M
            )
        moved = moved or _bystanders_moved(s.bystanders_at_plan, self.ctx.beliefs.wm.bystanders)
        # The goal itself can move (the person turned, so the point in front of them did).
        assert s.goal_at_plan is not None
        return moved, float(np.linalg.norm(s.goal_at_plan - goal_xy)) > REPLAN_MOVED_M

    def _footprint_touches(self) -> dict[str, float] | None:
        """Details when the walking person's predicted footprint over the rest of the leg comes within the
        clearance plus the planning margin of the rest of the path (a new walk: not one planned around)."""
        ctx, s = self.ctx, self.s
        if s.follower is None or ctx.t - s.footprint_t < FOOTPRINT_REPLAN_MIN_S:
            return None
        f = s.follower
        t_leg = ctx.t - s.lag_s
        left_s = max(f.duration_s - (t_leg - f.t0), 0.0)
        footprint = predicted_footprint(ctx, left_s)
        if footprint is None:
            return None
        if s.footprint_end is not None and np.linalg.norm(footprint[-1] - s.footprint_end) < REPLAN_MOVED_M:
            return None  # the walk this plan already keeps clear of
        ts = np.linspace(t_leg, t_leg + left_s, max(2, int(left_s / 0.2) + 1))
        rest = np.array([f.setpoint(float(t)).p_world[:2] for t in ts])
        gap = footprint_gap_m(footprint, rest)
        m = ctx.mission.safety
        if gap >= m.clearance_m + m.plan_margin_m:
            return None
        return {"footprint_gap_m": round(gap, 3), "horizon_s": round(min(left_s, FOOTPRINT_HORIZON_S), 2)}

    def _no_plan(self) -> str | None:
        """No path now: hover facing whoever of the people was seen longest ago (a bystander first) and try
        again every PLAN_RETRY_EVERY_S for PLAN_RETRY_S, then "abort" with the reason. The people's estimates
        jitter, and a way between two of them shut for one view opens again (seed 136); a bystander's
        estimate seen once, 0.8 m off and nearer the person who asks, shut every way until fresh views moved
        it (seed 179); the first view of a bystander, taken for the person who asks, pulled their track
        0.92 m toward the bystander, and the hover, facing the bystander, never saw them again (seed 7682)."""
        ctx, s = self.ctx, self.s
        s.follower = None
        if s.unplanned_since is None:
            s.unplanned_since = ctx.t
            ctx.entry.hold = None  # hover here, not where an earlier hold of this state was
        if ctx.t - s.unplanned_since < PLAN_RETRY_S:
            wm = ctx.beliefs.wm
            look = None
            if wm.bystanders:  # of two seen as long ago, the bystander
                look = min(wm.people, key=lambda b: (b.seen_t, b is wm.person))
            ctx.hold_here(None if look is None else yaw_to(ctx.p, look.p_xy))
            return None
        ctx.model.reason = ctx.model.reason or s.failed_reason
        return "abort"

    def tick(self, leg: str, goal_xy: np.ndarray, final_yaw: float | None = None) -> str | None:
        """Follow the plan, replan when the person or goal moved or a walk's footprint touches the rest of the
        path; `next` once settled at the end."""
        ctx, s = self.ctx, self.s
        moved, goal_moved = self._moved(goal_xy)
        touch = None if moved or goal_moved else self._footprint_touches()
        if s.follower is None or moved or goal_moved or touch is not None:
            if touch is not None:
                ctx.log.event("replan", leg=leg, reason="the person walks into the path", **touch)
                s.footprint_t = ctx.t
            elif moved or goal_moved:
                ctx.log.event("replan", leg=leg, reason="the person moved" if moved else "the goal moved")
            s.goal_at_plan = np.asarray(goal_xy, dtype=float).copy()
            if s.unplanned_since is not None and ctx.t - s.planned_try_t < PLAN_RETRY_EVERY_S:
                ctx.hold_here()
                return None
            s.planned_try_t = ctx.t
            follower = self.plan(leg, goal_xy, final_yaw)
            if follower is None:
                return self._no_plan()
            s.follower, s.lag_s, s.last_t, s.unplanned_since = follower, 0.0, ctx.t, None
        follower = s.follower
        # The leg's own clock runs slower near the separation distance: the drone slows rather than trip it.
        s.scale = slow_factor(ctx, GUARD_MARGIN_M, s.scale)
        if s.scale < 1.0:
            s.lag_s += (ctx.t - s.last_t) * (1.0 - s.scale)
        s.last_t = ctx.t
        t_leg = ctx.t - s.lag_s
        sp = follower.setpoint(t_leg)
        slow = s.scale < 1.0 and sp.v_world is not None
        sp = replace(sp, v_world=sp.v_world * s.scale) if slow else sp
        # Settle on the pose the plan ends in: the goal's yaw keeps drifting with the person's
        # estimated facing, and chasing it here would never settle (the alignment phase does). Until
        # then, the camera watches a person who walks or is near.
        finished = follower.finished(t_leg)
        yaw = None if finished else watch_walker_yaw(ctx)
        if yaw is None:
            ctx.book.ahead_seen_t = ctx.t  # it faces along its path
        elif sp.v_world is not None:
            yaw = glance_ahead_yaw(ctx, yaw, np.asarray(sp.v_world, dtype=float)[:2])
        ctx.setpoint = sp if yaw is None else replace(sp, yaw_rad=yaw)
        end = follower.path.waypoints[-1]
        if finished and settled(ctx, end, follower.final_yaw, tol_m=0.08):
            ctx.book.active_leg = None
            return "next"
        return None


def _bystanders_moved(at_plan: list[np.ndarray] | None, bystanders: list[PersonEstimate]) -> bool:
    """Someone else came into view, or a bystander moved REPLAN_MOVED_M, since the leg was planned."""
    if not bystanders:
        return False
    if at_plan is None or len(at_plan) != len(bystanders):
        return True
    pairs = zip(bystanders, at_plan, strict=True)
    return any(float(np.linalg.norm(b.p_xy - p)) > REPLAN_MOVED_M for b, p in pairs)


WATCH_WALKER_S = 6.0  # after a walk, the leg keeps facing the person this long: they may walk on
WATCH_HYSTERESIS_M = 0.3  # a watched person is let go only this far beyond the watch range


def watch_walker_yaw(ctx: MissionContext) -> float | None:
    """The yaw that keeps the (forward) camera on a person who walks or walked a moment ago, or who is
    within the watch range (separation.watch_range_m), else None (the leg faces along its path). Someone
    walking cannot be guarded against unseen, and someone near can start to walk at any moment."""
    person = ctx.beliefs.wm.person
    where = ctx.person_xy_nearest()
    if person is None or where is None:
        return None
    if walking(ctx):
        ctx.book.person_walked_t = ctx.t
    rates = ctx.platform.rates
    clearance_m = ctx.mission.safety.clearance_m
    near_m = watch_range_m(rates.perception_hz, rates.control_hz, clearance_m, GUARD_MARGIN_M)
    d = ctx.person_distance()
    ctx.book.person_watched = d < near_m + (WATCH_HYSTERESIS_M if ctx.book.person_watched else 0.0)
    return yaw_to(ctx.p, where) if keeps_watch(ctx) else None


GLANCE_EVERY_S = 3.0  # watching a person off the way it flies, the leg looks where it goes this often
GLANCE_MARGIN_RAD = math.radians(10.0)  # a direction this far inside the camera's half-width counts as seen
GLANCE_MIN_M_S = 0.15  # slower than this, the leg is not going anywhere to look at


def glance_ahead_yaw(ctx: MissionContext, watch_yaw: float, v_xy: np.ndarray) -> float:
    """The yaw for a leg that watches a person (`watch_yaw`) while flying at `v_xy`: both in view when they
    fit the camera's width (the yaw between them); else the person, with a look the way it flies every
    GLANCE_EVERY_S, held until that way has been seen. One forward camera watching the person behind flies
    backward blind: a bystander who came in meanwhile stood where it went (seed 92: a collision)."""
    speed = float(np.hypot(*v_xy))
    if speed < GLANCE_MIN_M_S:
        return watch_yaw
    travel = math.atan2(v_xy[1], v_xy[0])
    cam = ctx.platform.camera
    half = math.atan(math.tan(math.radians(cam.fovy_deg) / 2.0) * cam.width / cam.height) - GLANCE_MARGIN_RAD
    if abs(float(wrap_angle(ctx.yaw - travel))) <= half:
        ctx.book.ahead_seen_t = ctx.t
    apart = float(wrap_angle(travel - watch_yaw))
    if abs(apart) <= half:
        return watch_yaw  # the way it flies is in view already
    if abs(apart) <= 2.0 * half:  # turned just enough toward it, both are in view
        return float(wrap_angle(watch_yaw + math.copysign(abs(apart) - half, apart)))
    if ctx.t - ctx.book.ahead_seen_t > GLANCE_EVERY_S:
        return travel
    return watch_yaw


def keeps_watch(ctx: MissionContext) -> bool:
    """Whether a leg keeps the person in view: they are within the watch range or walked a moment ago
    (as `watch_walker_yaw` last found). The runner then also sees them at the full perception rate."""
    return ctx.book.person_watched or ctx.t - ctx.book.person_walked_t <= WATCH_WALKER_S


class LegBehaviour(Behaviour):
    """A state that flies a planned leg: one LegFollower, reset on entry (transit legs and survey moves)."""

    def __init__(self, ctx: MissionContext) -> None:
        super().__init__(ctx)
        self.leg = LegFollower(ctx)

    def enter(self) -> None:
        self.leg.reset()
