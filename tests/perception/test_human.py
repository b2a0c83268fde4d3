# ruff: noqa: N803, N806 - transforms and matrices keep their conventional names (T_world_cam, R, K)
import math

import numpy as np
import pytest

from dronevla_cli.geometry import camera_mount_transform, make_transform, rotmat_from_rpy, wrap_angle
from dronevla_cli.perception.human import (
    SimPoseEstimator,
    handover_pose,
    human_yaw,
    human_yaw_from_shoulders,
    torso_center,
)
from dronevla_cli.types import LANDMARK_INDEX, POSE_LANDMARKS, CameraIntrinsics, Frame

PI = math.pi
K = CameraIntrinsics(320, 240, 250.0, 250.0, 160.0, 120.0)

# Keypoints of a standing person in their own frame: (forward, left, up) metres.
_LOCAL = {
    "nose": (0.10, 0.0, 1.62),
    "left_eye_inner": (0.09, 0.02, 1.66), "left_eye": (0.09, 0.035, 1.66),
    "left_eye_outer": (0.08, 0.05, 1.66),
    "right_eye_inner": (0.09, -0.02, 1.66), "right_eye": (0.09, -0.035, 1.66),
    "right_eye_outer": (0.08, -0.05, 1.66),
    "left_ear": (0.0, 0.08, 1.63), "right_ear": (0.0, -0.08, 1.63),
    "mouth_left": (0.09, 0.025, 1.57), "mouth_right": (0.09, -0.025, 1.57),
    "left_shoulder": (0.0, 0.2, 1.45), "right_shoulder": (0.0, -0.2, 1.45),
    "left_elbow": (0.0, 0.24, 1.15), "right_elbow": (0.0, -0.24, 1.15),
    "left_wrist": (0.05, 0.25, 0.9), "right_wrist": (0.05, -0.25, 0.9),
    "left_pinky": (0.07, 0.26, 0.83), "right_pinky": (0.07, -0.26, 0.83),
    "left_index": (0.08, 0.24, 0.82), "right_index": (0.08, -0.24, 0.82),
    "left_thumb": (0.09, 0.22, 0.86), "right_thumb": (0.09, -0.22, 0.86),
    "left_hip": (0.0, 0.12, 0.95), "right_hip": (0.0, -0.12, 0.95),
    "left_knee": (0.02, 0.12, 0.5), "right_knee": (0.02, -0.12, 0.5),
    "left_ankle": (0.0, 0.12, 0.08), "right_ankle": (0.0, -0.12, 0.08),
    "left_heel": (-0.05, 0.12, 0.03), "right_heel": (-0.05, -0.12, 0.03),
    "left_foot_index": (0.15, 0.12, 0.02), "right_foot_index": (0.15, -0.12, 0.02),
}  # fmt: skip


def person(p_xy, facing):
    local = np.array([_LOCAL[name] for name in POSE_LANDMARKS])
    c, s = math.cos(facing), math.sin(facing)
    fwd, left = np.array([c, s]), np.array([-s, c])
    xy = np.asarray(p_xy) + local[:, :1] * fwd + local[:, 1:2] * left
    return np.column_stack([xy, local[:, 2]])


def camera_facing_person(p_xy, facing, distance_m=3.0, height_m=1.2):
    """T_world_cam of a level drone `distance_m` in front of the person, looking at them."""
    c, s = math.cos(facing), math.sin(facing)
    p_drone = [p_xy[0] + distance_m * c, p_xy[1] + distance_m * s, height_m]
    T_world_body = make_transform(rotmat_from_rpy(0, 0, facing + PI), p_drone)
    return T_world_body @ camera_mount_transform([0, 0, 0], 0.0)


def frame_with(T_world_cam, depth=None, person_mask=None):
    depth = np.full((240, 320), 10.0, np.float32) if depth is None else depth
    return Frame(1.5, np.zeros((240, 320, 3), np.uint8), depth, K, T_world_cam, person_mask=person_mask)


@pytest.mark.parametrize("facing", [0.0, PI / 2, PI, -PI / 2, 0.3, -2.5])
def test_human_yaw_from_shoulders(facing):
    kp = person((1.0, 2.0), facing)
    yaw = human_yaw_from_shoulders(kp[LANDMARK_INDEX["left_shoulder"]], kp[LANDMARK_INDEX["right_shoulder"]])
    assert wrap_angle(yaw - facing) == pytest.approx(0.0, abs=1e-9)


def test_human_yaw_hand_case_facing_east():
    # Facing +x: left shoulder at +y; v = right - left = (0, -w); theta = -pi/2; facing 0.
    assert human_yaw_from_shoulders([0.0, 0.2, 1.4], [0.0, -0.2, 1.4]) == pytest.approx(0.0)
    # Facing north: left shoulder to the west.
    assert human_yaw_from_shoulders([-0.2, 0.0, 1.4], [0.2, 0.0, 1.4]) == pytest.approx(PI / 2)


@pytest.mark.parametrize("facing", [0.0, PI / 2, PI, -PI / 2, 0.7, -2.2])
def test_handover_pose_matches_the_paper_formula(facing):
    p_human = np.array([1.0, 2.0])
    d, h = 0.7, 1.2
    p, drone_yaw = handover_pose(p_human, facing, d, h)
    # The paper's equation with theta = the drone's heading.
    expected = np.r_[p_human, 0.0] + d * np.array([math.cos(drone_yaw + PI), math.sin(drone_yaw + PI), 0.0])
    expected[2] += h
    assert p == pytest.approx(expected)
    # In front of the person, facing them.
    to_person = np.r_[p_human, h] - p
    assert wrap_angle(math.atan2(to_person[1], to_person[0]) - drone_yaw) == pytest.approx(0.0, abs=1e-9)
    assert np.dot(p[:2] - p_human, [math.cos(facing), math.sin(facing)]) == pytest.approx(d)
    assert -PI < drone_yaw <= PI


