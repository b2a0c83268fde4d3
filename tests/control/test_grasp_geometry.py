"""The grasp pose puts the grasp point on the object, facing it across the nearer long table edge."""

import math

import numpy as np

from dronevla_cli.control.grasp_geometry import (
    GRASP_STANDOFF_M,
    TableGeometry,
    camera_to_gripper,
    grasp_pose,
    pre_grasp_position,
)

TABLE = TableGeometry(x_min=-0.6, x_max=0.6, y_min=-0.4, y_max=0.4, top_z=0.75)  # long along x


def test_the_nearer_long_edge_is_chosen_never_a_short_one():
    (d, n), _ = TABLE.nearest_edges(np.array([0.55, -0.3]))  # 5 cm from the short edge, 10 cm from y_min
    assert math.isclose(d, 0.1) and n.tolist() == [0.0, -1.0]
    (_, n), _ = TABLE.nearest_edges(np.array([0.0, 0.35]))
    assert n.tolist() == [0.0, 1.0]


def test_grasp_and_pre_grasp_poses_from_the_gripper_offset():
    offset_m = (0.25, 0.0, -0.1)  # grasp point 25 cm ahead of and 10 cm below the body origin
    p, yaw = grasp_pose(np.array([0.2, -0.3, 0.8]), np.array([0.0, -1.0]), offset_m)
    np.testing.assert_allclose(p, [0.2, -0.55, 0.9])
    assert math.isclose(yaw, math.pi / 2)  # facing +y, across the y_min edge towards the object
    body_forward = np.array([math.cos(yaw), math.sin(yaw)])
    np.testing.assert_allclose(p[:2] + body_forward * offset_m[0], [0.2, -0.3], atol=1e-12)
    pre = pre_grasp_position(p, np.array([0.0, -1.0]))
    np.testing.assert_allclose(pre, [0.2, -0.55 - GRASP_STANDOFF_M, 0.9])
    assert pre is not p and p[1] == -0.55  # the grasp pose itself is left as it was


def test_camera_to_gripper_is_the_offset_seen_from_the_camera():
    T_body_cam = np.eye(4)  # noqa: N806
    T_body_cam[:3, 3] = [0.1, 0.0, 0.05]
    T = camera_to_gripper(T_body_cam, (0.25, 0.0, -0.1))  # noqa: N806
    np.testing.assert_allclose(T[:3, 3], [0.15, 0.0, -0.15])
