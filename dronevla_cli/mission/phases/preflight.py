"""On the ground and up: the pre-flight checks (battery, the prompt's object, the gripper), then take-off."""

from __future__ import annotations

import numpy as np

from dronevla_cli.control.graspability import refusal_for_query
from dronevla_cli.mission.phases.base import Behaviour, refuse, settled


class Preflight(Behaviour):
    """Refuse what cannot fly (battery at the reserve, an object the gripper cannot take), else arm."""

    def enter(self) -> None:
        self.gripper_checked = False
        self.ctx.log.event("preflight", battery=self.ctx.telemetry.battery_frac)

    def tick(self) -> str | None:
        ctx = self.ctx
        tel = ctx.telemetry
        reserve = ctx.mission.safety.battery_reserve_frac
        if tel.battery_frac <= reserve + 0.05:
            ctx.log.event("preflight_failed", reason=f"battery {tel.battery_frac:.0%} is at the reserve")
            return "abort"
        if ctx.queue is None and ctx.task.target_query:  # the world's layout names the object: check it now
            why = refusal_for_query(ctx.task.target_query, ctx.world, ctx.platform)
            if why is not None:
                ctx.log.event("refused", target=ctx.task.target_query, reason=why)
                return refuse(ctx, why)
        ctx.beliefs.home_xy = ctx.p[:2].copy()
        check_gripper = getattr(ctx.parts.vehicle, "check_gripper", None)
        if check_gripper is not None and not self.gripper_checked:
            problem = check_gripper()  # on the ground, before arming: a mission that cannot grasp never flies
            if problem:
                ctx.log.event("preflight_failed", reason=problem)
                ctx.model.reason = problem
                return "abort"
            self.gripper_checked = True
        ctx.parts.vehicle.arm()
        return "next"


class Takeoff(Behaviour):
    """Climb to the take-off altitude above home; `next` once settled there."""

    def enter(self) -> None:
        self.ctx.parts.vehicle.takeoff(self.ctx.mission.altitudes.takeoff_m)

    def tick(self) -> str | None:
        ctx = self.ctx
        goal = np.array([ctx.beliefs.home_xy[0], ctx.beliefs.home_xy[1], ctx.mission.altitudes.takeoff_m])
        return "next" if settled(ctx, goal, None, tol_m=0.1) else None
