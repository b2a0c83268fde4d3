"""Grasp: creep in with IBVS until the policy says close; close; verify by lifting; back off on a miss."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dronevla_cli.control.grasp_geometry import camera_to_gripper
from dronevla_cli.control.ibvs import ibvs_velocity
from dronevla_cli.geometry import transform_points
from dronevla_cli.mission.phases.base import (
    Behaviour,
    grasp_geometry,
    pre_grasp,
    settled,
    target_seen_recently,
)
from dronevla_cli.mission.world_model import box_half_width_m
from dronevla_cli.perception.localize import deproject, robust_box_depth
from dronevla_cli.record import topics as T  # noqa: N812  (the project's name for the topics module)
from dronevla_cli.types import Detection, Frame, GraspAction, GripperCommand, Setpoint

OVERSHOOT_GRASP_POSE_M = 0.04  # crept this far past the grasp pose the map gives: a miss
OVERSHOOT_OBJECT_M = 0.06  # the image puts the object this far behind the grasp point: a miss


def corridor(v: np.ndarray, offset: np.ndarray, forward: np.ndarray,
             lateral_m: float = 0.05, vertical_m: float = 0.04) -> np.ndarray:  # fmt: skip
    """Keep image-based corrections inside a corridor around the planned grasp line.

    IBVS trusts the image; a partly hidden or misdetected target can ask for a dive into the
    table. Outside the corridor, any component that would take the drone further out is dropped.
    """
    v = v.copy()
    side = np.array([-forward[1], forward[0], 0.0])
    e_side = float(np.dot(offset, side))
    if abs(e_side) > lateral_m and np.sign(np.dot(v, side)) == np.sign(e_side):
        v -= side * float(np.dot(v, side))
    if abs(offset[2]) > vertical_m and np.sign(v[2]) == np.sign(offset[2]):
        v[2] = 0.0
    return v


@dataclass
class ServoState:
    v_align: np.ndarray = field(
        default_factory=lambda: np.zeros(3)
    )  # the last IBVS correction, across the line
    along_m: float | None = None  # the target's distance ahead of the grasp point (None: not measured yet)
    done_frame_t: float = -np.inf  # the newest target frame acted on: each view is used once


class GraspServo(Behaviour):
    """Creep in along the approach; IBVS keeps the target on the grasp point's line; close on policy."""

    def enter(self) -> None:
        ctx = self.ctx
        ctx.parts.vehicle.gripper(GripperCommand.OPEN)
        self.s = ServoState()
        old = ctx.beliefs.wm.target_frame
        if old is not None:  # a view the state before acted on (a state is entered after this tick's frame)
            self.s.done_frame_t = old.t

    @property
    def T_cam_gripper(self) -> np.ndarray:  # noqa: N802
        return camera_to_gripper(self.ctx.parts.T_body_cam, self.ctx.platform.gripper.offset_m)

    def target_in_gripper(self, frame: Frame, det: Detection) -> np.ndarray | None:
        """The target's centre in the gripper frame from depth (visible surface + half the box width)."""
        depth = robust_box_depth(frame.depth_m, det.box_xyxy)
        if depth is None:
            return None
        u, v = det.center_px
        p_cam = deproject(u, v, depth, frame.intrinsics)
        p_cam = p_cam + box_half_width_m(frame, det) * p_cam / np.linalg.norm(p_cam)
        return np.asarray(transform_points(np.linalg.inv(self.T_cam_gripper), p_cam), dtype=float)

    def _decide(self, frame: Frame, det: Detection) -> GraspAction:
        """Ask the grasp policy on this frame, and record what it said and why."""
        ctx = self.ctx
        action = ctx.parts.grasp_policy.act(frame, ctx.task.target_query or "", detection=det)
        ctx.log.message(T.GRASP_DECISION, {"frame_t": frame.t, "command": action.command.value,
                                         "confidence": action.confidence, "reason": action.reason,
                                         "box_xyxy": det.box_xyxy, "label": det.label, "score": det.score,
                                         "query": det.query, **action.details})  # fmt: skip
        if action.details.get("veto"):
            ctx.log.event("grasp_veto", vla_command="close", reason=action.reason)
        if action.command == GripperCommand.CLOSE:
            ctx.log.event("grasp_decision", command="close", confidence=round(action.confidence, 3),
                          reason=action.reason, **action.details)  # fmt: skip
        return action

    def _align(self, frame: Frame, det: Detection, forward: np.ndarray) -> None:
        """Measure the target in the gripper frame; IBVS towards where it appears once dead ahead."""
        p_g = self.target_in_gripper(frame, det)
        if p_g is None:
            return
        self.s.along_m = float(p_g[0])
        # s* is where the target appears once it is dead ahead of the grasp point at its
        # current distance: e = s - s* is then zero exactly when only forward motion remains.
        p_star_cam = transform_points(self.T_cam_gripper, np.array([p_g[0], 0.0, 0.0]))
        k = frame.intrinsics
        s_star = (k.fx * p_star_cam[0] / p_star_cam[2] + k.cx, k.fy * p_star_cam[1] / p_star_cam[2] + k.cy)
        depth = robust_box_depth(frame.depth_m, det.box_xyxy)
        if depth is not None:
            v_ibvs, _ = ibvs_velocity([det.center_px], [s_star], [depth], k, frame.T_world_cam, gain=0.8,
                                      max_speed_m_s=0.12, use_yaw=False)  # fmt: skip
            self.s.v_align = v_ibvs - forward * float(np.dot(v_ibvs, forward))

    def tick(self) -> str | None:
        ctx = self.ctx
        if not target_seen_recently(ctx):
            return "target_lost"
        geo = grasp_geometry(ctx)
        if geo is None:
            return "target_lost"
        p_grasp, n, yaw = geo
        forward = -np.array([n[0], n[1], 0.0])
        wm = ctx.beliefs.wm
        det, frame = wm.target_detection, wm.target_frame
        # Act on each new view of the target once, with the frame it was seen in: with a ground station's
        # latency that frame is an earlier one than the camera's latest.
        if frame is not None and det is not None and frame.t > self.s.done_frame_t:
            self.s.done_frame_t = frame.t
            if self._decide(frame, det).command == GripperCommand.CLOSE:
                return "next"
            self._align(frame, det, forward)
        along = self.s.along_m
        if along is None:
            ctx.hold_here(yaw)
            return None
        # Whatever the image says, never creep past the grasp pose the map and the fused estimate give.
        past = float(np.dot(ctx.p - p_grasp, forward))
        if past > OVERSHOOT_GRASP_POSE_M:
            ctx.log.event("grasp_overshoot", past_grasp_pose_m=round(past, 3))
            return "grasp_missed"
        v_fwd = forward * float(np.clip(0.8 * along, -0.05, 0.5 * ctx.mission.speeds.approach_m_s))
        v_align = corridor(self.s.v_align, ctx.p - p_grasp, forward)
        ctx.velocity_cmd = (v_fwd + v_align, 0.0)
        if (
            along < -OVERSHOOT_OBJECT_M
        ):  # went past the object without the policy agreeing: back off and retry
            ctx.log.event("grasp_overshoot", along_m=round(along, 3))
            return "grasp_missed"
        return None


