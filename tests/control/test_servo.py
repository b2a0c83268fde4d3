# ruff: noqa: N803, N806 - transforms and matrices keep their conventional names (T_world_cam, R, K)
import math

import numpy as np
import pytest

from dronevla_cli.control.ibvs import ibvs_error_px, ibvs_velocity, interaction_matrix, normalized_coords
from dronevla_cli.control.pbvs import pbvs_velocity
from dronevla_cli.geometry import (
    camera_mount_transform,
    invert_transform,
    make_transform,
    rotmat_from_rpy,
    transform_points,
)
from dronevla_cli.perception.localize import project
from dronevla_cli.types import CameraIntrinsics

K = CameraIntrinsics(320, 240, 250.0, 250.0, 160.0, 120.0)


# ---- PBVS -------------------------------------------------------------------------------------


def test_pbvs_proportional_when_small():
    v, r = pbvs_velocity([0, 0, 1], 0.0, [0.1, -0.2, 1.05], 0.1, gain=1.0, yaw_gain=1.5)
    assert v == pytest.approx([0.1, -0.2, 0.05])
    assert r == pytest.approx(0.15)


def test_pbvs_saturation_preserves_direction():
    v, _ = pbvs_velocity([0, 0, 0], 0.0, [3.0, 4.0, 0.0], 0.0, max_speed_m_s=0.5)
    assert np.linalg.norm(v) == pytest.approx(0.5)
    assert v == pytest.approx([0.3, 0.4, 0.0])


def test_pbvs_yaw_short_way_and_clipped():
    _, r = pbvs_velocity([0, 0, 0], 3.0, [0, 0, 0], -3.0)  # 0.28 rad counter-clockwise, not 6 rad back
    assert r == pytest.approx(1.5 * (2 * math.pi - 6.0))
    _, r = pbvs_velocity([0, 0, 0], 0.0, [0, 0, 0], -2.0, max_yaw_rate=0.8)
    assert r == pytest.approx(-0.8)


def test_pbvs_converges_in_closed_loop():
    p, yaw = np.zeros(3), 0.0
    target, yaw_target = np.array([2.0, -1.0, 1.5]), 2.0
    for _ in range(400):
        v, r = pbvs_velocity(p, yaw, target, yaw_target)
        p, yaw = p + 0.05 * v, yaw + 0.05 * r
    assert p == pytest.approx(target, abs=1e-3) and yaw == pytest.approx(yaw_target, abs=1e-3)


# ---- IBVS -------------------------------------------------------------------------------------

# A torso-sized square of features (shoulders and hips) facing -x, 1.2 m up.
TARGET_POINTS = np.array([[0.0, 0.2, 1.45], [0.0, -0.2, 1.45], [0.0, 0.12, 0.95], [0.0, -0.12, 0.95]])


PITCH_DOWN = math.radians(10)


def camera_pose(p_world, yaw, pitch_down=PITCH_DOWN):
    T_world_body = make_transform(rotmat_from_rpy(0, 0, yaw), p_world)
    return T_world_body @ camera_mount_transform([0, 0, 0], pitch_down)


def observe(T_world_cam, points=TARGET_POINTS):
    p_cam = transform_points(invert_transform(T_world_cam), points)
    return project(p_cam, K), p_cam[:, 2]


def test_error_px():
    e = ibvs_error_px([[10, 20], [30, 40]], [[11, 18], [30, 40]])
    assert e.shape == (2, 2) and e.tolist() == [[-1, 2], [0, 0]]


def test_interaction_matrix_matches_numerical_derivative():
    # Move the camera a little along each DOF and compare the feature motion with L.
    T = camera_pose([-1.5, 0.1, 1.3], 0.05)
    p_cam = transform_points(invert_transform(T), TARGET_POINTS)
    xy = p_cam[:, :2] / p_cam[:, 2:]
    L = interaction_matrix(xy, p_cam[:, 2])
    eps = 1e-6
    for k in range(6):
        twist = np.zeros(6)
        twist[k] = eps
        # A camera displacement (v, w) moves points by -(v + w x p) in the camera frame.
        p_new = p_cam - twist[:3] - np.cross(twist[3:], p_cam)
        xy_new = p_new[:, :2] / p_new[:, 2:]
        assert np.allclose((xy_new - xy).reshape(-1) / eps, L[:, k], atol=1e-4)


