"""Where the gripper must be to take an object off the table: the table's edges, grasp and pre-grasp poses.

    table = TableGeometry.from_world(world)
    n_xy = table.nearest_edges(p_obj_world[:2])[0][1]      # approach across the nearer long edge
    p_grasp_world, yaw_rad = grasp_pose(p_obj_world, n_xy, gripper_offset_m)
    p_pre_world = pre_grasp_position(p_grasp_world, n_xy)   # GRASP_STANDOFF_M back along the approach

The grasp pose puts the gripper's grasp point (`gripper_offset_m`, body frame: forward, left, up) on
the object, the drone facing it across the edge, i.e. heading against the edge's outward normal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dronevla_cli.config import WorldSpec

GRASP_STANDOFF_M = 0.25  # pre-grasp pose: this far back from the grasp pose, along the approach


@dataclass(frozen=True)
class TableGeometry:
    """The known room map: the table as an axis-aligned rectangle (x_min, x_max, y_min, y_max, top z)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    top_z: float

    @classmethod
    def from_world(cls, world: WorldSpec) -> TableGeometry:
        (cx, cy), (sx, sy) = world.table.center_m, world.table.size_m
        return cls(cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2, world.table.height_m)

    def nearest_edges(self, p_xy: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """(distance inside from the edge, outward normal) of the two long edges, nearest first.

        Objects are fetched across a long edge only: across a short one, near a corner, the drone
        would hover alongside the row of objects on the long edge and brush them with its rotors."""
        x, y = float(p_xy[0]), float(p_xy[1])
        if self.x_max - self.x_min >= self.y_max - self.y_min:
            edges = [(y - self.y_min, np.array([0.0, -1.0])), (self.y_max - y, np.array([0.0, 1.0]))]
        else:
            edges = [(x - self.x_min, np.array([-1.0, 0.0])), (self.x_max - x, np.array([1.0, 0.0]))]
        return sorted(edges, key=lambda e: e[0])


def grasp_pose(
    p_obj_world: np.ndarray, n_xy: np.ndarray, gripper_offset_m: Sequence[float]
) -> tuple[np.ndarray, float]:
    """(drone position (3,), yaw rad) that puts the grasp point on the object, approaching along -n_xy."""
    g = gripper_offset_m
    p = np.array([p_obj_world[0] + n_xy[0] * g[0], p_obj_world[1] + n_xy[1] * g[0], p_obj_world[2] - g[2]])
    return p, math.atan2(-n_xy[1], -n_xy[0])


def pre_grasp_position(
    p_grasp_world: np.ndarray, n_xy: np.ndarray, standoff_m: float = GRASP_STANDOFF_M
) -> np.ndarray:
    """The pre-grasp position: `standoff_m` back from the grasp pose along the edge's outward normal."""
    p = p_grasp_world.copy()
    p[:2] += n_xy * standoff_m
    return np.asarray(p, dtype=float)


def camera_to_gripper(T_body_cam: np.ndarray, gripper_offset_m: Sequence[float]) -> np.ndarray:  # noqa: N803
    """T_cam_gripper (4, 4): the grasp point's frame (body axes, at the gripper offset) in camera frame."""
    T_body_gripper = np.eye(4)  # noqa: N806
    T_body_gripper[:3, 3] = gripper_offset_m
    return np.asarray(np.linalg.inv(T_body_cam) @ T_body_gripper, dtype=float)
