# ruff: noqa: N803, N806 - transforms and matrices keep their conventional names (T_world_cam, R, K)
import math

import numpy as np
import pytest

from dronevla_cli.geometry import (
    camera_mount_transform,
    enu_to_ned,
    invert_transform,
    make_transform,
    ned_to_enu,
    quat_conjugate,
    quat_enu_flu_to_ned_frd,
    quat_from_yaw,
    quat_multiply,
    quat_ned_frd_to_enu_flu,
    quat_rotate,
    quat_to_rotmat,
    rotmat_from_rpy,
    rotmat_to_quat,
    rpy_from_rotmat,
    transform_from_pose,
    transform_points,
    wrap_angle,
    yaw_enu_to_ned,
    yaw_from_quat,
    yaw_ned_to_enu,
)

PI = math.pi


def same_rotation(q1, q2, atol=1e-9):
    # q and -q are the same rotation.
    return np.allclose(q1, q2, atol=atol) or np.allclose(q1, -np.asarray(q2), atol=atol)


def random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (PI, PI),
        (-PI, PI),
        (3 * PI, PI),
        (2 * PI, 0.0),
        (-0.5 * PI, -0.5 * PI),
        (1.5 * PI, -0.5 * PI),
    ],
)
def test_wrap_angle(a, expected):
    assert wrap_angle(a) == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_array_range():
    a = np.linspace(-20, 20, 1001)
    w = wrap_angle(a)
    assert np.all(w > -PI) and np.all(w <= PI)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))


def test_quat_multiply_composes_like_matrices():
    q1, q2 = random_quats(2)
    assert np.allclose(quat_to_rotmat(quat_multiply(q1, q2)), quat_to_rotmat(q1) @ quat_to_rotmat(q2))
    assert np.allclose(quat_multiply(q1, quat_conjugate(q1)), [1, 0, 0, 0])


def test_one_quaternion_is_computed_as_a_batch_of_them_to_the_bit():
    # quat_multiply and quat_to_rotmat take a fast path for one quaternion: the same sums, in order.
    scale = np.array([[1e-3], [1.0], [10.0], [1.0]]).repeat(125, 0)
    q = np.random.default_rng(2).normal(size=(500, 4)) * scale
    r = quat_to_rotmat(q)
    m = quat_multiply(q, q[::-1])
    for i in range(len(q)):
        assert np.array_equal(quat_to_rotmat(q[i]), r[i]) and np.array_equal(quat_to_rotmat(list(q[i])), r[i])
        assert np.array_equal(quat_multiply(q[i], q[-1 - i]), m[i])


def test_quat_yaw_hand_cases():
    q = quat_from_yaw(PI / 2)
    assert np.allclose(q, [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])
    # 90 deg about z takes east to north.
    assert np.allclose(quat_rotate(q, [1, 0, 0]), [0, 1, 0])
    assert yaw_from_quat(q) == pytest.approx(PI / 2)
    for yaw in np.linspace(-3.1, 3.1, 13):
        assert yaw_from_quat(quat_from_yaw(yaw)) == pytest.approx(yaw)


def test_rotmat_quat_round_trip_including_near_pi():
    for q in random_quats(50):
        assert same_rotation(rotmat_to_quat(quat_to_rotmat(q)), q)
    # 180 deg rotations, where the trace branch would divide by ~0.
    for axis in np.eye(3):
        q = np.r_[0.0, axis]
        assert same_rotation(rotmat_to_quat(quat_to_rotmat(q)), q)
    assert rotmat_to_quat(np.eye(3)) == pytest.approx([1, 0, 0, 0])


def test_rpy_hand_cases_and_round_trip():
    # Pitch about y: x axis goes towards -z for positive pitch.
    R = rotmat_from_rpy(0.0, PI / 2, 0.0)
    assert np.allclose(R @ [1, 0, 0], [0, 0, -1])
    R = rotmat_from_rpy(PI / 2, 0.0, 0.0)
    assert np.allclose(R @ [0, 1, 0], [0, 0, 1])
    rng = np.random.default_rng(1)
    for _ in range(50):
        rpy = rng.uniform([-PI, -1.5, -PI], [PI, 1.5, PI])
        R = rotmat_from_rpy(*rpy)
        assert np.allclose(rpy_from_rotmat(R), rpy)
        assert np.allclose(R.T @ R, np.eye(3))
        assert yaw_from_quat(rotmat_to_quat(R)) == pytest.approx(rpy[2])


def test_transforms():
    R = rotmat_from_rpy(0.1, -0.2, 0.7)
    T = make_transform(R, [1.0, 2.0, 3.0])
    pts = np.random.default_rng(2).normal(size=(10, 3))
    back = transform_points(invert_transform(T), transform_points(T, pts))
    assert np.allclose(back, pts)
    assert np.allclose(invert_transform(T) @ T, np.eye(4))
    assert transform_points(T, np.zeros(3)).shape == (3,)
    assert np.allclose(transform_points(T, np.zeros(3)), [1, 2, 3])
    q = rotmat_to_quat(R)
    assert np.allclose(transform_from_pose([1, 2, 3], q), T)


