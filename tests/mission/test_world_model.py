"""The mission's beliefs from perception: target choice, person smoothing, what counts as seen."""

import dataclasses

import numpy as np
import pytest

from dronevla_cli.geometry import wrap_angle
from dronevla_cli.mission.world_model import WorldModel
from dronevla_cli.types import CameraIntrinsics, Frame
from tests.contexts import standing_pose as _pose


def test_seen_needs_two_views_and_target_is_the_most_frequent_answer():
    wm = WorldModel()
    for _ in range(3):
        wm.objects.add("red_cup", np.array([0.5, 0.0, 0.8]), 2.0)
        wm.target_hits["red_cup"] = wm.target_hits.get("red_cup", 0) + 1
    wm.objects.add("background", np.array([1.0, 1.0, 0.8]), 2.0)  # a one-off false positive
    wm.target_hits["background"] = 1
    wm.seen_scores.update({"red_cup": 0.9, "background": 0.4})
    wm.seen_descriptions.update({"red_cup": "red cup"})  # the inventory saw the cup, not the false positive
    assert wm.seen_summary() == ["red cup"]
    assert wm.choose_target() == "red_cup"
    assert WorldModel().choose_target() is None


def test_person_estimate_converges_and_keeps_hands_when_torso_unseen():
    wm = WorldModel()
    for k in range(30):
        wm.add_person([_pose(k * 0.1, (1.0, 2.0), 0.5)])
    assert np.allclose(wm.person.p_xy, [1.0, 2.0], atol=1e-6)
    assert abs(wm.person.facing_yaw - 0.5) < 1e-6
    hidden = _pose(5.0, (9.0, 9.0), 0.5)
    hidden.visibility[:] = 0.0
    hidden.visibility[16] = 1.0  # only a wrist in view, as at the handover
    wm.add_person([hidden])
    assert wm.person.pose is hidden and np.allclose(wm.person.p_xy, [1.0, 2.0])


def _views(wm, facing, camera_bearing, n=5, t0=0.0, center=(1.0, 2.0), span=1.0):
    """`n` views of a person facing `facing` from a camera 3 m away at `camera_bearing` (world yaw); `span`
    scales the body lines about the centre."""
    cam = np.asarray(center) + 3.0 * np.array([np.cos(camera_bearing), np.sin(camera_bearing)])
    for k in range(n):
        pose = _pose(t0 + 0.1 * k, center, facing)
        pose.keypoints_world[:, :2] = np.asarray(center) + span * (pose.keypoints_world[:, :2] - center)
        wm.add_person([pose], p_camera_xy=cam)


def test_depth_lifted_half_hidden_torso_is_centred_on_its_four_joints():
    # Seen turning away, only the right shoulder visible; the estimator placed the hidden joints by the
    # skeleton. The visible-only mean is that shoulder, 0.2 m off the body's axis (paper seeds 46, 51, 60).
    pose = _pose(0.0, (1.0, 2.0), 0.0)
    pose.visibility[[11, 23, 24]] = 0.1
    lifted, ideal = WorldModel(pose_hidden_joints_placed=True), WorldModel()
    lifted.add_person([pose])
    ideal.add_person([pose])
    assert np.allclose(lifted.person.p_xy, [1.0, 2.0], atol=1e-9)
    assert np.allclose(ideal.person.p_xy, [1.0, 1.8], atol=1e-9)  # the ideal world's rule, kept


def test_a_view_the_person_cannot_have_walked_to_reaches_neither_the_track_nor_the_guard():
    wm = WorldModel()
    for k in range(10):
        wm.add_person([_pose(0.1 * k, (1.0, 2.0), 0.5)])
    # 0.1 s later 1.5 m away (the lift took the wall's depth behind the person: paper seed 60; or the table's
    # edge in front of them, 2 m nearer the drone: seed 182, four back-offs from no one).
    wm.add_person([_pose(1.0, (2.2, 2.9), 0.5)])
    est = wm.person
    assert np.allclose(est.p_xy, [1.0, 2.0]) and np.all(est.v_xy == 0.0) and est.n_views == 10
    assert np.allclose(est.last_xy, [1.0, 2.0]) and est.last_t == pytest.approx(0.9)  # the guard's: plausible
    # A person who really walks (2 m/s toward +x) is followed view by view.
    for k in range(1, 11):
        wm.add_person([_pose(1.0 + 0.1 * k, (1.0 + 0.2 * k, 2.0), 0.5)])
    assert est.n_views == 20 and est.v_xy[0] == pytest.approx(2.0, abs=0.05)
    # Three views in a row that agree somewhere implausible restart the track there.
    for k in range(3):
        wm.add_person([_pose(2.1 + 0.05 * k, (-1.0, -2.0), 0.5)])
    assert np.allclose(est.p_xy, [-1.0, -2.0], atol=0.05) and np.allclose(est.accepted_xy, [-1.0, -2.0])
    assert np.allclose(est.last_xy, [-1.0, -2.0]) and est.last_t == pytest.approx(2.2)  # and the guard's


