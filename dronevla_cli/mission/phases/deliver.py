"""Deliver: lift the object clear of the table, fly it to the person or the place, set it down there."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dronevla_cli.control.pbvs import pbvs_velocity
from dronevla_cli.mission.phases.base import (
    Behaviour,
    after_delivery,
    place_xy,
    pre_grasp,
    pre_handover,
    settled,
)
from dronevla_cli.mission.phases.transit import LegBehaviour
from dronevla_cli.types import GripperCommand, Setpoint, TaskKind

PLACE_HEIGHT_M = 0.35  # the object is let go with the drone this high over the place


@dataclass
class LiftState:
    goal: np.ndarray  # the pre-grasp pose at transit altitude
    yaw: float


class DeliverLift(Behaviour):
    """Back straight out from the table first, then climb: the object never sweeps across the table."""

    def enter(self) -> None:
        ctx = self.ctx
        pre = pre_grasp(ctx)
        goal = pre[0] if pre else ctx.p.copy()
        goal[2] = ctx.mission.altitudes.transit_m
        self.s = LiftState(goal, ctx.yaw)
        ctx.log.event("grasped", label=ctx.beliefs.wm.target_label)

    def tick(self) -> str | None:
        ctx, goal = self.ctx, self.s.goal
        back = np.array([goal[0], goal[1], ctx.p[2]])
        target = back if np.linalg.norm(ctx.p[:2] - goal[:2]) > 0.05 else goal
        ctx.velocity_cmd = pbvs_velocity(ctx.p, ctx.yaw, target, self.s.yaw, max_speed_m_s=0.3)
        return "next" if settled(ctx, goal, None, tol_m=0.08) else None


class DeliverTransit(LegBehaviour):
    """The planned leg to the place, or to the point in front of the person (which moves with them)."""

    def tick(self) -> str | None:
        ctx = self.ctx
        if ctx.task.kind == TaskKind.FETCH_TO_PLACE:
            return self.leg.tick("object_to_place", place_xy(ctx))
        ph = pre_handover(ctx)
        if ph is None:
            return "abort"
        return self.leg.tick("object_to_person", ph[0][:2], final_yaw=ph[1])


@dataclass
class PlaceState:
    p_low: np.ndarray  # where the object is let go
    yaw: float
    released_t: float | None = None  # when the gripper opened


class DeliverPlace(Behaviour):
    """Descend over the place, open, climb back to transit altitude; then the delivery is done."""

    def enter(self) -> None:
        ctx = self.ctx
        self.s = PlaceState(np.array([ctx.p[0], ctx.p[1], PLACE_HEIGHT_M]), ctx.yaw)

    def tick(self) -> str | None:
        ctx, s = self.ctx, self.s
        if s.released_t is None:
            ctx.setpoint = Setpoint(s.p_low, s.yaw)
            if settled(ctx, s.p_low, None, tol_m=0.05):
                ctx.parts.vehicle.gripper(GripperCommand.OPEN)
                s.released_t = ctx.t
                ctx.log.event("released", where=ctx.task.place, p_world=ctx.p.round(3).tolist())
            return None
        climb = np.array([ctx.p[0], ctx.p[1], ctx.mission.altitudes.transit_m])
        ctx.setpoint = Setpoint(climb, s.yaw)
        if ctx.t - s.released_t > 0.8 and settled(ctx, climb, None, tol_m=0.1):
            ctx.model.delivered = True
            ctx.model.outcome = ctx.model.outcome or "delivered"
            return after_delivery(ctx)
        return None