class GraspClose(Behaviour):
    """Close the fingers and hold still while they close."""

    def enter(self) -> None:
        ctx = self.ctx
        ctx.book.grasp_attempts += 1
        ctx.parts.vehicle.gripper(GripperCommand.CLOSE)
        ctx.log.event("gripper", command="close", attempt=ctx.book.grasp_attempts)

    def tick(self) -> str | None:
        ctx = self.ctx
        ctx.hold_here()
        return "next" if ctx.in_state_s >= ctx.platform.gripper.close_time_s + 0.2 else None


@dataclass
class VerifyState:
    ref_px: tuple[float, float] | None  # the target's image centre when the fingers closed
    p0: np.ndarray  # where the lift starts


class GraspVerify(Behaviour):
    """Lift 8 cm: a held object stays put in the image; one left on the table drops away."""

    LIFT_M = 0.08
    HELD_SHIFT_PX = 12.0

    s: VerifyState | None = None

    def enter(self) -> None:
        ctx = self.ctx
        wm = ctx.beliefs.wm
        if ctx.entry.resumed and self.s is not None:
            # After a back-off (someone came up) or a hold: a held object is still where it was in the
            # image when the fingers closed, wherever the drone is now; one left on the table is not. The
            # same reference, from here.
            self.s = VerifyState(self.s.ref_px, ctx.p - np.array([0.0, 0.0, self.LIFT_M]))
            ctx.log.event("grasp_verify", resumed=True)
            return
        det = wm.target_detection
        self.s = VerifyState(None if det is None else det.center_px, ctx.p.copy())
        if wm.target_frame is not None:  # the lifted target is looked for in the gripper, not on the table
            wm.hold_target(wm.target_frame)

    def tick(self) -> str | None:
        ctx = self.ctx
        assert self.s is not None, "entered first"
        ctx.setpoint = Setpoint(self.s.p0 + np.array([0.0, 0.0, self.LIFT_M]), ctx.yaw)
        if ctx.in_state_s < 1.2:
            return None
        det, ref = ctx.beliefs.wm.target_detection, self.s.ref_px
        if ref is None or det is None or not target_seen_recently(ctx, 0.3):
            ctx.log.event("grasp_verify", held=False, reason="target not in view after lifting")
            return "grasp_missed"
        shift = float(np.hypot(det.center_px[0] - ref[0], det.center_px[1] - ref[1]))
        held = shift < self.HELD_SHIFT_PX
        ctx.log.event("grasp_verify", held=held, image_shift_px=round(shift, 1))
        return "next" if held else "grasp_missed"


