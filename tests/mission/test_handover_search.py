"""The handover needs a fresh view of the person who asks: unseen, the drone holds, looks for them, and
hands over only once it sees them (seed 7317 of `person_moves`: the cup presented to the spot they had left
while the camera looked away, and the return leg flown past them, unseen, at 0.995 m)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dronevla_cli.geometry import wrap_angle
from dronevla_cli.mission.context import MissionContext
from dronevla_cli.mission.phases.handover import HandoverAlign
from dronevla_cli.mission.phases.handover_search import LOOK_DWELL_S, SETTLE_S, SWEEP_RATE_RAD_S
from dronevla_cli.mission.world_model import WorldModel
from tests.contexts import bare_context
from tests.contexts import standing_pose as _pose

DT_S = 0.02  # the control tick
FRAME_EVERY = 4  # a perceived frame every 4 ticks (12.5 Hz under `full` perception)
HALF_FOV_RAD = math.radians(30)  # the camera's half width (fx 277 px over 160 px)
YAW_RATE_MAX = 1.0  # rad/s the simulated vehicle turns at, at most

# Seed 7317 at the start of handover_align: the drone at the pre-handover point facing the track, the track
# last fed 10.6 s before, and the person standing 1.7 m aside from it, 71 degrees right of the camera.
DRONE = np.array([1.33, -1.08, 1.3])
TRACK_XY = np.array([1.14, -2.50])
MOVED_XY = np.array([-0.18, -1.40])
MOVED_FACING = math.pi / 2  # and facing north: the pre-handover point in front of them is 1.9 m off


def _ctx(specs, events) -> MissionContext:
    yaw = math.atan2(*(TRACK_XY - DRONE[:2])[::-1])
    ctx = bare_context(specs, DRONE, events, yaw_rad=yaw, gripper_closed=True)
    wm = ctx.beliefs.wm = WorldModel(pose_hidden_joints_placed=False)
    facing = math.atan2(*(DRONE[:2] - TRACK_XY)[::-1])  # they faced the drone's way when last seen
    for k in range(10):
        wm.add_person([_pose(-11.0 + 0.08 * k, TRACK_XY, facing)])
    return ctx


def _fly(ctx: MissionContext, align: HandoverAlign, until_s: float, person_xy=None):
    """Tick `align` until an event or `until_s`, the vehicle turning to the setpoint's yaw (it holds its
    place: the test checks the setpoint's position), the camera seeing `person_xy` while it lies in the
    image. Returns (event, t, the setpoints' farthest position from the start)."""
    drift = 0.0
    for k in range(int(until_s / DT_S)):
        ctx.t = k * DT_S
        ctx.setpoint, ctx.velocity_cmd = None, None
        bearing = None if person_xy is None else math.atan2(*(person_xy - ctx.p[:2])[::-1])
        if bearing is not None and k % FRAME_EVERY == 0 and abs(wrap_angle(bearing - ctx.yaw)) < HALF_FOV_RAD:
            ctx.beliefs.wm.add_person([_pose(ctx.t, person_xy, MOVED_FACING)], p_camera_xy=ctx.p[:2])
        event = align.tick()
        if event is not None:
            return event, ctx.t, drift
        assert ctx.velocity_cmd is None and ctx.setpoint is not None  # it holds, never flies at the old spot
        drift = max(drift, float(np.linalg.norm(ctx.setpoint.p_world - DRONE)))
        step = YAW_RATE_MAX * DT_S
        turn = float(np.clip(wrap_angle(ctx.setpoint.yaw_rad - ctx.yaw), -step, step))
        ctx.tel = dataclasses.replace(ctx.tel, t=ctx.t, yaw_rad=float(wrap_angle(ctx.yaw + turn)))  # type: ignore[arg-type]
    return None, ctx.t, drift


def test_a_person_unseen_since_the_leg_is_looked_for_and_the_leg_planned_again_to_where_they_are(specs):
    events: list = []
    ctx = _ctx(specs, events)
    align = HandoverAlign(ctx)
    align.enter()
    event, t, drift = _fly(ctx, align, 20.0, person_xy=MOVED_XY)
    assert event == "person_moved" and drift == 0.0
    # A look at the track (1 s), then anticlockwise round to the person's side: 4.53 rad to where they enter
    # the image at 0.5 rad/s, 9.1 s (seed 7317 in the sim found them after 10.08 s); then it holds, facing
    # them, while their track settles (1 s).
    assert t == pytest.approx(LOOK_DWELL_S + 4.53 / SWEEP_RATE_RAD_S + SETTLE_S, abs=0.15)
    kinds = [k for k, _ in events]
    assert kinds[:3] == ["person_search", "person_found", "replan"]
    assert events[0][1]["unseen_s"] == pytest.approx(10.28, abs=0.01)
    # The leg is planned again from their track once settled: 13 views left it 1.7 cm short of them.
    assert np.linalg.norm(ctx.beliefs.wm.person.p_xy - MOVED_XY) < 0.02


def test_a_person_not_found_in_a_whole_turn_ends_the_handover_with_its_reason(specs):
    events: list = []
    ctx = _ctx(specs, events)
    align = HandoverAlign(ctx)
    align.enter()
    event, t, drift = _fly(ctx, align, 30.0)  # no one in view: they left the room, or stand hidden
    assert event == "abort" and drift == 0.0
    assert t == pytest.approx(LOOK_DWELL_S + 2 * math.pi / SWEEP_RATE_RAD_S, abs=0.1)  # 13.6 s
    assert ctx.model.reason.startswith("lost sight of the person: not seen for 24 s")
    assert [k for k, _ in events] == ["person_search", "person_lost"]


def test_a_person_seen_now_is_aligned_on_at_once_without_a_search(specs):
    events: list = []
    ctx = _ctx(specs, events)
    facing = math.atan2(*(DRONE[:2] - TRACK_XY)[::-1])
    ctx.beliefs.wm.add_person([_pose(0.0, TRACK_XY, facing)])
    align = HandoverAlign(ctx)
    align.enter()
    assert align.tick() is None
    assert ctx.velocity_cmd is not None and np.linalg.norm(ctx.velocity_cmd[0]) > 0.1  # on its way in
    assert events == []


def test_a_person_walking_at_the_drone_is_not_a_moved_person_to_plan_the_leg_again_for(specs):
    # Seed 7767 (`person_walks_at_handover`): the walk began 0.46 s before handover_align planned the leg
    # again ("the person moved"); the leg's guard, at the full clearance, fired at once, and the back-off
    # began 1.08 m from them as they came on (0.992 m). The handover's own guard acts on a walk, over its
    # floor.
    ctx = _ctx(specs, [])
    drone = np.array([1.5, 2.0, 1.3])  # north of the table, in the open
    ctx.tel = dataclasses.replace(ctx.tel, p_world=drone, yaw_rad=math.pi)
    for walks, event in ((True, None), (False, "person_moved")):
        wm = ctx.beliefs.wm = WorldModel(pose_hidden_joints_placed=False)
        for k in range(10):
            step = 0.08 * k * (0.9 if walks else 0.0)  # 0.9 m/s at the drone, or standing
            wm.add_person([_pose(-0.72 + 0.08 * k, drone[:2] - np.array([3.0 - step, 0.0]), 0.0)])
        ctx.t, ctx.entry.t0, ctx.book.handover_replan_xy = 0.1, 0.0, None
        align = HandoverAlign(ctx)
        align.enter()
        assert align.tick() == event


def test_found_again_the_align_plans_the_leg_again_only_if_they_moved_and_not_from_inside_the_clearance(
    specs, monkeypatch
):
    # Seed 7976 (`detection_dropout,depth_holes,link_loss`): aligning, the drone had come in to 0.905 m of the
    # person, lost them for 2 s and found them where they stood; "the person moved" (the drone was no longer
    # at the pre-handover point, 1.3 m out) sent it back to the delivery leg, which holds a person to the full
    # 1.0 m clearance: two violations at 0.905 m.
    person_xy, facing = np.array([-0.50, 2.30]), -0.72  # facing the drone's way
    u = np.array([math.cos(facing), math.sin(facing)])

    def align_found(drone_xy, person_now_xy):
        events: list = []
        ctx = bare_context(specs, [*drone_xy, 1.2], events, yaw_rad=facing + math.pi, gripper_closed=True)
        wm = ctx.beliefs.wm = WorldModel(pose_hidden_joints_placed=False)
        for k in range(10):
            wm.add_person([_pose(-0.72 + 0.08 * k, person_xy, facing)])
        align = HandoverAlign(ctx)
        align.enter()
        for k in range(10):  # the views after the search
            wm.add_person([_pose(4.28 + 0.08 * k, person_now_xy, facing)])
        ctx.t = 5.0
        monkeypatch.setattr(align.search, "tick", lambda: "found")
        return align.tick(), [k for k, _ in events]

    inside = person_xy + 0.905 * u
    assert align_found(inside, person_xy) == (None, [])  # where they stood: align on from here
    # They walked 0.8 m aside while unseen: plan the leg again, from outside the clearance only.
    moved = person_xy + 0.8 * np.array([-u[1], u[0]])
    assert align_found(inside, moved) == ("person_moved", ["replan"])  # 1.2 m off them now
    assert align_found(moved + 0.95 * u, moved) == (None, [])  # inside 1.08 m of where they stand now