def test_a_view_lifted_onto_something_in_front_of_the_person_is_not_a_second_person():
    # Seed 182 under `paper`: at the table, views of the person who asks 2.6 m away alternate with views of
    # them lifted 2 m nearer along the camera's line of sight (their pixels on the table's edge), chest
    # colours unseen. Those views started a bystander at the table and four back-offs.
    red = np.full(72, 1.0 / 72, dtype=np.float32)
    cam = np.array([-0.3, -0.8])
    wm = WorldModel(pose_hidden_joints_placed=True)
    for k in range(10):
        pose = dataclasses.replace(_pose(0.1 * k, (0.65, 1.6), -2.0), appearance=red)
        wm.add_person([pose], p_camera_xy=cam)
    on_ray = cam + 0.2 * (np.array([0.65, 1.6]) - cam)  # 0.52 m from the camera, on its line to them
    for k in range(4):
        wm.add_person([_pose(1.0 + 0.2 * k, on_ray, -2.0)], p_camera_xy=cam)
        assert not wm.tentative and not wm.bystanders
        assert np.allclose(wm.person.last_xy, [0.65, 1.6])  # the guard keeps their true place
        wm.add_person([dataclasses.replace(_pose(1.1 + 0.2 * k, (0.65, 1.6), -2.0), appearance=red)],
                      p_camera_xy=cam)  # fmt: skip
    # The same views 30 degrees off that line are someone else, as before.
    off = cam + np.array([[np.cos(0.52), -np.sin(0.52)], [np.sin(0.52), np.cos(0.52)]]) @ (on_ray - cam)
    for k in range(4):
        wm.add_person([_pose(1.8 + 0.1 * k, off, -2.0)], p_camera_xy=cam)
    assert len(wm.bystanders) == 1 and np.allclose(wm.bystanders[0].p_xy, off, atol=0.02)


def test_a_person_unseen_for_long_may_have_walked_colours_unseen_the_view_is_theirs():
    # Seed 1026 of `eval --seed 1000 --faults all`: the person walked 1.3 m while the drone looked away; 15 s
    # later every view of them (chest colours unseen) was a stranger's, and the cup went to where they had
    # stood. Seen a moment ago, the same view is still someone else.
    red = np.full(72, 1.0 / 72, dtype=np.float32)
    cam = np.array([0.5, 1.3])
    for gap_s, theirs in ((15.0, True), (0.5, False)):
        wm = WorldModel(pose_hidden_joints_placed=True)
        for k in range(10):
            wm.add_person([dataclasses.replace(_pose(0.1 * k, (-1.98, 2.46), -0.3), appearance=red)],
                          p_camera_xy=cam)  # fmt: skip
        for k in range(4):
            wm.add_person([_pose(0.9 + gap_s + 0.1 * k, (-1.71, 0.8), 0.3)], p_camera_xy=cam)
        if theirs:
            assert np.allclose(wm.person.last_xy, [-1.71, 0.8]) and not wm.bystanders
        else:
            assert np.allclose(wm.person.last_xy, [-1.98, 2.46]) and len(wm.bystanders) == 1


def test_a_walk_makes_the_facing_provisional_until_a_square_view():
    # Seed 161: a square view set the facing (-0.1 rad); the person walked 1 m and turned to +1.42 rad; the
    # drone, in front of where they had faced, saw them side-on only, and side-on views did not count: the
    # handover waited at their side until no hand came.
    wm = WorldModel(pose_hidden_joints_placed=True)
    _views(wm, facing=-0.1, camera_bearing=-0.1 + 0.3)
    assert wm.person.facing_square
    for k in range(12):  # walks 1.1 m north
        wm.add_person([_pose(1.0 + 0.1 * k, (1.0, 2.0 + 0.1 * k), -0.1)], p_camera_xy=np.array([4.0, 2.5]))
    _views(wm, facing=1.42, camera_bearing=1.42 - np.pi / 2, n=12, t0=2.5, center=(1.0, 3.1))  # side-on
    assert not wm.person.facing_square and wm.person.facing_yaw == pytest.approx(1.42, abs=0.1)
    _views(wm, facing=1.42, camera_bearing=1.42 + 0.2, t0=4.0, center=(1.0, 3.1))  # square again
    assert wm.person.facing_square and wm.person.facing_yaw == pytest.approx(1.42, abs=0.02)


