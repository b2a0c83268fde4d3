"""How the mission copes with what noisy perception (the `paper` realism profile) gives it, each case from a
seed that failed before: a person first seen on the way to a survey view (seed 2), a held target judged
missed (seed 81) and one object fused as two."""

import numpy as np

from dronevla_cli.geometry import Geofence
from dronevla_cli.mission.phases.survey import SurveyMove
from dronevla_cli.mission.world_model import PersonEstimate, WorldModel
from dronevla_cli.types import CameraIntrinsics, Detection, Frame
from tests.contexts import bare_context

K = CameraIntrinsics(fx=277.0, fy=277.0, cx=160.0, cy=120.0, width=320, height=240)


# --- survey: the viewpoint chosen before the person was seen ---------------------------------------------


def _survey_ctx(specs, events):
    ctx = bare_context(specs, [-1.7, -0.65, 1.3], events)
    ctx.beliefs.home_xy = np.array([-2.2, -2.2])
    return ctx


def test_a_survey_view_walled_off_by_a_person_seen_on_the_way_is_chosen_again(specs):
    events: list = []
    ctx = _survey_ctx(specs, events)
    move = SurveyMove(ctx)
    move.enter()  # no person seen yet: the view farthest from home
    first = move.goal.copy()
    # The person, first seen now, stands 0.3 m from that view: inside clearance + planning margin.
    ctx.beliefs.wm.person = PersonEstimate(p_xy=first + [0.3, 0.0], facing_yaw=0.0, t=0.0)
    assert move.tick() is None  # flying on, to another view: not "abort"
    assert events[0][0] == "survey_view_moved" and events[0][1]["was"] == first.round(2).tolist()
    safety = ctx.mission.safety
    assert ctx.person_distance(move.goal) >= safety.clearance_m + safety.plan_margin_m + 0.3
    assert Geofence.from_world(ctx.world, ctx.mission).contains_xy(move.goal, inset_m=0.2)
    assert ctx.model.reason == ""


# --- objects: the held target, and one large object seen from two sides ----------------------------------


def _frame(t, objects_cam, labels, T_world_cam=None, size_m=0.07):
    """A frame whose camera sees one box (with depth) per object, given in the optical frame."""
    depth = np.zeros((240, 320), np.float32)
    dets = []
    for p, label in zip(objects_cam, labels, strict=True):
        u, v = K.fx * p[0] / p[2] + K.cx, K.fy * p[1] / p[2] + K.cy
        r = 0.5 * size_m * K.fx / p[2]
        y0, y1, x0, x1 = int(v - r), int(v + r), int(u - r), int(u + r)
        depth[max(y0, 0) : y1 + 1, max(x0, 0) : x1 + 1] = p[2] - 0.5 * size_m
        dets.append(Detection((float(x0), float(y0), float(x1), float(y1)), 0.8, label, label))
    T = np.eye(4) if T_world_cam is None else T_world_cam
    return Frame(t, np.zeros((240, 320, 3), np.uint8), depth, K, T), dets


def test_a_held_target_is_found_in_the_gripper_and_leaves_its_table_track_alone():
    wm = WorldModel(associate_by="position")
    cup = np.array([0.0, 0.05, 0.35])  # close, as at the grasp
    for k in range(10):
        wm.add_detections(*_frame(k * 0.1, [cup], ["red cup"]), None)
    (track,) = wm.objects.labels()
    wm.target_label = track
    at_close, _ = _frame(1.0, [cup], ["red cup"])
    table_p = wm.target_position().copy()
    lifted = np.eye(4)
    lifted[:3, 3] = [0.0, 0.0, 0.15]  # the drone lifts 15 cm: the cup, held, stays put in the image
    frame, dets = _frame(2.0, [cup], ["red cup"], T_world_cam=lifted)
    assert wm.of_target(frame, dets) == []  # looked for on the table, the lifted cup is not there...
    wm.hold_target(at_close)
    assert wm.of_target(frame, dets) == dets  # ...in the gripper, it is
    assert wm.update_target(frame, dets) is dets[0]
    wm.release_target()
    assert wm.of_target(frame, dets) == [] and np.allclose(wm.target_position(), table_p)


def test_one_large_object_seen_from_two_sides_is_one_track_and_a_second_box_on_it_starts_none():
    wm = WorldModel(associate_by="position")
    side_a = np.array([0.0, 0.0, 1.5])
    side_b = side_a + [0.12, 0.0, 0.0]  # a 20 cm book seen end-on from another side: 8 cm wide, another face
    for k in range(6):
        wm.add_detections(*_frame(k * 0.1, [side_a], ["brown book"], size_m=0.2), None)
    for k in range(6):
        wm.add_detections(*_frame(1 + k * 0.1, [side_b], ["brown book"], size_m=0.08), None)
    assert len(wm.objects.labels()) == 1
    # A small red cup 15 cm from the book's centre, another description: its own track, as before.
    wm.add_detections(*_frame(2.0, [side_a + [0.0, 0.15, 0.0]], ["red cup"]), None)
    assert len(wm.objects.labels()) == 2
    # Two boxes on the book in one frame (a split box): the second one starts no third track.
    frame, dets = _frame(3.0, [side_a, side_a + [0.03, 0.0, 0.0]], ["brown book", "brown book"], size_m=0.2)
    wm.add_detections(frame, dets, None)
    assert len(wm.objects.labels()) == 2


def test_a_target_a_missed_grasp_pushed_away_is_found_again_by_its_description_nearby():
    # The real firmware's seed 0: the drone lunged 25 cm on the lift, pushed the cup 35 cm along the table
    # and lost it for good (its views fell outside every gate of its old track).
    wm = WorldModel(associate_by="position")
    cup, apple = np.array([0.0, 0.0, 1.2]), np.array([0.3, 0.0, 1.2])
    for k in range(10):
        wm.add_detections(*_frame(k * 0.1, [cup, apple], ["red cup", "red apple"]), None)
    target = next(k for k in wm.objects.labels() if wm.seen_descriptions[k] == "red cup")
    wm.target_label = target
    pushed = cup + [-0.3, 0.0, 0.0]
    frame, dets = _frame(2.0, [pushed, apple], ["red cup", "red apple"])
    assert wm.of_target(frame, dets) == []  # not where its track is
    wm.expect_target_moved()
    assert wm.of_target(frame, dets) == [dets[0]]  # the red cup nearby, not the apple (another track's)
    assert np.linalg.norm(wm.target_position() - wm.objects.estimate(target)[0]) == 0.0
    assert abs(float(wm.target_position()[0]) - float(pushed[0])) < 0.03 and not wm.target_moved
    far = cup + [0.0, -0.6, 0.0]  # beyond the fingers' reach: another object, not the pushed target
    wm.expect_target_moved()
    frame, dets = _frame(3.0, [far], ["red cup"])
    wm.target_label = target
    before = wm.target_position().copy()
    assert wm.of_target(frame, dets) == [] and np.allclose(wm.target_position(), before)