def test_enu_ned_vectors():
    assert np.allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert np.allclose(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    v = np.random.default_rng(3).normal(size=(5, 3))
    assert np.allclose(ned_to_enu(enu_to_ned(v)), v)


@pytest.mark.parametrize(
    ("yaw_enu", "yaw_ned"),
    [(PI / 2, 0.0), (0.0, PI / 2), (PI, -PI / 2), (-PI / 2, PI), (PI / 4, PI / 4), (3 * PI / 4, -PI / 4)],
)
def test_yaw_enu_ned(yaw_enu, yaw_ned):
    # ENU 90 deg = facing north = NED 0; ENU 0 = east = NED 90 deg; ENU 180 = west = NED -90.
    assert yaw_enu_to_ned(yaw_enu) == pytest.approx(yaw_ned, abs=1e-12)
    assert wrap_angle(yaw_ned_to_enu(yaw_ned) - yaw_enu) == pytest.approx(0.0, abs=1e-12)


def test_attitude_enu_flu_to_ned_frd_hand_cases():
    # Level, facing north (ENU yaw 90) -> NED/FRD identity.
    q = quat_enu_flu_to_ned_frd(quat_from_yaw(PI / 2))
    assert same_rotation(q, [1, 0, 0, 0])
    # Level, facing east (ENU yaw 0) -> NED yaw 90 deg.
    q = quat_enu_flu_to_ned_frd(quat_from_yaw(0.0))
    assert same_rotation(q, quat_from_yaw(PI / 2))
    # Any level heading maps like the yaw helper does.
    for yaw in np.linspace(-3, 3, 7):
        q = quat_enu_flu_to_ned_frd(quat_from_yaw(yaw))
        assert yaw_from_quat(q) == pytest.approx(yaw_enu_to_ned(yaw))


def test_attitude_conversion_maps_vectors_consistently():
    # A body-frame vector expressed in the world must agree whichever convention is used.
    for q_enu_flu in random_quats(20, seed=4):
        q_ned_frd = quat_enu_flu_to_ned_frd(q_enu_flu)
        v_flu = np.array([0.3, -0.4, 1.2])
        v_frd = np.array([v_flu[0], -v_flu[1], -v_flu[2]])
        assert np.allclose(enu_to_ned(quat_rotate(q_enu_flu, v_flu)), quat_rotate(q_ned_frd, v_frd))
        assert np.allclose(quat_ned_frd_to_enu_flu(q_ned_frd), q_enu_flu)


def test_camera_mount_level_and_pitched():
    T = camera_mount_transform([0.1, 0.0, -0.05], 0.0)
    R = T[:3, :3]
    assert np.allclose(R @ [0, 0, 1], [1, 0, 0])  # optical z = forward
    assert np.allclose(R @ [1, 0, 0], [0, -1, 0])  # optical x = right
    assert np.allclose(R @ [0, 1, 0], [0, 0, -1])  # optical y = down
    assert np.allclose(T[:3, 3], [0.1, 0.0, -0.05])
    assert np.linalg.det(R) == pytest.approx(1.0)
    R = camera_mount_transform([0, 0, 0], math.radians(30))[:3, :3]
    z_axis = R @ [0, 0, 1]
    assert np.allclose(z_axis, [math.cos(math.radians(30)), 0, -math.sin(math.radians(30))])
    assert np.allclose(R @ [1, 0, 0], [0, -1, 0])
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_the_one_geofence_of_a_world_and_mission(specs):
    """Every backend's fence: the room less the mission's margin, its top 0.5 m under the ceiling."""
    from dronevla_cli.geometry import Geofence

    _, world, mission = specs
    fence = Geofence.from_world(world, mission)
    half_x, half_y = world.room.size_m[0] / 2 - 0.4, world.room.size_m[1] / 2 - 0.4
    assert fence == Geofence(-half_x, half_x, -half_y, half_y, world.room.height_m - 0.5)
    assert fence.xy_box == (-half_x, half_x, -half_y, half_y)
    assert fence.contains_xy((half_x, -half_y)) and not fence.contains_xy((half_x + 1e-9, 0.0))
    assert not fence.contains_xy((half_x - 0.1, 0.0), inset_m=0.2) and fence.contains_xy((0.0, 0.0), 0.2)
    assert not fence.contains_xy((float("nan"), 0.0))
    clamped, moved = fence.clamp(np.array([9.0, 0.0, 9.0]))
    assert moved and clamped.tolist() == [half_x, 0.0, world.room.height_m - 0.5]