def test_side_on_views_do_not_set_a_facing_a_square_view_has_set():
    wm = WorldModel(pose_hidden_joints_placed=True)
    _views(wm, facing=0.5, camera_bearing=0.5 + 0.4)  # from 23 deg off the front: square
    assert wm.person.facing_square and wm.person.facing_yaw == pytest.approx(0.5)
    # From the person's side (at bearing 0.5 - 75 deg) the far shoulder's depth is the near side's surface:
    # the lines' run along the ray shrinks, they read nearly square to the camera and a wrong facing (seed
    # 22). Their span across the ray, 0.26 of their width, says side-on.
    bearing = 0.5 - np.radians(75)
    _views(wm, facing=bearing - 0.5, camera_bearing=bearing, t0=1.0, span=0.3)
    assert wm.person.facing_yaw == pytest.approx(0.5)
    provisional = WorldModel(pose_hidden_joints_placed=True)
    _views(provisional, facing=2.0, camera_bearing=2.0 + np.pi / 2)  # side-on only: provisional
    assert not provisional.person.facing_square and provisional.person.facing_yaw == pytest.approx(2.0)
    _views(provisional, facing=0.5, camera_bearing=0.5 + np.pi, t0=1.0)  # from behind: square, replaces it
    assert provisional.person.facing_square and provisional.person.facing_yaw == pytest.approx(0.5)
    # Seen from the left side only (paper seed 107): no line fully visible; the joints the estimator placed
    # give a provisional facing, where the ideal world's rule has none.
    half = _pose(0.0, (1.0, 2.0), -2.27)
    half.visibility[[12, 24]] = 0.1
    side, no_placing = WorldModel(pose_hidden_joints_placed=True), WorldModel()
    side.add_person([half], p_camera_xy=np.array([3.0, 1.0]))
    no_placing.add_person([half], p_camera_xy=np.array([3.0, 1.0]))
    assert side.person.facing_yaw == pytest.approx(-2.27) and not side.person.facing_square
    assert no_placing.person.facing_yaw is None
    ideal = WorldModel()  # the ideal world's rule: every view counts
    _views(ideal, facing=0.5, camera_bearing=0.9)
    _views(ideal, facing=bearing - 0.5, camera_bearing=bearing, t0=1.0, span=0.3)
    assert ideal.person.facing_yaw < 0.0


def test_a_view_with_too_few_torso_joints_starts_no_person_track():
    # Seed 1020 of `eval --faults all`: from the table, views of the person who asks with only a shoulder
    # and the opposite hip in view read other chest colours and started a "bystander" on them; a view with a
    # lone shoulder, lifted onto the table, later dragged that track to 0.54 m from the drone: two back-offs
    # from no one, and the fetch aborted. Away from the person who asks two torso joints still start one.
    red = np.full(72, 1.0 / 72, dtype=np.float32)
    blue = np.roll(red * 0.0, 1)
    blue[0] = 1.0
    cam = np.array([0.5, -0.8])
    wm = WorldModel(pose_hidden_joints_placed=True)
    for k in range(10):
        pose = dataclasses.replace(_pose(0.1 * k, (-1.6, 2.44), -0.8), appearance=red)
        wm.add_person([pose], p_camera_xy=cam)
    for k in range(5):
        diagonal = dataclasses.replace(_pose(1.0 + 0.1 * k, (-1.6, 2.44), -0.8), appearance=blue)
        diagonal.visibility[[11, 24]] = 0.1  # the right shoulder and the left hip seen
        wm.add_person([diagonal], p_camera_xy=cam)
    lone = _pose(1.6, (0.1, -0.4), -0.8)  # a shoulder lifted onto the table's edge, by the drone
    lone.visibility[[11, 23, 24]] = 0.1
    wm.add_person([lone], p_camera_xy=cam)
    assert not wm.bystanders and not wm.tentative
    for k in range(3):
        shoulders = dataclasses.replace(_pose(2.0 + 0.1 * k, (1.5, 2.0), 0.0), appearance=blue)
        shoulders.visibility[[23, 24]] = 0.1  # the hips behind the table
        wm.add_person([shoulders], p_camera_xy=cam)
    assert len(wm.bystanders) == 1 and np.allclose(wm.bystanders[0].p_xy, [1.5, 2.0])