def test_handover_pose_hand_case():
    d, h = 0.7, 1.1
    p, drone_yaw = handover_pose([1.0, 2.0], PI / 2, d, h)
    assert p == pytest.approx([1.0, 2.0 + d, h])
    assert drone_yaw == pytest.approx(-PI / 2)
    p, _ = handover_pose([1.0, 2.0, 5.0], PI / 2, d, h, ground_z_m=0.3)
    assert p[2] == pytest.approx(1.4)  # chest height above the floor, not above the given z


def estimator(kp, seed=0, **kw):
    return SimPoseEstimator(lambda: kp, np.random.default_rng(seed), **kw)


def test_sim_pose_all_visible_in_clear_view():
    kp = person((0.0, 0.0), 0.3)
    (pose,) = estimator(kp).estimate(frame_with(camera_facing_person((0.0, 0.0), 0.3)))
    assert pose.t == 1.5
    assert np.all(pose.visibility == 1.0)
    assert pose.keypoints_px.shape == (33, 2) and pose.keypoints_world.shape == (33, 3)
    assert np.abs(pose.keypoints_world - kp).max() < 0.06
    # Facing the camera: the person's left shoulder appears on the image's right.
    assert pose.px("left_shoulder")[0] > pose.px("right_shoulder")[0]
    assert wrap_angle(human_yaw(pose) - 0.3) == pytest.approx(0.0, abs=0.08)
    p_torso, px_torso = torso_center(pose)
    assert p_torso == pytest.approx([0.0, 0.0, 1.2], abs=0.02)
    assert px_torso == pytest.approx([160.0, 120.0], abs=2.0)


def test_sim_pose_noise_levels():
    kp = person((0.0, 0.0), 0.0)
    T = camera_facing_person((0.0, 0.0), 0.0)
    exact = estimator(kp, noise_px=0.0, noise_world_m=0.0).estimate(frame_with(T))[0]
    noisy = estimator(kp, seed=1, noise_px=2.0, noise_world_m=0.02).estimate(frame_with(T))[0]
    assert np.std(noisy.keypoints_px - exact.keypoints_px) == pytest.approx(2.0, rel=0.3)
    assert np.std(noisy.keypoints_world - kp) == pytest.approx(0.02, rel=0.3)
    assert np.array_equal(exact.keypoints_world, kp)


def test_sim_pose_occluded_keypoints_dropped():
    kp = person((0.0, 0.0), 0.0)
    T = camera_facing_person((0.0, 0.0), 0.0)
    depth = np.full((240, 320), 10.0, np.float32)
    depth[150:, :] = 1.5  # a table between drone and person hides everything below ~0.84 m
    (pose,) = estimator(kp, noise_px=0.0).estimate(frame_with(T, depth))
    for name in ("left_knee", "right_ankle", "left_foot_index"):
        assert not pose.visible(name)
        assert pose.visibility[LANDMARK_INDEX[name]] == pytest.approx(0.1)
    for name in ("nose", "left_shoulder", "right_hip"):
        assert pose.visible(name)
    # The person's own surface a few cm in front of a joint is not an occluder.
    depth = np.full((240, 320), 3.0 - 0.1, np.float32)
    (pose,) = estimator(kp).estimate(frame_with(T, depth))
    assert np.all(pose.visibility == 1.0)


def test_sim_pose_person_mask():
    kp = person((0.0, 0.0), 0.0)
    T = camera_facing_person((0.0, 0.0), 0.0)
    mask = np.zeros((240, 320), bool)
    mask[:150, :] = True  # person pixels only in the upper part (the rest is hidden by something)
    (pose,) = estimator(kp, noise_px=0.0).estimate(frame_with(T, person_mask=mask))
    assert pose.visible("nose") and not pose.visible("left_ankle")


def test_sim_pose_out_of_view_and_behind():
    kp = person((0.0, 0.0), 0.0)
    # Close and low: the head and shoulders leave the top of the image.
    (pose,) = estimator(kp).estimate(frame_with(camera_facing_person((0.0, 0.0), 0.0, 1.0, 0.6)))
    assert not pose.visible("nose") and pose.visible("left_knee")
    # Looking away from the person: nothing in view.
    T_away = camera_facing_person((0.0, 0.0), 0.0) @ make_transform(rotmat_from_rpy(0, PI, 0), [0, 0, 0])
    assert estimator(kp).estimate(frame_with(T_away)) == []
    # Far off to the side: outside the image.
    T = camera_facing_person((0.0, 0.0), 0.0)
    assert estimator(person((0.0, 30.0), 0.0)).estimate(frame_with(T)) == []
    # No person at all.
    assert SimPoseEstimator(lambda: None, np.random.default_rng(0)).estimate(frame_with(np.eye(4))) == []


def test_torso_center_none_when_hidden():
    kp = person((0.0, 0.0), 0.0)
    T = camera_facing_person((0.0, 0.0), 0.0)
    mask = np.zeros((240, 320), bool)
    mask[:95, :] = True  # only the head (above ~1.5 m)
    (pose,) = estimator(kp, noise_px=0.0).estimate(frame_with(T, person_mask=mask))
    assert torso_center(pose) is None
    assert human_yaw(pose) is None