@dataclass
class BackOffState:
    goal: np.ndarray
    yaw: float


class GraspBackOff(Behaviour):
    """After a miss: open, back off above the pre-grasp pose, then `retry` or `give_up`."""

    s: BackOffState | None = None

    def enter(self) -> None:
        ctx = self.ctx
        if ctx.entry.resumed and self.s is not None:
            return  # after a back-off from a person: the same miss, to the same goal, then retry or give up
        ctx.book.grasp_failures += 1
        wm = ctx.beliefs.wm
        wm.release_target()
        if ctx.book.grasp_attempts > 0:
            wm.expect_target_moved()  # the fingers closed on or near it: it may lie elsewhere now
        # `attempt` counts tries (a try may miss before the fingers ever close); `closes` the closings.
        ctx.log.event("grasp_missed", attempt=ctx.book.grasp_failures, closes=ctx.book.grasp_attempts,
                      retries_left=max(0, ctx.mission.retries.grasp - ctx.book.grasp_failures))  # fmt: skip
        pre = pre_grasp(ctx)
        if pre is not None:
            self.s = BackOffState(pre[0] + np.array([0, 0, 0.1]), pre[1])
        else:
            self.s = BackOffState(ctx.p + np.array([0, 0, 0.2]), ctx.yaw)
        # Last: a refused gripper command (VehicleError) must not leave the state without its goal.
        ctx.parts.vehicle.gripper(GripperCommand.OPEN)

    def tick(self) -> str | None:
        ctx, s = self.ctx, self.s
        assert s is not None, "entered first"
        ctx.setpoint = Setpoint(s.goal, s.yaw)
        if ctx.in_state_s > 1.0 and settled(ctx, s.goal, None, tol_m=0.1):
            if ctx.book.grasp_failures > ctx.mission.retries.grasp:
                ctx.model.reason = f"grasp missed {ctx.book.grasp_failures} times"
                return "give_up"
            return "retry"
        return None
