"""Frozen data types that cross component boundaries.

Units are SI; the world frame is ENU (x east, y north, z up), the body frame FLU and the camera
frame optical (x right, y down, z forward). Arrays are numpy float64 unless named otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a (depth-aligned) colour image, in pixels.

    `distortion` names a librealsense lens model ("none", "brown_conrady", "inverse_brown_conrady",
    "modified_brown_conrady") and `coeffs` its (k1, k2, p1, p2, k3); see `cameras/distortion.py`.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: str = "none"
    coeffs: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the conventional name of the matrix
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class ObjectInfo:
    """What a detector may know about a named object class: used to match open-vocabulary queries."""

    name: str  # unique instance name, e.g. "red_cup"
    category: str  # e.g. "cup"
    color: str | None = None  # e.g. "red"
    synonyms: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Frame:
    """One RGB-D camera frame with the camera pose at its timestamp.

    `segmentation` (sim only) holds, per pixel, the index into `objects` of the object seen there,
    or -1; real cameras leave both empty.
    """

    t: float
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32 metres along the optical axis; 0 where invalid
    intrinsics: CameraIntrinsics
    T_world_cam: np.ndarray  # (4, 4)  # noqa: N815 - transform naming convention T_<to>_<from>
    segmentation: np.ndarray | None = None  # (H, W) int32
    objects: tuple[ObjectInfo, ...] = ()
    # Which pixels show the person (sim only): used by the sim pose estimator's occlusion test.
    person_mask: np.ndarray | None = None


@dataclass(frozen=True)
class Detection:
    """An open-vocabulary detection: pixel box (x0, y0, x1, y1), score in [0, 1]."""

    box_xyxy: tuple[float, float, float, float]
    score: float
    label: str  # what the detector calls it, e.g. "red_cup"
    query: str  # the query it answers, e.g. "red cup"

    @property
    def center_px(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box_xyxy
        return (0.5 * (x0 + x1), 0.5 * (y0 + y1))


# The 33-landmark MediaPipe Pose layout, by index.
POSE_LANDMARKS: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
    "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel", "right_heel",
    "left_foot_index", "right_foot_index",
)  # fmt: skip
LANDMARK_INDEX: dict[str, int] = {name: i for i, name in enumerate(POSE_LANDMARKS)}


@dataclass(frozen=True, eq=False)
class HumanPose:
    """A person seen in one frame: 33 MediaPipe-layout keypoints.

    `keypoints_px` are pixel coordinates (NaN where not projected), `keypoints_world` ENU metres,
    `visibility` in [0, 1].
    """

    t: float
    keypoints_px: np.ndarray  # (33, 2)
    keypoints_world: np.ndarray  # (33, 3)
    visibility: np.ndarray  # (33,)
    # A colour signature of the torso's pixels (perception.human.torso_appearance): tells people apart.
    appearance: np.ndarray | None = None

    def world(self, name: str) -> np.ndarray:
        return self.keypoints_world[LANDMARK_INDEX[name]]

    def px(self, name: str) -> np.ndarray:
        return self.keypoints_px[LANDMARK_INDEX[name]]

    def visible(self, name: str, threshold: float = 0.5) -> bool:
        return bool(self.visibility[LANDMARK_INDEX[name]] >= threshold)


class GripperCommand(StrEnum):
    OPEN = "open"
    CLOSE = "close"


@dataclass(frozen=True)
class GraspAction:
    """What a GraspPolicy decided, and how sure it is (0..1)."""

    command: GripperCommand
    confidence: float
    reason: str = ""
    details: dict = field(default_factory=dict, hash=False)  # what a combined policy weighed; logged as is


@dataclass(frozen=True, eq=False)
class Telemetry:
    """What a vehicle reports about itself."""

    t: float
    p_world: np.ndarray  # (3,) m
    v_world: np.ndarray  # (3,) m/s
    q_world_body: np.ndarray  # (4,) w, x, y, z
    yaw_rad: float
    armed: bool
    mode: str
    landed: bool
    battery_frac: float  # remaining charge, 0..1
    link_age_s: float  # time since the last message from the vehicle
    gripper_closed: bool
    holding_object: str | None = None  # sim ground truth where known; None on real vehicles
    gripper_gap_m: float | None = None  # finger position feedback: the gap between the fingers


@dataclass(frozen=True, eq=False)
class Setpoint:
    """A position (and optional feed-forward velocity) target with a heading, world frame."""

    p_world: np.ndarray
    yaw_rad: float
    v_world: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True, eq=False)
class Path:
    """A smoothed world-frame polyline (N, 3) for one leg of the mission."""

    leg: str
    waypoints: np.ndarray
    cost_m: float = 0.0

    @property
    def length_m(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)))


class TaskKind(StrEnum):
    FETCH_TO_PERSON = "fetch_to_person"
    FETCH_TO_PLACE = "fetch_to_place"
    SURVEY = "survey"


@dataclass(frozen=True)
class Task:
    """What the operator asked for, parsed from the prompt."""

    kind: TaskKind
    target_query: str | None  # e.g. "red cup"; None for a survey
    place: str | None = None  # named place for FETCH_TO_PLACE, e.g. "dropzone"
    prompt: str = ""
