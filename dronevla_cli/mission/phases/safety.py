"""Safety recoveries: back off from a person too close, hold on a degraded link, the link-loss failsafe."""

from __future__ import annotations

import math

import numpy as np

from dronevla_cli.geometry import wrap_angle
from dronevla_cli.mission.guards import GUARD_MARGIN_M
from dronevla_cli.mission.phases.base import Behaviour
from dronevla_cli.mission.phases.transit import watch_walker_yaw
from dronevla_cli.mission.separation import back_off_velocity
from dronevla_cli.mission.separation import for_context as separation_for

FACE_GAIN_1_S = 2.0  # yaw rate per radian off the person's bearing
FACE_MAX_RAD_S = 1.5
FLEE_CLOSING_M = 0.2  # the person's estimate came this much nearer: they walk at the drone
MAX_BACK_OFFS = 4  # person-too-close back-offs in one mission before it gives up and returns
RESUME_SPEED_M_S = 0.2  # a back-off hands back to the interrupted state only below this speed


class BackOff(Behaviour):
    """Move straight away from the person until the clearance plus margin is restored.

    Low down (at the table), climb while backing off: straight away from the person can run along
    the table top. A person who keeps standing where the mission must fly (next to the object, say)
    ends it after MAX_BACK_OFFS back-offs rather than in an endless approach / back-off loop."""

    person0: np.ndarray | None = None  # where the person was when the back-off began
    fleeing: bool = False  # the person came on after it began: outrun them at top speed

    def enter(self) -> None:
        ctx = self.ctx
        where = ctx.person_xy_nearest()
        self.person0, self.fleeing = (None if where is None else where.copy()), False
        ctx.book.back_off_count += 1
        ctx.log.event("back_off", distance_m=round(ctx.person_distance(), 3), resume=ctx.model.resume_state,
                      count=ctx.book.back_off_count)  # fmt: skip

    def tick(self) -> str | None:
        ctx = self.ctx
        where = ctx.person_xy_nearest()
        if where is None:
            return "clear"
        dist = float(np.linalg.norm(ctx.p[:2] - where))
        want = ctx.mission.safety.clearance_m + ctx.mission.safety.plan_margin_m + 0.1
        sep = separation_for(ctx, GUARD_MARGIN_M)
        want = want if sep is None else max(want, sep.s_m + 0.1)  # never resume while the guard would fire
        if dist >= want:
            # Come to a hover before the interrupted leg resumes: it plans from a standstill, and a drone
            # still fleeing at top speed would overshoot that plan's start by a third of a metre.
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
        # A person whose own position came FLEE_CLOSING_M nearer the drone since the back-off began walks at
        # it, whatever the track's speed says yet (it lags a walk that just began).
        if self.person0 is not None and not self.fleeing:
            u = (ctx.p[:2] - where) / max(dist, 1e-6)
            self.fleeing = float(np.dot(where - self.person0, u)) >= FLEE_CLOSING_M
        v_xy = back_off_velocity(ctx, where, self.fleeing)  # faster than the person closes, the safest way
        climb = 0.3 if ctx.p[2] < ctx.mission.altitudes.transit_m - 0.1 else 0.0
        # Keep the (forward) camera on a person seen walking while backing away: an unseen walker cannot be
        # guarded against (one who stands stays where the drone last saw them).
        yaw_rate = 0.0
        if watch_walker_yaw(ctx) is not None or self.fleeing:
            bearing = math.atan2(where[1] - ctx.p[1], where[0] - ctx.p[0])
            yaw_rate = float(np.clip(FACE_GAIN_1_S * wrap_angle(bearing - ctx.yaw), -FACE_MAX_RAD_S,
                                     FACE_MAX_RAD_S))  # fmt: skip
        ctx.velocity_cmd = (np.array([v_xy[0], v_xy[1], climb]), yaw_rate)
        return None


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
