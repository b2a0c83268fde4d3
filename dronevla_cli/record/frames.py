"""The coordinate frames of a mission log: world -> base_link (the pose) -> camera, gripper (the platform).

    from dronevla_cli.record.frames import mount_transforms
    T_base = mount_transforms(log.metadata["platform"])  # {"camera": 4x4, "gripper": 4x4}

The world is ENU-like (z up), base_link is the body (FLU), `camera` is the optical frame the images'
`frame_id` names (x right, y down, z forward), `gripper` is the grasp point (body axes).
"""

from __future__ import annotations

import math

import numpy as np

from dronevla_cli.geometry import camera_mount_transform, make_transform

WORLD_FRAME = "world"
BASE_FRAME = "base_link"
CAMERA_FRAME = "camera"  # the frame_id the recorder gives images
GRIPPER_FRAME = "gripper"


def mount_transforms(platform: dict) -> dict[str, np.ndarray]:
    """T_base_child of the camera (optical) and the gripper's grasp point, from the logged platform."""
    mount = platform["camera"]["mount"]
    T_base_cam = camera_mount_transform(mount["offset_m"], math.radians(mount["pitch_down_deg"]))  # noqa: N806
    T_base_grip = make_transform(np.eye(3), platform["gripper"]["offset_m"])  # noqa: N806
    return {CAMERA_FRAME: T_base_cam, GRIPPER_FRAME: T_base_grip}
