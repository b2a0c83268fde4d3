"""MediaPipe Pose: the person's 33 keypoints from a real camera image, lifted to the world with depth.

    pose = MediaPipePose()                                  # the model bundled with mediapipe 0.10.x
    pose = MediaPipePose("models/pose_landmarker_full.task")  # or a Tasks PoseLandmarker bundle
    people = pose.estimate(frame)                           # [] or one HumanPose

Pixel keypoints come from MediaPipe's normalised image landmarks (pixel centres at integers, as
everywhere here). World keypoints: each keypoint inside the image with valid depth around it is
deprojected with the frame's intrinsics and moved to the world with `frame.T_world_cam`; the rest
take MediaPipe's metric world landmarks (hip-centred, camera-aligned axes) offset by the median
translation that maps those onto the depth-lifted ones. Then the facing direction is made
consistent with the face: a visible face means the person faces the camera, so when the shoulder
line says otherwise MediaPipe has swapped left and right (it does, seen from behind) and we swap
them back. `human.human_yaw` (the paper's formula) on the result gives the facing yaw;
`handover_side` the hand the person offers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dronevla_cli.geometry import transform_points, wrap_angle
from dronevla_cli.perception.errors import UnavailableError
from dronevla_cli.perception.human import human_yaw, torso_appearance, torso_center
from dronevla_cli.perception.localize import deproject
from dronevla_cli.types import LANDMARK_INDEX, POSE_LANDMARKS, Frame, HumanPose

FACE = ("nose", "left_eye", "right_eye")


def _mirror_index() -> np.ndarray:
    """Index permutation that swaps every left landmark with its right twin."""
    out = []
    for name in POSE_LANDMARKS:
        if "left" in name:
            out.append(LANDMARK_INDEX[name.replace("left", "right")])
        elif "right" in name:
            out.append(LANDMARK_INDEX[name.replace("right", "left")])
        else:
            out.append(LANDMARK_INDEX[name])
    return np.array(out)


MIRROR = _mirror_index()


def swap_sides(pose: HumanPose) -> HumanPose:
    """The same pose with every left and right keypoint exchanged."""
    return HumanPose(
        pose.t,
        pose.keypoints_px[MIRROR],
        pose.keypoints_world[MIRROR],
        pose.visibility[MIRROR],
        appearance=pose.appearance,
    )


def face_visible(pose: HumanPose, threshold: float = 0.5) -> bool:
    """Whether the face (nose and both eyes) is seen: the person faces the camera."""
    return all(pose.visible(name, threshold) for name in FACE)


def disambiguate_facing(
    pose: HumanPose, p_camera_world: np.ndarray, threshold: float = 0.5, min_cos: float = 0.25
) -> tuple[HumanPose, bool]:
    """(pose, swapped): left and right exchanged when the shoulder line contradicts the face.

    With the face visible the facing yaw must point towards the camera, without it away; a pose
    seen side-on (|cos| of the angle between facing and the camera direction under `min_cos`) is
    left as it is, its sides being the better evidence there.
    """
    yaw = human_yaw(pose, threshold)
    centre = torso_center(pose, threshold)
    if yaw is None or centre is None:
        return pose, False
    to_cam = np.asarray(p_camera_world, dtype=float)[:2] - centre[0][:2]
    if float(np.hypot(*to_cam)) < 1e-6:
        return pose, False
    c = math.cos(float(wrap_angle(yaw - math.atan2(to_cam[1], to_cam[0]))))
    toward = face_visible(pose, threshold)
    if (toward and c < -min_cos) or (not toward and c > min_cos):
        return swap_sides(pose), True
    return pose, False


def handover_side(pose: HumanPose, threshold: float = 0.5, min_margin_m: float = 0.05) -> str | None:
    """ "left" or "right": the hand the person holds out (further forward and higher); None if unclear.

    The paper's "hand position estimate to determine handover side preference": a hand reaching
    towards the drone is in front of the body and raised, so each visible wrist scores its
    distance along the facing direction plus its height above the shoulder line.
    """
    yaw = human_yaw(pose, threshold)
    if yaw is None:
        return None
    facing = np.array([math.cos(yaw), math.sin(yaw)])
    scores = {}
    for side in ("left", "right"):
        wrist, shoulder = f"{side}_wrist", f"{side}_shoulder"
        if pose.visible(wrist, threshold) and pose.visible(shoulder, threshold):
            d = pose.world(wrist) - pose.world(shoulder)
            scores[side] = float(d[:2] @ facing) + float(d[2])
    if len(scores) == 1:
        return next(iter(scores))
    if len(scores) == 2 and abs(scores["left"] - scores["right"]) >= min_margin_m:
        return max(scores, key=scores.__getitem__)
    return None


def _depth_at(depth_m: np.ndarray, u: np.ndarray, v: np.ndarray, r: int) -> np.ndarray:
    """Median valid depth in a (2r+1)^2 window around each pixel; NaN outside the image or without depth."""
    h, w = depth_m.shape[:2]
    out = np.full(len(u), np.nan)
    for i, (x, y) in enumerate(zip(u, v, strict=True)):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        c, rr = int(round(x)), int(round(y))
        if not (0 <= c < w and 0 <= rr < h):
            continue
        patch = np.asarray(depth_m[max(rr - r, 0) : rr + r + 1, max(c - r, 0) : c + r + 1], dtype=float)
        valid = patch[np.isfinite(patch) & (patch > 0.0)]
        if valid.size:
            out[i] = float(np.median(valid))
    return out


class MediaPipePose:
    """`PoseEstimator` on MediaPipe: the legacy `solutions.pose` model, or a Tasks `.task` bundle."""

    def __init__(
        self,
        model_path: str | None = None,
        model_complexity: int = 1,
        min_detection_confidence: float = 0.5,
        static_image_mode: bool = False,
        depth_window_px: int = 2,
        visibility_threshold: float = 0.5,
        num_poses: int = 2,
    ) -> None:
        """`num_poses`: how many people the Tasks model looks for (a bystander beside the person who asks);
        the legacy bundled model finds one."""
        path = Path(model_path).expanduser() if model_path else None
        if path is not None and not path.is_file():  # before the import: a wrong path fails at once
            raise UnavailableError(
                f"MediaPipe pose model {path} not found: download pose_landmarker_full.task from "
                "https://developers.google.com/mediapipe/solutions/vision/pose_landmarker into models/ "
                "and pass --pose-model models/pose_landmarker_full.task (or leave it out: bundled model)"
            )
        try:
            import mediapipe as mp
        except ImportError:
            raise UnavailableError(
                "MediaPipe Pose needs mediapipe: pip install 'dronevla[perception]'"
            ) from None
        self.depth_window_px = depth_window_px
        self.visibility_threshold = visibility_threshold
        self.last_swapped = False
        self._tasks = None
        self._legacy = None
        if path is not None:
            vision = mp.tasks.vision
            options = vision.PoseLandmarkerOptions(
                base_options=mp.tasks.BaseOptions(model_asset_path=str(path)),
                running_mode=vision.RunningMode.IMAGE,
                num_poses=num_poses,
                min_pose_detection_confidence=min_detection_confidence,
            )
            try:
                self._tasks = vision.PoseLandmarker.create_from_options(options)
            except (RuntimeError, ValueError) as exc:
                raise UnavailableError(f"MediaPipe cannot load {path}: {exc}") from None
        else:
            solutions = getattr(mp, "solutions", None)
            if solutions is None or not hasattr(solutions, "pose"):
                raise UnavailableError(
                    f"mediapipe {getattr(mp, '__version__', '?')} has no bundled pose model (1.x ships only "
                    "the Tasks API): install mediapipe==0.10.14 or pass a .task model with --pose-model"
                )
            self._legacy = solutions.pose.Pose(
                static_image_mode=static_image_mode,
                model_complexity=model_complexity,
                min_detection_confidence=min_detection_confidence,
            )

    def _landmarks(self, rgb: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per person found: (image (33, 4) x, y normalised, z, visibility; world (33, 3) metres)."""
        rgb = np.ascontiguousarray(rgb)
        if self._legacy is not None:
            res = self._legacy.process(rgb)
            if res.pose_landmarks is None:
                return []
            image = [(p.x, p.y, p.z, p.visibility) for p in res.pose_landmarks.landmark]
            world = [(p.x, p.y, p.z) for p in res.pose_world_landmarks.landmark]
            return [(np.array(image, dtype=float), np.array(world, dtype=float))]
        import mediapipe as mp

        res = self._tasks.detect(mp.Image(image_format=mp.ImageFormat.SRGB, data=rgb))
        return [
            (np.array([(p.x, p.y, p.z, p.visibility or 0.0) for p in lm], dtype=float),
             np.array([(p.x, p.y, p.z) for p in wl], dtype=float))
            for lm, wl in zip(res.pose_landmarks or [], res.pose_world_landmarks or [], strict=True)
        ]  # fmt: skip

    def estimate(self, frame: Frame) -> list[HumanPose]:
        """Every person in `frame` (up to `num_poses`), with world keypoints from the frame's depth and pose;
        `last_swapped` says whether the last of them had its sides swapped."""
        poses = [self._pose(frame, image, world_lm) for image, world_lm in self._landmarks(frame.rgb)]
        return [p for p in poses if p is not None]

    def _pose(self, frame: Frame, image: np.ndarray, world_lm: np.ndarray) -> HumanPose | None:
        h, w = frame.rgb.shape[:2]
        px = np.stack([image[:, 0] * w - 0.5, image[:, 1] * h - 0.5], axis=1)
        visibility = np.clip(image[:, 3], 0.0, 1.0)
        z = _depth_at(frame.depth_m, px[:, 0], px[:, 1], self.depth_window_px)
        p_cam = deproject(px[:, 0], px[:, 1], np.nan_to_num(z, nan=1.0), frame.intrinsics)
        lifted = np.isfinite(z)
        anchor = lifted & (visibility >= self.visibility_threshold)
        if anchor.sum() >= 2:
            # MediaPipe's world landmarks are camera-aligned metres about the hips: one translation
            # puts them where the depth says the body is, for the keypoints that have no depth.
            offset = np.median(p_cam[anchor] - world_lm[anchor], axis=0)
            p_cam = np.where(lifted[:, None], p_cam, world_lm + offset)
        elif not lifted.any():
            return None  # no depth on the person at all: no world position to give
        else:
            p_cam = np.where(lifted[:, None], p_cam, np.nan)
        pose = HumanPose(
            frame.t,
            px,
            transform_points(frame.T_world_cam, p_cam),
            visibility,
            appearance=torso_appearance(frame.rgb, px, visibility, frame.depth_m, self.visibility_threshold),
        )
        pose, self.last_swapped = disambiguate_facing(
            pose, frame.T_world_cam[:3, 3], self.visibility_threshold
        )
        return pose

    def close(self) -> None:
        """Release MediaPipe's graph."""
        for model in (self._legacy, self._tasks):
            if model is not None:
                model.close()
        self._legacy = self._tasks = None

    def __enter__(self) -> MediaPipePose:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
