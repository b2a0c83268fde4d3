"""The geometric grasp policy: close when the target's 3D points are inside the capture zone.

It also serves as the cross-check that vetoes a learned policy's "close" that geometry says is
impossible. Points come from the depth image inside the target's detection box, deprojected into
the camera frame and carried into the gripper frame (body FLU axes, origin at the grasp point).
"""

from __future__ import annotations

import math

import numpy as np

from dronevla_cli.config import GripperConfig
from dronevla_cli.geometry import invert_transform, make_transform, transform_points
from dronevla_cli.perception.localize import deproject, robust_box_depth
from dronevla_cli.types import Detection, Frame, GraspAction, GripperCommand


class GeometricGraspPolicy:
    """`GraspPolicy` from depth: the target's estimated centre against the gripper's capture zone."""

    def __init__(self, gripper: GripperConfig, T_body_cam: np.ndarray, margin_m: float = 0.012):  # noqa: N803
        self.zone = gripper.capture_zone
        # Close only this far inside the zone: the depth-based centre estimate is good to about 1 cm.
        self.margin_m = margin_m
        T_body_gripper = make_transform(np.eye(3), np.asarray(gripper.offset_m, dtype=float))  # noqa: N806
        self.T_gripper_cam = invert_transform(T_body_gripper) @ T_body_cam  # noqa: N815

    def target_in_gripper(self, frame: Frame, detection: Detection) -> np.ndarray | None:
        """The target's centre in the gripper frame (3,), or None without usable depth.

        The median depth in the box is the object's visible front surface; half the box's metric
        width is added along the ray as a radius estimate, to aim at the centre.
        """
        depth = robust_box_depth(frame.depth_m, detection.box_xyxy, central_fraction=0.5)
        if depth is None:
            return None
        u, v = detection.center_px
        p_cam = deproject(u, v, depth, frame.intrinsics)
        x0, _, x1, _ = detection.box_xyxy
        radius = 0.5 * (x1 - x0) * depth / frame.intrinsics.fx
        p_cam = p_cam + min(radius, 0.08) * p_cam / np.linalg.norm(p_cam)
        return transform_points(self.T_gripper_cam, p_cam)

    def act_on(self, frame: Frame, detection: Detection | None) -> GraspAction:
        """Close when the target's centre is in the capture zone; open otherwise."""
        if detection is None:
            return GraspAction(GripperCommand.OPEN, 1.0, "target not in view")
        p = self.target_in_gripper(frame, detection)
        if p is None:
            return GraspAction(GripperCommand.OPEN, 1.0, "no depth on the target")
        lo, hi = self.zone.forward_m
        margins = (p[0] - lo, hi - p[0], self.zone.lateral_m - abs(p[1]), self.zone.vertical_m - abs(p[2]))
        margins = tuple(m - self.margin_m for m in margins)
        inside = min(margins) >= 0
        # Confidence grows with the distance from the zone's boundary (in units of 1 cm).
        confidence = 1.0 - math.exp(-abs(min(margins)) / 0.01)
        where = f"target at ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m in the gripper frame"
        return GraspAction(GripperCommand.CLOSE if inside else GripperCommand.OPEN, confidence, where)

    def act(self, frame: Frame, prompt: str, detection: Detection | None = None) -> GraspAction:
        """`GraspPolicy.act`: `prompt` names the target; `detection` is its box in this frame."""
        return self.act_on(frame, detection)
