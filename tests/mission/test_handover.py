"""The handover releases when the person's hand reaches the object, wrist hidden or not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dronevla_cli.mission.launch import launch
from dronevla_cli.mission.phases.handover import HAND_KEYPOINTS
from dronevla_cli.record.reader import read_log
from dronevla_cli.types import LANDMARK_INDEX

pytestmark = pytest.mark.timeout(300)


def test_fingers_around_the_can_release_it_while_the_wrist_is_hidden(tmp_path, quick_mission):
    # Seed 0: the person's hand closes on the soda can from behind; the can hides the wrist from the camera.
    r = launch("bring me the soda can", seed=0, log_dir=tmp_path, mission_path=quick_mission,
               policy="geometric")
    assert r.success
    log = read_log(r.log)
    (t_hand, hand), = [(t, m) for t, m in log.json("/mission/event") if m["kind"] == "hand_at_object"]
    assert hand["keypoint"] in HAND_KEYPOINTS and not hand["keypoint"].endswith("wrist")
    assert hand["distance_m"] <= 0.2
    # The pose it was decided on: that finger seen, and neither wrist both seen and within reach.
    _, pose = [(t, m) for t, m in log.json("/perception/human") if t <= t_hand][-1]
    vis = np.asarray(pose["visibility"])
    assert vis[LANDMARK_INDEX[hand["keypoint"]]] >= 0.5
    assert min(vis[LANDMARK_INDEX["left_wrist"]], vis[LANDMARK_INDEX["right_wrist"]]) < 0.5


def test_a_provisional_facing_into_the_wall_is_turned_round_for_the_pre_handover_point():
    from types import SimpleNamespace

    from dronevla_cli.config import load_mission, load_platform, load_world
    from dronevla_cli.control.grasp_geometry import TableGeometry
    from dronevla_cli.mission.phases.base import pre_handover
    from dronevla_cli.mission.world_model import PersonEstimate

    platform, path = load_platform()
    world = load_world(platform, path)
    # Paper seed 91: 0.5 m from the north wall, seen side-on only; the provisional facing says north.
    person = PersonEstimate(p_xy=np.array([-1.38, 2.52]), facing_yaw=1.54, t=0.0, facing_square=False)
    ctx = SimpleNamespace(mission=load_mission("fetch_and_handover"), world=world, platform=platform,
                          parts=SimpleNamespace(table=TableGeometry.from_world(world)),
                          beliefs=SimpleNamespace(wm=SimpleNamespace(person=person, people=[person])))  # fmt: skip
    p, yaw = pre_handover(ctx)
    assert p[1] == pytest.approx(2.52 - 1.45, abs=0.01) and yaw == pytest.approx(1.54, abs=1e-6)  # faces it
    person.facing_square = True  # a facing from a square view is kept, wall or not (the plan then refuses)
    p, _ = pre_handover(ctx)
    assert p[1] == pytest.approx(2.52 + 1.45, abs=0.01)
    # Ideal seed 4 after a walk at the drone: square on, facing the table; straight in front is taken, so
    # the nearest free bearing around them at the same distance (the leg once ended at the nearest free
    # cell, 0.48 m short, and the handover planned it again, forever).
    person.p_xy, person.facing_yaw = np.array([0.22, 1.22]), -2.44
    p, yaw = pre_handover(ctx)
    assert np.hypot(*(p[:2] - person.p_xy)) == pytest.approx(1.45, abs=0.01)
    off = math.remainder(math.atan2(p[1] - 1.22, p[0] - 0.22) + 2.44, math.tau)
    assert math.radians(10) < abs(off) < math.radians(65)  # turned off the facing, not flipped
    to_person = math.atan2(1.22 - p[1], 0.22 - p[0])
    assert math.remainder(yaw - to_person, math.tau) == pytest.approx(0.0, abs=1e-6)  # faces them


def test_the_handover_pose_turns_round_the_person_to_where_the_fence_and_bystanders_leave_room():
    from types import SimpleNamespace

    from dronevla_cli.config import load_mission, load_platform, load_world
    from dronevla_cli.control.grasp_geometry import TableGeometry
    from dronevla_cli.geometry import Geofence
    from dronevla_cli.mission.phases.base import handover_target
    from dronevla_cli.mission.world_model import PersonEstimate

    platform, path = load_platform()
    world, mission = load_world(platform, path), load_mission("fetch_and_handover")
    fence = Geofence.from_world(world, mission)
    # Seed 7018 of --faults all: a walk across the path left the person 0.74 m from the east wall, facing it.
    # The pose straight in front is in the wall; flown at, the fence held the drone 0.48 m from them.
    person = PersonEstimate(p_xy=np.array([2.263, 0.949]), facing_yaw=math.radians(-24), t=0.0,
                            facing_square=True)  # fmt: skip
    wm = SimpleNamespace(person=person, people=[person])
    ctx = SimpleNamespace(mission=mission, world=world, platform=platform,
                          parts=SimpleNamespace(table=TableGeometry.from_world(world)),
                          beliefs=SimpleNamespace(wm=wm))  # fmt: skip
    p, yaw = handover_target(ctx)
    assert fence.contains_xy(p[:2])
    assert np.hypot(*(p[:2] - person.p_xy)) == pytest.approx(mission.handover.distance_m, abs=1e-6)
    off = math.remainder(math.atan2(p[1] - 0.949, p[0] - 2.263) - math.radians(-24), math.tau)
    assert off == pytest.approx(math.radians(-45), abs=1e-6)  # the first of the tried bearings with room
    to_person = math.atan2(0.949 - p[1], 2.263 - p[0])
    assert math.remainder(yaw - to_person, math.tau) == pytest.approx(0.0, abs=1e-6)  # faces them
    # In the middle of the room it is the paper's pose, straight in front; boxed in by walls, none.
    person.p_xy = np.array([-1.5, 1.8])
    p, _ = handover_target(ctx)
    assert math.atan2(p[1] - 1.8, p[0] + 1.5) == pytest.approx(math.radians(-24), abs=1e-6)
    person.p_xy, person.facing_yaw = np.array([2.55, 2.55]), math.radians(45)  # in the corner, facing it
    assert handover_target(ctx) is None
    # Seed 7508: a bystander 1.12 m from the pose in front (S 1.08 m for one who stands); the guard backed off
    # from it four times and the mission gave up. The pose turns round the person to the first bearing clear
    # of them by the clearance and 0.15 m; with every bearing near them, the one in front, as before.
    person.p_xy, person.facing_yaw = np.array([-1.5, 1.8]), 0.0
    bystander = PersonEstimate(p_xy=np.array([-0.8 + 0.2, 1.8 + 1.1]), facing_yaw=None, t=0.0)
    wm.people = [person, bystander]
    p, _ = handover_target(ctx)
    assert np.hypot(*(p[:2] - bystander.p_xy)) >= 1.15
    bearing = math.degrees(math.atan2(p[1] - 1.8, p[0] + 1.5))
    assert bearing == pytest.approx(-15.0, abs=1e-6)  # in front: 1.118 m from them; +15: 0.946 m; -15: 1.30 m
    bystander.p_xy = person.p_xy.copy()  # where the person stands: no bearing is clear of them
    p, _ = handover_target(ctx)
    assert math.atan2(p[1] - 1.8, p[0] + 1.5) == pytest.approx(0.0, abs=1e-6)