def simulate_ibvs(p0, yaw0, p_goal, yaw_goal, steps=80, dt=0.1, **kw):
    s_star, _ = observe(camera_pose(p_goal, yaw_goal))
    p, yaw = np.array(p0, dtype=float), float(yaw0)
    errors = []
    for _ in range(steps):
        T = camera_pose(p, yaw)
        s, z = observe(T)
        errors.append(float(np.linalg.norm(ibvs_error_px(s, s_star))))
        v, r = ibvs_velocity(s, s_star, z, K, T, **kw)
        p, yaw = p + dt * v, yaw + dt * r
    return np.array(errors), p, yaw


def test_ibvs_error_decreases_monotonically_to_zero():
    errors, p, yaw = simulate_ibvs([-1.7, 0.3, 1.0], 0.15, [-1.0, 0.0, 1.2], 0.0, gain=0.5)
    assert errors[0] > 20.0  # a real offset in pixels to begin with
    assert np.all(np.diff(errors) < 0.0)
    assert errors[-1] < 0.05 * errors[0]
    assert p == pytest.approx([-1.0, 0.0, 1.2], abs=0.03)
    assert yaw == pytest.approx(0.0, abs=0.02)


def test_ibvs_saturates_speed_and_keeps_decreasing():
    errors, *_ = simulate_ibvs(
        [-2.5, 0.6, 0.8], 0.3, [-1.0, 0.0, 1.2], 0.0, steps=150, gain=2.0, max_speed_m_s=0.3
    )
    assert np.all(np.diff(errors) < 0.0)
    assert errors[-1] < 0.05 * errors[0]
    T = camera_pose([-2.5, 0.6, 0.8], 0.3)
    s, z = observe(T)
    s_star, _ = observe(camera_pose([-1.0, 0.0, 1.2], 0.0))
    v, r = ibvs_velocity(s, s_star, z, K, T, gain=2.0, max_speed_m_s=0.3, max_yaw_rate=0.5)
    assert np.linalg.norm(v) <= 0.3 + 1e-9 and abs(r) <= 0.5 + 1e-9


def test_ibvs_translation_only():
    errors, p, _ = simulate_ibvs([-1.3, 0.25, 1.1], 0.0, [-1.0, 0.0, 1.2], 0.0, use_yaw=False)
    assert np.all(np.diff(errors) < 0.0) and errors[-1] < 0.05 * errors[0]
    T = camera_pose(p, 0.0)
    s, z = observe(T)
    _, r = ibvs_velocity(s, s + 5.0, z, K, T, use_yaw=False)
    assert r == 0.0


def test_ibvs_single_point_moves_the_right_way():
    # Camera level facing +x; the feature is right of the desired pixel: move right (-y in the world).
    T = camera_pose([0, 0, 1], 0.0, pitch_down=0.0)
    v, _ = ibvs_velocity([[200.0, 120.0]], [[160.0, 120.0]], [2.0], K, T, use_yaw=False)
    # Mostly sideways; a little backwards too, since backing off also pulls an off-centre point in.
    assert v[1] < 0 and abs(v[2]) < 1e-9 and -0.2 * abs(v[1]) < v[0] < 0.0
    assert normalized_coords([[200.0, 120.0]], K).tolist() == [[0.16, 0.0]]


def test_ibvs_rejects_bad_depth():
    T = camera_pose([0, 0, 1], 0.0)
    with pytest.raises(ValueError, match="depth"):
        ibvs_velocity([[200.0, 120.0]], [[160.0, 120.0]], [0.0], K, T)