def _frame(t, cam_xy, yaw, depth_m=6.0, z=1.1):
    """A 320x240 frame from a camera at `cam_xy`, `z` looking level along world `yaw`; every pixel at
    `depth_m`."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)  # noqa: N806
    # Camera x right, y down, z forward (OpenCV) in the world (ENU).
    T[:3, :3] = np.column_stack([[s, -c, 0.0], [0.0, 0.0, -1.0], [c, s, 0.0]])
    T[:3, 3] = [cam_xy[0], cam_xy[1], z]
    k = CameraIntrinsics(width=320, height=240, fx=250.0, fy=250.0, cx=160.0, cy=120.0)
    return Frame(t=t, rgb=np.zeros((240, 320, 3), np.uint8), depth_m=np.full((240, 320), depth_m, np.float32),
                 intrinsics=k, T_world_cam=T)  # fmt: skip


def test_a_bystander_unseen_where_the_camera_looks_is_forgotten_and_kept_while_they_may_be_there_unseen():
    # Seed 179 of `eval --faults all`: a bystander's track 0.8 m off where they stood (views lifted nearer)
    # was never dropped; the views of them started a second track at their true place, and the first shut
    # every way to the person who asks. A track whose spot the camera looks at and finds empty goes; one out
    # of view, hidden behind something nearer, or looked at for too short a time, stays.
    red = np.full(72, 1.0 / 72, dtype=np.float32)
    blue = np.zeros(72, dtype=np.float32)
    blue[0] = 1.0

    def tracked():
        wm = WorldModel(pose_hidden_joints_placed=True)
        for k in range(5):
            wm.add_person([dataclasses.replace(_pose(0.1 * k, (-2.0, 3.0), 0.0), appearance=red)])
        for k in range(3):
            wm.add_person([dataclasses.replace(_pose(0.5 + 0.1 * k, (3.0, 0.0), np.pi), appearance=blue)])
        assert len(wm.bystanders) == 1
        return wm

    def looks(wm, t0, n, **frame):
        for k in range(n):
            f = _frame(t0 + k / 15.0, **frame)
            wm.add_person([], p_camera_xy=f.T_world_cam[:2, 3])
            if wm.forget_unseen(f):
                return t0 + k / 15.0
        return None

    # Looked at, empty, at 15 Hz: kept while they were last seen under 3 s ago, then forgotten.
    wm = tracked()
    t_gone = looks(wm, 1.0, 60, cam_xy=(0.0, 0.0), yaw=0.0)
    assert t_gone is not None and 3.7 - 1e-6 <= t_gone < 3.8 and not wm.bystanders
    for frame in (dict(yaw=np.pi), dict(yaw=0.0, depth_m=1.5), dict(yaw=0.6)):  # away, hidden, aside
        wm = tracked()
        assert looks(wm, 1.0, 90, cam_xy=(0.0, 0.0), **frame) is None and len(wm.bystanders) == 1
    wm = tracked()  # beyond the pose detector's range: not looked at
    assert looks(wm, 1.0, 90, cam_xy=(-1.5, 0.0), yaw=0.0) is None and len(wm.bystanders) == 1
    # A view of them between the looks starts the count again.
    wm = tracked()
    assert looks(wm, 1.0, 30, cam_xy=(0.0, 0.0), yaw=0.0) is None
    wm.add_person([dataclasses.replace(_pose(3.0, (3.0, 0.0), np.pi), appearance=blue)])
    assert looks(wm, 3.05, 9, cam_xy=(0.0, 0.0), yaw=0.0) is None and len(wm.bystanders) == 1


def test_a_lone_side_on_view_reading_the_body_reversed_does_not_turn_the_facing():
    # Seed 1073 (`eval --faults all`): the facing at the handover was 82 degrees off and no hand came. Flown
    # here, 2 of 20 side-on views read the body 120-175 degrees off (the depth alone orders the shoulders
    # side-on), and each turned the provisional facing 36-52 degrees at once. A turn that two side-on views
    # in a row agree on is still followed.
    wm = WorldModel(pose_hidden_joints_placed=True)
    _views(wm, facing=2.0, camera_bearing=2.0 + np.pi / 2)  # side-on only: provisional
    assert not wm.person.facing_square and wm.person.facing_yaw == pytest.approx(2.0)
    cam = np.asarray((1.0, 2.0)) + 3.0 * np.array([np.cos(2.0 + np.pi / 2), np.sin(2.0 + np.pi / 2)])
    for k, facing in enumerate((2.0, 2.0 + np.pi, 2.0, 2.0, 2.0 + np.pi - 0.1, 2.0)):
        wm.add_person([_pose(1.0 + 0.1 * k, (1.0, 2.0), facing)], p_camera_xy=cam)
        assert wm.person.facing_yaw == pytest.approx(2.0, abs=1e-6)
    for k in range(12):  # they turn round, and every side-on view says so
        wm.add_person([_pose(2.0 + 0.1 * k, (1.0, 2.0), 2.0 + np.pi)], p_camera_xy=cam)
        assert not wm.person.facing_square
    assert abs(wrap_angle(wm.person.facing_yaw - (2.0 + np.pi))) < 0.2


def test_a_view_of_only_limbs_shows_the_person_there_only_by_their_track():
    # At the handover the drone is too close for the torso: a hand by the track shows them there. Seed 7317:
    # views of only a foot and a finger, 1.6 m from the track the person had left unseen, do not.
    wm = WorldModel()
    for k in range(10):
        wm.add_person([_pose(k * 0.1, (1.14, -2.50), 0.5)])
    assert wm.person.seen_t == pytest.approx(0.9)
    elsewhere = _pose(59.56, (1.14, -2.50), 0.5)
    elsewhere.visibility[:] = 0.0
    elsewhere.visibility[[20, 28, 31]] = 1.0  # right index, right ankle, left foot index
    elsewhere.keypoints_world[[20, 28, 31]] = [[-0.11, -1.64, 0.82], [-0.14, -1.47, 0.11], [0.07, -1.29, 0.0]]
    wm.add_person([elsewhere])
    assert wm.person.pose is elsewhere and wm.person.seen_t == pytest.approx(0.9)  # kept for its hands only
    hand = _pose(60.0, (1.14, -2.50), 0.5)
    hand.visibility[:] = 0.0
    hand.visibility[16] = 1.0  # a wrist reaching out, 0.6 m in front of them
    hand.keypoints_world[16] = [1.44, -1.98, 1.1]
    wm.add_person([hand])
    assert wm.person.seen_t == pytest.approx(60.0) and wm.person.t == pytest.approx(0.9)


def test_a_track_read_walking_slowly_is_no_standing_person_its_next_views_on_are_theirs():
    # Seed 7757 (`person_crosses_path`): a 0.87 m/s walker, read at 0.375 m/s (the track lags), left the
    # camera's view; 1.4 s later their next three views, 2.0 m on along the walk and chest colours unseen,
    # were a stranger's (the rule for a person who stands), and the back-off judged itself clear of where
    # they had been and flew back at them. A track that stands still keeps the rule.
    red = np.full(72, 1.0 / 72, dtype=np.float32)
    cam = np.array([0.3, 0.9])
    heading = np.array([0.75, -0.66])  # the walk's direction
    for speed, theirs in ((0.4, True), (0.0, False)):
        wm = WorldModel(pose_hidden_joints_placed=True)
        for k in range(10):
            at = np.array([-1.6, 2.7]) + heading * speed * 0.1 * k
            wm.add_person([dataclasses.replace(_pose(0.1 * k, at, -0.7), appearance=red)], p_camera_xy=cam)
        last = wm.person.p_xy.copy()
        assert (np.linalg.norm(wm.person.v_xy) > 0.2) == theirs  # read walking (under 0.45 m/s), or not
        on = last + heading * 2.0
        for k in range(3):
            wm.add_person([_pose(2.3 + 0.08 * k, on, -0.7)], p_camera_xy=cam)
        if theirs:
            assert np.allclose(wm.person.last_xy, on) and not wm.bystanders and not wm.tentative
        else:
            assert np.allclose(wm.person.last_xy, last, atol=0.05)


def test_a_facing_in_doubt_follows_side_on_views_again():
    # Seed 7976: a facing taken from a view read square was 92 degrees off; from the "front" it set, the
    # person was seen side-on, and side-on views never overrule a square one: two presentations at their
    # side, no hand. After a hand not taken the facing is in doubt, and the side-on views set it again.
    bearing = 0.5 - np.radians(75)
    for doubt in (False, True):
        wm = WorldModel(pose_hidden_joints_placed=True)
        _views(wm, facing=0.5, camera_bearing=0.5 + 0.4)  # square on
        if doubt:
            wm.doubt_facing()
        _views(wm, facing=bearing - 0.5, camera_bearing=bearing, n=15, t0=1.0, span=0.3)  # side-on, 1.5 s
        assert (wm.person.facing_yaw == pytest.approx(0.5)) is not doubt
    assert wm.person.facing_yaw == pytest.approx(bearing - 0.5, abs=0.02)  # smoothed over the views
