"""Handover: align on the person's handover pose, present the object, release it to their hand, retreat."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dronevla_cli.control.pbvs import pbvs_velocity
from dronevla_cli.mission import separation
from dronevla_cli.mission.context import MissionContext, Release
from dronevla_cli.mission.guards import GUARD_MARGIN_M
from dronevla_cli.mission.phases.base import (
    Behaviour,
    after_delivery,
    handover_target,
    held_object_world,
    pre_handover,
    settled,
)
from dronevla_cli.mission.phases.handover_search import PersonSearch
from dronevla_cli.perception.human import torso_center
from dronevla_cli.types import GripperCommand, Setpoint

HANDOVER_REPLAN_MOVED_M = 0.2  # the pre-handover point moved this far since the last replan: plan again
HANDOVER_TRIES = 2  # presentations before "no hand" ends the handover
RETRY_LOOK_S = 1.5  # before another try, the retreat looks at the person this long from the pre-handover pose
PRESENT_REAIM_M = 0.15  # presenting, the pose follows the person only once they stand this far from before
HAND_KEYPOINTS = tuple(
    f"{side}_{part}" for side in ("left", "right") for part in ("wrist", "index", "pinky", "thumb")
)


class TorsoYaw:
    """Small yaw offset that puts the torso centre on the image's centre column (bounded); per state."""

    def __init__(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        self.correction_rad = 0.0

    def reset(self) -> None:
        self.correction_rad = 0.0

    def __call__(self) -> float:
        ctx = self.ctx
        person = ctx.beliefs.wm.person
        if ctx.frame is None or person is None or person.pose is None or person.pose.t != ctx.frame.t:
            return self.correction_rad
        centre = torso_center(person.pose)
        if centre is None or not np.all(np.isfinite(centre[1])):
            return self.correction_rad
        err_px = centre[1][0] - ctx.frame.intrinsics.cx
        self.correction_rad = float(np.clip(-0.5 * math.atan2(err_px, ctx.frame.intrinsics.fx), -0.1, 0.1))
        return self.correction_rad


class HandoverAlign(Behaviour):
    """PBVS to the paper's handover pose; IBVS on the torso keeps the person centred in yaw.

    If the person has moved since the delivery leg was planned (the approach no longer starts
    from in front of them), plan the leg again rather than cut across to them. Only towards a person
    seen within PERSON_FRESH_S: else it holds where it is and looks for them (`PersonSearch`), and a
    whole turn without a view of them ends the handover."""

    def __init__(self, ctx: MissionContext) -> None:
        super().__init__(ctx)
        self.torso_yaw = TorsoYaw(ctx)
        self.search = PersonSearch(ctx)

    def enter(self) -> None:
        self.torso_yaw.reset()
        self.search.reset()
        pre = pre_handover(self.ctx)
        self.entry_pre_xy = None if pre is None else pre[0][:2].copy()  # the point the leg ended at

    def tick(self) -> str | None:
        ctx = self.ctx
        seen = self.search.tick()
        if seen == "searching":
            return None
        if seen == "lost":
            return self._lost()
        if seen == "found" or ctx.in_state_s < 0.5:
            moved = self._replan_for_moved_person(after_search=seen == "found")
            if moved is not None:
                return moved
        target = handover_target(ctx)
        if target is None:
            person = ctx.beliefs.wm.person
            if person is not None and person.facing_yaw is not None:
                ctx.model.reason = ctx.model.reason or (
                    "no room to hand over: a wall or the table in front of the person and 60 degrees round")
            return "abort"
        p_goal, yaw_goal = target
        yaw_cmd = yaw_goal + self.torso_yaw()
        ctx.velocity_cmd = pbvs_velocity(ctx.p, ctx.yaw, p_goal, yaw_cmd, gain=1.0,
                                         max_speed_m_s=ctx.mission.speeds.approach_m_s)  # fmt: skip
        return "next" if settled(ctx, p_goal, yaw_goal, tol_m=0.06) else None

    def _replan_for_moved_person(self, after_search: bool) -> str | None:
        """The event "person_moved" when the drone is not at the pre-handover point in front of the person as
        they now stand, unless the leg was planned for this same point already (see below), or they are
        walking at the drone: the handover's guard acts on that, at S over its floor, and a leg flown again
        holds them to the full clearance from a spot they are already inside of (seed 7767: a walk at the
        handover began 0.46 s before the replan; the leg's guard fired at once, and the back-off began 1.08 m
        from them, coming on: 0.992 m)."""
        ctx = self.ctx
        pre = pre_handover(ctx)
        if pre is None or np.linalg.norm(ctx.p[:2] - pre[0][:2]) <= 0.4:
            return None
        person = ctx.beliefs.wm.person
        if person is not None and separation.comes_on(ctx, person):
            return None
        if after_search and not self._moved_while_searched(pre[0][:2]):
            return None
        last = ctx.book.handover_replan_xy
        # Planned again for this same point already: the leg cannot end nearer (a goal the planner moved
        # to a free cell). Align from here rather than plan the same leg forever.
        if last is not None and np.linalg.norm(pre[0][:2] - last) <= HANDOVER_REPLAN_MOVED_M:
            return None
        ctx.book.handover_replan_xy = pre[0][:2].copy()
        ctx.log.event("replan", leg="object_to_person", reason="the person moved")
        return "person_moved"

    def _moved_while_searched(self, pre_xy: np.ndarray) -> bool:
        """Found again after a search: whether to plan the leg again. The align had carried the drone in
        from the pre-handover point, so being away from it says nothing: only a point that moved
        (HANDOVER_REPLAN_MOVED_M: they walked or turned unseen) does, and only outside the clearance the
        leg holds the person to; inside it, the leg would begin in breach, and the align goes on from here
        under the handover's own floor (seed 7976: found where they had stood, 0.905 m off; "the person
        moved" sent the drone back to the leg, inside its 1.0 m: two violations)."""
        ctx, start = self.ctx, self.entry_pre_xy
        if start is not None and np.linalg.norm(pre_xy - start) <= HANDOVER_REPLAN_MOVED_M:
            return False
        d = ctx.person_distance(person=ctx.beliefs.wm.person)
        return d >= ctx.mission.safety.clearance_m + GUARD_MARGIN_M

    def _lost(self) -> str:
        """No view of the person who asks, and none in a whole turn: hand over to no one (their old spot
        may be empty, and the drone must not fly at where they might stand unseen); take the object home."""
        ctx = self.ctx
        unseen = self.search.unseen_s
        ctx.model.reason = ctx.model.reason or (
            f"lost sight of the person: not seen for {unseen:.0f} s, nor in a turn on the spot")
        ctx.log.event("person_lost", unseen_s=round(unseen, 2))
        return "abort"


class HandoverPresent(Behaviour):
    """Hold the handover pose; release when the person's hand reaches the object.

    The hand is its wrist or finger keypoints (MediaPipe's index, pinky, thumb): a hand closing on
    the object often hides the wrist behind it while the fingers around it stay in view."""

    def __init__(self, ctx: MissionContext) -> None:
        super().__init__(ctx)
        self.torso_yaw = TorsoYaw(ctx)
        self.target: tuple[np.ndarray, float] | None = None
        self.anchor_xy: np.ndarray | None = None  # where the person stood when the target was set

    def enter(self) -> None:
        self.torso_yaw.reset()
        self.target, self.anchor_xy = None, None
        self.ctx.log.event("presenting", p_world=self.ctx.p.round(3).tolist())

    def _held_target(self) -> tuple[np.ndarray, float] | None:
        """The handover pose, held while the person stands within PRESENT_REAIM_M of where they stood
        when it was set: the torso's estimate shifts a few centimetres with what the camera sees of it from
        where the drone is, and chasing it moved the drone, which moved the estimate, in a 1.2 s cycle
        of 0.12 m in which the drone was never still enough for a hand to come (seed 4 with
        person_walks_at_drone)."""
        person = self.ctx.beliefs.wm.person
        if person is None:
            return None
        if self.target is None or self.anchor_xy is None or (
            float(np.linalg.norm(person.p_xy - self.anchor_xy)) > PRESENT_REAIM_M
        ):
            self.target = handover_target(self.ctx)
            self.anchor_xy = person.p_xy.copy()
        return self.target

    def _hand_at_object(self) -> bool:
        ctx = self.ctx
        person = ctx.beliefs.wm.person
        if person is None or person.pose is None or ctx.t - person.pose.t >= 0.5:
            return False
        p_obj = held_object_world(ctx)
        for keypoint in HAND_KEYPOINTS:
            if person.pose.visible(keypoint):
                d = float(np.linalg.norm(person.pose.world(keypoint) - p_obj))
                if d <= ctx.mission.handover.release_reach_m + 0.05:
                    ctx.log.event("hand_at_object", keypoint=keypoint, distance_m=round(d, 3))
                    return True
        return False

    def tick(self) -> str | None:
        ctx = self.ctx
        target = self._held_target()
        if target is None:
            return "abort"
        ctx.setpoint = Setpoint(target[0], target[1] + self.torso_yaw())
        if self._hand_at_object():
            return "next"
        if ctx.in_state_s > ctx.mission.timeouts_s.handover_release:
            return self._no_hand()
        return None

    def _no_hand(self) -> str:
        """No hand took the object in time: back away and try once more (HANDOVER_TRIES), else give up. At
        the handover pose the torso is too near for the camera to show it square on, so a facing read wrong
        from further out stays wrong: the drone presents at the person's side, where no hand comes (seed 7976:
        92 degrees off). From the pre-handover pose the views see them whole, and the facing follows."""
        ctx = self.ctx
        ctx.book.handovers_presented += 1
        if ctx.book.handovers_presented >= HANDOVER_TRIES:
            return "no_hand"
        ctx.log.event("hand_not_taken", tries_left=HANDOVER_TRIES - ctx.book.handovers_presented)
        return "hand_not_taken"


class HandoverRelease(Behaviour):
    """Open the gripper and hold still a moment: the object is the person's."""

    def enter(self) -> None:
        ctx = self.ctx
        ctx.parts.vehicle.gripper(GripperCommand.OPEN)
        ctx.beliefs.released_at = Release(ctx.t, ctx.p.copy(), ctx.yaw)
        ctx.log.event("released", where="person", p_world=ctx.p.copy(), yaw=ctx.yaw)

    def tick(self) -> str | None:
        ctx = self.ctx
        ctx.hold_here()
        if ctx.in_state_s > 0.8:
            ctx.model.delivered = True
            ctx.model.outcome = ctx.model.outcome or "delivered"
            return "next"
        return None


@dataclass
class RetreatState:
    goal: np.ndarray
    yaw: float


class HandoverRetreat(Behaviour):
    """Back away to the pre-handover pose (with the object, when no hand came)."""

    def enter(self) -> None:
        ctx = self.ctx
        pre = pre_handover(ctx)
        self.s = RetreatState(pre[0], pre[1]) if pre else RetreatState(ctx.p + np.array([0, 0, 0.2]), ctx.yaw)

    def tick(self) -> str | None:
        return after_delivery(self.ctx) if self._back_at_pre_handover() else None

    def _back_at_pre_handover(self) -> bool:
        ctx = self.ctx
        ctx.velocity_cmd = pbvs_velocity(ctx.p, ctx.yaw, self.s.goal, self.s.yaw, max_speed_m_s=0.3)
        return settled(ctx, self.s.goal, None, tol_m=0.1)


class HandoverStepBack(HandoverRetreat):
    """No hand took the object and a try is left: back away with it to the pre-handover pose, look at the
    person from there for RETRY_LOOK_S (whole views: their facing follows), then align again."""

    def enter(self) -> None:
        super().enter()
        self.settled_t: float | None = None
        self.ctx.beliefs.wm.doubt_facing()

    def tick(self) -> str | None:
        ctx = self.ctx
        if not self._back_at_pre_handover():
            return None
        self.settled_t = ctx.t if self.settled_t is None else self.settled_t
        return "hand_over_again" if ctx.t - self.settled_t >= RETRY_LOOK_S else None
