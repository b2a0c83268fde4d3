"""Approach: fly the leg to the pre-grasp pose, align on it with PBVS; reacquire a target lost on the way."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dronevla_cli.control.pbvs import pbvs_velocity
from dronevla_cli.geometry import wrap_angle
from dronevla_cli.mission.guards import GUARD_MARGIN_M
from dronevla_cli.mission.phases.base import (
    Behaviour,
    grasp_geometry,
    pre_grasp,
    settled,
    target_seen_recently,
    yaw_to,
)
from dronevla_cli.mission.phases.transit import LegBehaviour
from dronevla_cli.mission.separation import governed_rest_m, person_at_goal_m
from dronevla_cli.types import Setpoint

if TYPE_CHECKING:
    from dronevla_cli.mission.context import MissionContext

REACQUIRE_SWEEP_RAD = 0.4  # scan this far either side of the last known bearing
PERSON_AT_GOAL_WAIT_S = 10.0  # how long the alignment waits, in all, for a person to step off its goal


class ApproachTransit(LegBehaviour):
    """The planned leg from where the drone is to the pre-grasp pose."""

    def tick(self) -> str | None:
        pre = pre_grasp(self.ctx)
        if pre is None:
            return "abort"
        return self.leg.tick("home_to_object", pre[0][:2], final_yaw=pre[1])


class ApproachAlign(Behaviour):
    """PBVS to the pre-grasp pose, refining the target's position from every fresh view."""

    def tick(self) -> str | None:
        ctx = self.ctx
        if not target_seen_recently(ctx) and ctx.in_state_s > ctx.mission.safety.detection_stale_s:
            return "target_lost"
        pre = pre_grasp(ctx)
        if pre is None:
            return "target_lost"
        p_goal, yaw_goal = pre
        blocked = person_blocks_grasp(ctx, p_goal)
        if blocked is not None:
            return "abort" if blocked == "abort" else None
        ctx.velocity_cmd = pbvs_velocity(ctx.p, ctx.yaw, p_goal, yaw_goal, gain=1.2,
                                         max_speed_m_s=ctx.mission.speeds.approach_m_s)  # fmt: skip
        if settled(ctx, p_goal, yaw_goal) and target_seen_recently(ctx, 0.5):
            return "next"
        return None


def person_blocks_grasp(ctx: MissionContext, p_pre: np.ndarray) -> str | None:
    """While a person stands by the pre-grasp or the grasp pose (inside S with both still: the governed
    command could only stop short of it), hold where the drone is, not slide about beside the table's
    objects, and wait; "abort" once PERSON_AT_GOAL_WAIT_S of waiting in all this mission, else None (no wait:
    the caller flies on; waiting: the hold is set)."""
    geo = grasp_geometry(ctx)
    points = [p_pre] if geo is None else [p_pre, geo[0]]
    near = [d for p in points if (d := person_at_goal_m(ctx, p[:2], GUARD_MARGIN_M)) is not None]
    if not near:
        return None
    d = min(near)
    if ctx.book.person_at_goal_s == 0.0:
        ctx.log.event("waiting_for_person", distance_m=round(d, 3), wait_s=PERSON_AT_GOAL_WAIT_S)
    ctx.book.person_at_goal_s += 1.0 / ctx.platform.rates.control_hz
    ctx.velocity_cmd = None
    ctx.hold_here()
    if ctx.book.person_at_goal_s < PERSON_AT_GOAL_WAIT_S:
        return "wait"
    ctx.model.reason = ctx.model.reason or (
        f"a person stood {d:.2f} m from where the drone must be to grasp, inside the "
        f"{governed_rest_m(ctx, GUARD_MARGIN_M):.2f} m it keeps from a person "
        f"(waited {PERSON_AT_GOAL_WAIT_S:g} s)")
    return "abort"


@dataclass
class ReacquireState:
    p: np.ndarray  # where it hovers: the pre-grasp pose, clear of the table and its objects
    yaw_center: float  # the last known bearing to the target
    hits: int = 0  # frames that saw the target again
    last_seen_t: float = -math.inf  # the newest view of the target counted (its frame's time)


class Reacquire(Behaviour):
    """Hover and scan around the last known bearing; bounded by count and time, then resurvey or abort."""

    s: ReacquireState | None = None

    def enter(self) -> None:
        ctx = self.ctx
        if ctx.entry.resumed and self.s is not None:
            ctx.log.event("reacquire", attempt=ctx.book.reacquire_count, resumed=True)
            return  # after a back-off (a person walked up): the same attempt, from the same hover point
        ctx.book.reacquire_count += 1
        ctx.log.event("reacquire", attempt=ctx.book.reacquire_count)
        # Back out to the pre-grasp pose (clear of the table and its objects) and scan from there.
        pre = pre_grasp(ctx)
        p = pre[0] if pre is not None else ctx.p.copy()
        p_obj = ctx.beliefs.wm.target_position()
        self.s = ReacquireState(p, yaw_to(p, p_obj) if p_obj is not None else ctx.yaw,
                                last_seen_t=ctx.beliefs.wm.target_last_seen_t)  # fmt: skip

    def tick(self) -> str | None:
        ctx, s = self.ctx, self.s
        assert s is not None, "entered first"
        blocked = person_blocks_grasp(ctx, s.p)
        if blocked is not None:
            return "abort" if blocked == "abort" else None
        yaw = s.yaw_center + REACQUIRE_SWEEP_RAD * math.sin(0.8 * ctx.in_state_s)
        ctx.setpoint = Setpoint(s.p, float(wrap_angle(yaw)))
        # A view counts once, however late it arrives: a detector's answer is for a frame taken its
        # latency ago (0.06 s under `paper`), so "seen within the last tick" would never hold.
        if ctx.beliefs.wm.target_last_seen_t > s.last_seen_t:
            s.last_seen_t = ctx.beliefs.wm.target_last_seen_t
            s.hits += 1
            if s.hits >= 2:
                return "reacquired"
        if ctx.in_state_s <= ctx.mission.timeouts_s.reacquire:
            return None
        if ctx.book.reacquire_count <= ctx.mission.retries.reacquire:
            ctx.log.event("reacquire_timeout", attempt=ctx.book.reacquire_count)
            self.enter()
            ctx.entry.t0 = ctx.t
            return None
        if ctx.book.resurvey_count < ctx.mission.retries.resurvey:
            ctx.book.resurvey_count += 1
            ctx.book.reacquire_count = 0
            ctx.beliefs.wm.target_hits.clear()
            return "resurvey"
        ctx.model.reason = "lost the target and could not find it again"
        return "abort"
