# ruff: noqa: N803, N806 - transforms and matrices keep their conventional names (T_world_cam, R, K)
import math

import numpy as np
import pytest

from dronevla_cli.geometry import camera_mount_transform, invert_transform, make_transform, rotmat_from_rpy
from dronevla_cli.geometry import transform_points as tp
from dronevla_cli.perception.localize import (
    ObjectFuser,
    deproject,
    localize_detection,
    project,
    robust_box_depth,
)
from dronevla_cli.types import CameraIntrinsics, Detection, Frame

K = CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0)


def make_frame(depth, T_world_cam, intrinsics=K):
    h, w = depth.shape
    return Frame(0.0, np.zeros((h, w, 3), np.uint8), depth.astype(np.float32), intrinsics, T_world_cam)


def level_camera_pose(p_world, yaw):
    """T_world_cam of a level drone at p_world with heading yaw, camera at its centre, not pitched."""
    T_world_body = make_transform(rotmat_from_rpy(0, 0, yaw), p_world)
    return T_world_body @ camera_mount_transform([0, 0, 0], 0.0)


def test_deproject_hand_computed():
    assert np.allclose(deproject(420, 240, 2.0, K), [0.4, 0.0, 2.0])
    assert np.allclose(deproject(320, 240, 3.0, K), [0.0, 0.0, 3.0])
    assert np.allclose(deproject(320, 140, 1.0, K), [0.0, -0.2, 1.0])
    K2 = CameraIntrinsics(640, 480, 400.0, 600.0, 300.0, 200.0)
    assert np.allclose(deproject(500, 500, 1.2, K2), [0.6, 0.6, 1.2])


def test_project_deproject_round_trip_vectorised():
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [640, 480], size=(100, 2))
    z = rng.uniform(0.3, 8.0, size=100)
    p = deproject(uv[:, 0], uv[:, 1], z, K)
    assert p.shape == (100, 3)
    assert np.allclose(project(p, K), uv)
    u, v = project(np.array([0.4, 0.0, 2.0]), K)
    assert (u, v) == pytest.approx((420.0, 240.0))
    assert np.all(np.isnan(project(np.array([0.1, 0.1, -1.0]), K)))


def test_world_transform_with_known_camera_pose():
    # Drone at (1, 2, 1.5) facing north (yaw 90 deg): the optical axis points north, optical x east.
    T = level_camera_pose([1.0, 2.0, 1.5], math.pi / 2)
    depth = np.full((480, 640), 2.0)
    frame = make_frame(depth, T)
    # Pixel (420, 240) at 2 m: 2 m ahead (north) and 0.4 m to the right (east).
    det = Detection((410.0, 230.0, 430.0, 250.0), 0.9, "red_cup", "red cup")
    p = localize_detection(frame, det)
    assert p == pytest.approx([1.4, 4.0, 1.5])
    # Below the centre row is below the horizon.
    det = Detection((310.0, 330.0, 330.0, 350.0), 0.9, "red_cup", "red cup")
    assert localize_detection(frame, det) == pytest.approx([1.0, 4.0, 1.5 - 0.4])


def test_surface_offset_moves_along_the_ray():
    T = level_camera_pose([0.0, 0.0, 1.0], 0.0)
    frame = make_frame(np.full((480, 640), 2.0), T)
    det = Detection((310.0, 230.0, 330.0, 250.0), 0.9, "box", "box")
    assert localize_detection(frame, det, surface_offset_m=0.05) == pytest.approx([2.05, 0.0, 1.0])


def cup_scene():
    """Background at 4 m, a table top at 2.5 m below row 300, a cup disk at 1.8 m with some holes."""
    depth = np.full((480, 640), 4.0)
    depth[300:, :] = 2.5
    rows, cols = np.mgrid[0:480, 0:640]
    cup = (cols - 330) ** 2 / 40**2 + (rows - 250) ** 2 / 60**2 <= 1.0
    depth[cup] = 1.8 + np.random.default_rng(1).normal(0, 0.005, int(cup.sum()))
    depth[248:253, 328:333] = 0.0  # stereo hole right at the centroid
    return depth, (290.0, 190.0, 370.0, 310.0)


def test_robust_depth_ignores_background_and_holes():
    depth, box = cup_scene()
    # The box corners see background and table; the centre holds holes: neither reaches the answer.
    d = robust_box_depth(depth, box)
    assert d == pytest.approx(1.8, abs=0.01)
    # The paper's centroid pixel alone lands in the hole.
    assert depth[250, 330] == 0.0


def test_robust_depth_whole_box_would_hit_background():
    depth = np.full((100, 100), 5.0)
    depth[40:60, 45:55] = 1.0  # thin object, box much wider than it on purpose
    box = (30.0, 38.0, 69.0, 61.0)
    whole = robust_box_depth(depth, box, central_fraction=1.0)
    central = robust_box_depth(depth, box, central_fraction=0.3)
    assert whole == pytest.approx(5.0)  # mostly background
    assert central == pytest.approx(1.0)


def test_robust_depth_none_without_evidence():
    depth = np.zeros((100, 100))
    assert robust_box_depth(depth, (10, 10, 30, 30)) is None
    depth[20, 20] = 1.0
    assert robust_box_depth(depth, (10, 10, 30, 30), min_valid=5) is None
    assert robust_box_depth(np.full((100, 100), np.nan), (10, 10, 30, 30)) is None
    assert robust_box_depth(np.ones((100, 100)), (200, 200, 220, 220)) is None
    # A box one pixel wide still reads the centre column.
    assert robust_box_depth(np.ones((100, 100)), (50, 40, 50, 60), min_valid=3) == 1.0


