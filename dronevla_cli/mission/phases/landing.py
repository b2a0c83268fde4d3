"""Home and down: the return leg, the landing, and watching an autopilot that took over."""

from __future__ import annotations

from dronevla_cli.mission.guards import landing_bound_s, takeover_bound_s
from dronevla_cli.mission.phases.base import Behaviour
from dronevla_cli.mission.phases.transit import LegBehaviour
from dronevla_cli.types import GripperCommand, TaskKind

LAND_ASK_AGAIN_S = 1.0  # not in LAND mode this long after asking: the request was lost, ask again


class ReturnTransit(LegBehaviour):
    """The planned leg home."""

    def tick(self) -> str | None:
        return self.leg.tick("to_home", self.ctx.beliefs.home_xy)


class Land(Behaviour):
    """Ask the autopilot to land (again, if the request was lost); `landed` once down and disarmed."""

    def enter(self) -> None:
        ctx = self.ctx
        ctx.entry.timeout_s = landing_bound_s(ctx.mission.timeouts_s.land, float(ctx.telemetry.p_world[2]))
        self.asked_s = 0.0  # in_state_s of the last request
        ctx.parts.vehicle.land()

    def tick(self) -> str | None:
        ctx = self.ctx
        tel = ctx.telemetry
        if not tel.landed and tel.mode != "LAND" and ctx.in_state_s - self.asked_s > LAND_ASK_AGAIN_S:
            self.asked_s = ctx.in_state_s
            ctx.parts.vehicle.land()  # the first request was lost (link down): ask again
        if not (tel.landed and not tel.armed):
            return None
        if ctx.model.outcome is None and not ctx.model.delivered:
            ctx.model.outcome = "aborted"
        set_down = ctx.task.kind == TaskKind.FETCH_TO_PERSON and ctx.mission.handover.on_timeout == "set_down"
        if set_down and tel.gripper_closed:
            ctx.parts.vehicle.gripper(
                GripperCommand.OPEN
            )  # set the kept object down here, far from the person
        return "landed"


class Yielded(Behaviour):
    """The autopilot took over: no more targets, no commands; log it and watch until landed and disarmed."""

    def enter(self) -> None:
        ctx = self.ctx
        tel = ctx.telemetry
        mode = getattr(ctx.parts.vehicle, "takeover_mode", None) or tel.mode
        ctx.entry.timeout_s = takeover_bound_s(float(tel.p_world[2]))
        self.mode = mode
        took_over = f"the autopilot took over ({mode})"
        ctx.model.reason = f"{ctx.model.reason}; {took_over}" if ctx.model.reason else took_over
        ctx.log.event("autopilot_took_over", mode=mode, p_world=tel.p_world.round(2).tolist(),
                      armed=tel.armed, watch_s=round(ctx.entry.timeout_s, 1))  # fmt: skip
        release = getattr(ctx.parts.vehicle, "yield_control", None)
        if release is not None:
            release()

    def tick(self) -> str | None:
        ctx = self.ctx
        tel = ctx.telemetry
        if tel.mode != self.mode:  # e.g. RTL, then its own LAND: logged, never countered
            self.mode = tel.mode
            ctx.log.event("autopilot_mode", mode=tel.mode)
        return "landed" if tel.landed and not tel.armed else None
