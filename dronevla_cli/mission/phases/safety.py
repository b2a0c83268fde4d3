"""Safety recoveries: back off from a person too close, hold on a degraded link, the link-loss failsafe."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dronevla_cli.geometry import wrap_angle
from dronevla_cli.mission.guards import GUARD_MARGIN_M
from dronevla_cli.mission.phases.base import Behaviour
from dronevla_cli.mission.phases.transit import watch_walker_yaw
from dronevla_cli.mission.separation import back_off_velocity, fingers_among_objects, unseen_walk, walking
from dronevla_cli.mission.separation import for_context as separation_for

if TYPE_CHECKING:
    from dronevla_cli.mission.context import MissionContext
    from dronevla_cli.mission.world_model import PersonEstimate

FACE_GAIN_1_S = 2.0  # yaw rate per radian off the person's bearing
FACE_MAX_RAD_S = 1.5
FLEE_CLOSING_M = 0.2  # the person's estimate came this much nearer: they walk at the drone
MAX_BACK_OFFS = 4  # person-too-close back-offs in one mission before it gives up and returns
RESUME_SPEED_M_S = 0.2  # a back-off hands back to the interrupted state only below this speed


class BackOff(Behaviour):
    """Move straight away from the person until the clearance plus margin is restored, from everyone.

    Judged against every person tracked, each at their own S: the one the guard fired for may not be the
    nearest (seed 7372: it fired for a walker at S 3.0 m, the back-off judged itself clear against a
    bystander 1.6 m off, and 128 guard / back-off pairs later the walker met the rotor). It flees the
    person it is furthest inside the distance of. Low down (at the table), climb while backing off:
    straight away from the person can run along the table top. A person who keeps standing where the
    mission must fly (next to the object, say) ends it after MAX_BACK_OFFS back-offs rather than in an
    endless approach / back-off loop."""

    def __init__(self, ctx: MissionContext) -> None:
        super().__init__(ctx)
        self.start_xy: dict[int, np.ndarray] = {}  # where each person was when the back-off began (by id)
        self.fleeing = False  # a person came on after it began: outrun them at top speed

    def enter(self) -> None:
        ctx = self.ctx
        self.start_xy, self.fleeing = {}, False
        for person in ctx.beliefs.wm.people:
            where = ctx.person_xy_nearest(person=person)
            if where is not None:
                self.start_xy[id(person)] = where.copy()
        ctx.book.back_off_count += 1
        pressing = most_pressing(ctx)
        distance_m = ctx.person_distance() if pressing is None else pressing.distance_m
        ctx.log.event("back_off", distance_m=round(distance_m, 3), resume=ctx.model.resume_state,
                      count=ctx.book.back_off_count)  # fmt: skip

    def tick(self) -> str | None:
        ctx = self.ctx
        pressing = most_pressing(ctx)
        if pressing is None:
            return "clear"
        if pressing.distance_m >= pressing.want_m:
            return self._resume()
        person, where, dist = pressing.person, pressing.where, pressing.distance_m
        # A person whose own position came FLEE_CLOSING_M nearer the drone since the back-off began walks at
        # it, whatever the track's speed says yet (it lags a walk that just began).
        start = self.start_xy.setdefault(id(person), where.copy())
        if not self.fleeing:
            u = (ctx.p[:2] - where) / max(dist, 1e-6)
            self.fleeing = float(np.dot(where - start, u)) >= FLEE_CLOSING_M
        v_xy = back_off_velocity(ctx, where, self.fleeing, person)  # faster than they close, the safest way
        climb = 0.3 if ctx.p[2] < ctx.mission.altitudes.transit_m - 0.1 else 0.0
        # Keep the (forward) camera on a person seen walking while backing away: an unseen walker cannot be
        # guarded against (one who stands stays where the drone last saw them). Not while the fingers are
        # among the table's objects and nobody walks: turning swings them sideways (seed 7099: a 0.5 rad turn
        # in the climb knocked the scissors beside the cup).
        yaw_rate = 0.0
        # A walker out of view is looked for where their walk may have led (`where` lies on it): a view ends
        # the prediction.
        walks = self.fleeing or walking(ctx, person)
        look = watch_walker_yaw(ctx) is not None or unseen_walk(person, ctx.t) is not None
        if walks or (look and not fingers_among_objects(ctx)):
            bearing = math.atan2(where[1] - ctx.p[1], where[0] - ctx.p[0])
            yaw_rate = float(np.clip(FACE_GAIN_1_S * wrap_angle(bearing - ctx.yaw), -FACE_MAX_RAD_S,
                                     FACE_MAX_RAD_S))  # fmt: skip
        ctx.velocity_cmd = (np.array([v_xy[0], v_xy[1], climb]), yaw_rate)
        return None

    def _resume(self) -> str | None:
        """Clear of everyone: hover, then hand back to the interrupted leg (or give up after too many)."""
        ctx = self.ctx
        # Come to a hover before the interrupted leg resumes: it plans from a standstill, and a drone still
        # fleeing at top speed would overshoot that plan's start by a third of a metre.
        if float(np.linalg.norm(np.asarray(ctx.telemetry.v_world, dtype=float)[:2])) > RESUME_SPEED_M_S:
            ctx.velocity_cmd = (np.zeros(3), 0.0)
            return None
        ctx.entry.hold = None
        if ctx.book.back_off_count > MAX_BACK_OFFS and ctx.model.resume_state != "return_transit":
            ctx.model.reason = ctx.model.reason or (
                f"the person stayed within the clearance of where the drone must fly "
                f"({MAX_BACK_OFFS} back-offs)"
            )
            return "abort"
        return "clear"


@dataclass(frozen=True)
class Pressing:
    """The person a back-off flees: where they are to keep clear of, how far, and how far it wants to be."""

    person: PersonEstimate
    where: np.ndarray
    distance_m: float
    want_m: float


def most_pressing(ctx: MissionContext) -> Pressing | None:
    """Of everyone tracked, the person the drone is furthest inside the wanted distance of (the least room
    when all are clear): the clearance plus the planner's margin, or their own S, whichever is more, plus
    0.1 m so that the guard would not fire again at once. None while no one is known."""
    safety = ctx.mission.safety
    best: Pressing | None = None
    for person in ctx.beliefs.wm.people:
        where = ctx.person_xy_nearest(person=person)
        if where is None:
            continue
        sep = separation_for(ctx, GUARD_MARGIN_M, person=person)
        want_m = safety.clearance_m + safety.plan_margin_m + 0.1
        if sep is not None:
            want_m = max(want_m, sep.s_m + 0.1)  # never resume while the guard would fire
        here = Pressing(person, where, float(np.linalg.norm(ctx.p[:2] - where)), want_m)
        if best is None or here.distance_m - here.want_m < best.distance_m - best.want_m:
            best = here
    return best


class Hold(Behaviour):
    """Link degraded: hold position (the autopilot too) until it is back."""

    def enter(self) -> None:
        self.ctx.parts.vehicle.hold()
        self.ctx.log.event("hold", reason="link degraded")

    def tick(self) -> str | None:
        ctx = self.ctx
        ctx.hold_here()
        return "link_restored" if ctx.telemetry.link_age_s < ctx.mission.safety.link_degraded_s else None


class Failsafe(Behaviour):
    """Link lost: hold while the autopilot's own failsafe acts; when the link is back, return or land."""

    def enter(self) -> None:
        ctx = self.ctx
        ctx.log.event("failsafe", action=ctx.mission.safety.failsafe,
                      link_age_s=round(ctx.telemetry.link_age_s, 2))  # fmt: skip
        ctx.model.reason = ctx.model.reason or "link lost"

    def tick(self) -> str | None:
        ctx = self.ctx
        ctx.hold_here()
        if ctx.telemetry.link_age_s < ctx.mission.safety.link_degraded_s:
            # The autopilot's own failsafe may have brought it home and down while the link was gone:
            # then there is nothing to fly back, only the landing to confirm.
            return "land_now" if ctx.telemetry.landed else "next"
        return None