def test_localize_returns_none_on_no_depth():
    frame = make_frame(np.zeros((480, 640)), np.eye(4))
    assert localize_detection(frame, Detection((300, 200, 340, 260), 0.9, "x", "x")) is None


def test_fuser_sigma_model_fits_d435():
    fuser = ObjectFuser()
    assert fuser.view_sigma_m(2.0) == pytest.approx(0.02, rel=0.05)
    assert fuser.view_sigma_m(4.0) > fuser.view_sigma_m(1.0)


def test_fusion_reduces_error_over_many_noisy_views():
    rng = np.random.default_rng(2)
    fuser = ObjectFuser()
    p_true = np.array([3.0, -1.0, 0.8])
    errors = []
    for _ in range(60):
        z = rng.uniform(1.0, 4.0)
        p = p_true + rng.normal(0, fuser.view_sigma_m(z), 3)
        assert fuser.add("red_cup", p, z)
        errors.append(np.linalg.norm(fuser.estimate("red_cup")[0] - p_true))
    p_est, n, sigma = fuser.estimate("red_cup")
    assert n == 60
    assert np.linalg.norm(p_est - p_true) < 0.01
    assert np.mean(errors[-10:]) < 0.5 * np.mean(errors[:3])
    assert sigma < fuser.view_sigma_m(1.0)
    assert fuser.labels() == ["red_cup"]


def test_fusion_weights_near_views_more():
    fuser = ObjectFuser()
    fuser.add("a", [1.0, 0.0, 0.0], depth_m=1.0)
    fuser.add("a", [1.1, 0.0, 0.0], depth_m=5.0)
    assert fuser.estimate("a")[0][0] < 1.02


def test_fusion_rejects_an_outlier():
    rng = np.random.default_rng(3)
    fuser = ObjectFuser()
    p_true = np.array([1.0, 2.0, 0.5])
    for _ in range(5):
        fuser.add("cup", p_true + rng.normal(0, 0.01, 3), 2.0)
    # A box that hit the wall behind: 1 m off.
    assert not fuser.add("cup", p_true + [1.0, 0.0, 0.0], 2.0)
    assert fuser.n_rejected("cup") == 1
    p_est, n, _ = fuser.estimate("cup")
    assert n == 5
    assert np.linalg.norm(p_est - p_true) < 0.02
    # A view 8 cm off (another side of the object) is inside the floor and is kept.
    assert fuser.add("cup", p_true + [0.08, 0.0, 0.0], 2.0)
    assert fuser.estimate("nothing") is None


def test_close_views_that_agree_replace_a_wrong_far_estimate():
    # Seed 107's failure: the first views, far off, put the cup 20 cm from where it stands; every
    # later view, close and right, fell outside the gate, and the grasp servoed on the wrong spot.
    rng = np.random.default_rng(4)
    fuser = ObjectFuser()
    p_true, p_wrong = np.array([-0.17, 0.30, 0.80]), np.array([-0.27, 0.47, 0.80])
    for _ in range(4):
        assert fuser.add("cup", p_wrong + rng.normal(0, 0.01, 3), 2.5)
    for k in range(3):
        near = p_true + rng.normal(0, 0.003, 3)
        replaced = fuser.add("cup", near, 0.4)
        assert replaced == (k == 2)  # rejected until three agree and outweigh the far views
    p_est, n, _ = fuser.estimate("cup")
    assert np.linalg.norm(p_est - p_true) < 0.01 and n == 3
    assert fuser.n_replaced("cup") == 1 and fuser.n_rejected("cup") == 3
    # From there the estimate gates on the new position: a far view at the old spot is the outlier now.
    assert not fuser.add("cup", p_wrong, 2.5)


def test_a_lone_close_outlier_never_moves_a_good_estimate():
    rng = np.random.default_rng(5)
    fuser = ObjectFuser()
    p_true = np.array([1.0, 2.0, 0.8])
    for _ in range(4):
        fuser.add("cup", p_true + rng.normal(0, 0.01, 3), 2.0)
    # Close false positives, each somewhere else: each outweighs the estimate, none agrees with another.
    for dx in (0.3, -0.3, 0.6, -0.6, 0.9):
        assert not fuser.add("cup", p_true + [dx, 0.0, 0.0], 0.3)
    assert np.linalg.norm(fuser.estimate("cup")[0] - p_true) < 0.02 and fuser.n_replaced("cup") == 0
    # Agreeing outliers that weigh less than the estimate (far ones) do not replace it either.
    for _ in range(5):
        assert not fuser.add("cup", p_true + [0.5, 0.0, 0.0], 4.0)
    assert fuser.n_replaced("cup") == 0


def test_fuser_add_detection_from_frame():
    T = level_camera_pose([0.0, 0.0, 1.0], 0.0)
    frame = make_frame(np.full((480, 640), 2.0), T)
    fuser = ObjectFuser()
    det = Detection((310.0, 230.0, 330.0, 250.0), 0.9, "box", "box")
    assert fuser.add_detection(frame, det)
    p, n, sigma = fuser.estimate("box")
    assert p == pytest.approx([2.0, 0.0, 1.0]) and n == 1
    assert sigma == pytest.approx(fuser.view_sigma_m(2.0))
    # And the camera-frame round trip agrees.
    assert tp(invert_transform(T), p)[2] == pytest.approx(2.0)
    fuser.reset("box")
    assert fuser.labels() == []
