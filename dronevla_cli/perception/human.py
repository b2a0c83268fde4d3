"""Human orientation, the handover pose (paper, "Human-Centric Handover Controller"), sim pose estimator.

    >>> import numpy as np
    >>> facing = human_yaw_from_shoulders(np.array([0.0, 0.2, 1.4]), np.array([0.0, -0.2, 1.4]))
    >>> p, drone_yaw = handover_pose(np.array([1.0, 2.0]), facing, 0.7, 1.2)
    >>> p.round(3).tolist(), round(drone_yaw, 3)
    ([1.7, 2.0, 1.2], 3.142)

Angles are ENU yaw: 0 = east (+x), counter-clockwise positive, in (-pi, pi].
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import ArrayLike

from dronevla_cli.config.realism_perception import PoseRealism
from dronevla_cli.geometry import invert_transform, transform_points, wrap_angle
from dronevla_cli.perception.localize import deproject, project
from dronevla_cli.types import LANDMARK_INDEX, POSE_LANDMARKS, Frame, HumanPose

_TORSO = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
BODY_DEPTH_SPAN_M = 0.35  # a person's keypoints lie within this of their median depth (arms out: ~0.6 m span)


def human_yaw_from_shoulders(p_left_shoulder: ArrayLike, p_right_shoulder: ArrayLike) -> float:
    """The person's FACING yaw (rad, ENU) from the world positions of their shoulders.

    The paper computes v_torso = p_right - p_left and theta = atan2(v_y, v_x): that is the
    direction of the shoulder line, pointing to the person's right. "The perpendicular direction to
    the torso indicates the person's facing direction": their right is their facing direction
    turned clockwise by 90 deg, so facing = theta + pi/2. Example: a person facing +x (east) has
    the left shoulder at +y, v = (0, -w), theta = -pi/2 and facing 0. "Left" and "right" are the
    person's own (anatomical), as MediaPipe labels them. Height (z) is ignored.
    """
    v = np.asarray(p_right_shoulder, dtype=float) - np.asarray(p_left_shoulder, dtype=float)
    theta = math.atan2(v[1], v[0])
    return float(wrap_angle(theta + 0.5 * math.pi))


def human_yaw(pose: HumanPose, threshold: float = 0.5) -> float | None:
    """Facing yaw (rad, ENU) of a pose from its shoulder line, averaged with the hip line if visible.

    The hips steady the estimate when the person turns their shoulders (reaching out for the
    object). Returns None when neither pair is fully visible.
    """
    lines = []
    for left, right in (("left_shoulder", "right_shoulder"), ("left_hip", "right_hip")):
        if pose.visible(left, threshold) and pose.visible(right, threshold):
            v = pose.world(right) - pose.world(left)
            norm = math.hypot(v[0], v[1])
            if norm > 1e-6:
                lines.append(v[:2] / norm)
    if not lines:
        return None
    v_mean = np.mean(lines, axis=0)
    return float(wrap_angle(math.atan2(v_mean[1], v_mean[0]) + 0.5 * math.pi))


# Joint-centre widths of a body line (MediaPipe's shoulder and hip landmarks; the sim's skeleton: 0.40 m and
# 0.19 m). A line whose span across the camera's view is under FACING_SQUARE_COS of its width is seen side-on.
BODY_LINE_WIDTH_M = {"shoulder": 0.38, "hip": 0.19}
FACING_SQUARE_COS = 0.5  # within 60 deg of straight on (front or back)


def facing_seen_square(
    pose: HumanPose, p_camera_xy: ArrayLike, threshold: float = 0.5, hidden_placed: bool = False
) -> tuple[float | None, bool]:
    """(facing yaw, square): the facing from the body lines the camera sees square on, or, when it sees none
    so (side-on), from every visible line with `square` False; with no line fully visible and
    `hidden_placed` (the estimator placed hidden joints by the skeleton's shape), from the lines with one
    joint seen, also with `square` False.

    Side-on, a line's run along the viewing ray comes from the depth alone, and the far joint's pixel shows
    the near side's surface (up to the body's depth nearer than the joint): that run shrinks or flips and the
    facing turns toward the camera or reverses. Its span across the ray comes from the pixels: that tells
    how square the view is."""
    cam = np.asarray(p_camera_xy, dtype=float)[:2]
    square, seen, half_seen = [], [], []
    for line, width_m in BODY_LINE_WIDTH_M.items():
        left, right = f"left_{line}", f"right_{line}"
        n_seen = int(pose.visible(left, threshold)) + int(pose.visible(right, threshold))
        v = (pose.world(right) - pose.world(left))[:2]
        norm = math.hypot(v[0], v[1])
        if n_seen == 0 or not np.isfinite(norm) or norm <= 1e-6:
            continue
        if n_seen == 1:
            half_seen.append(v / norm)
            continue
        ray = 0.5 * (pose.world(right) + pose.world(left))[:2] - cam
        ray = ray / max(math.hypot(ray[0], ray[1]), 1e-6)
        seen.append(v / norm)
        if abs(float(v[0] * ray[1] - v[1] * ray[0])) >= FACING_SQUARE_COS * width_m:
            square.append(v / norm)
    lines = square or seen or (half_seen if hidden_placed else [])
    if not lines:
        return None, False
    v_mean = np.mean(lines, axis=0)
    return float(wrap_angle(math.atan2(v_mean[1], v_mean[0]) + 0.5 * math.pi)), bool(square)


def whole_torso_center(pose: HumanPose, threshold: float = 0.5) -> tuple[np.ndarray, np.ndarray] | None:
    """Like `torso_center`, but the mean of all four torso joints when at least one is visible and all four
    have a world position: a half-hidden torso's visible joints lie to one side of the body's axis (a lone
    shoulder is 0.2 m off it); an estimator that places hidden joints by the skeleton's shape centres it."""
    idx = [LANDMARK_INDEX[n] for n in _TORSO]
    world = pose.keypoints_world[idx]
    if not any(pose.visible(n, threshold) for n in _TORSO) or not np.all(np.isfinite(world)):
        return torso_center(pose, threshold)
    px = pose.keypoints_px[idx]
    px = px[np.all(np.isfinite(px), axis=1)]
    return world.mean(axis=0), (px.mean(axis=0) if len(px) else np.full(2, np.nan))


def handover_pose(
    p_human_xy: ArrayLike,
    facing_yaw: float,
    distance_m: float,
    chest_height_m: float,
    ground_z_m: float = 0.0,
) -> tuple[np.ndarray, float]:
    """Handover position (3,) in the world and the drone's yaw for it.

    The paper's p_handover = p_human + d [cos(theta + pi), sin(theta + pi), 0] + [0, 0, h_chest]
    puts the drone in FRONT of the person and FACING them only if theta there is the drone's
    heading, which is the person's facing turned around: drone_yaw = facing + pi. The point is
    therefore at `distance_m` along the person's facing direction, at `chest_height_m` above the
    ground (`ground_z_m`, the floor's world z). Only x, y of `p_human_xy` are used.
    """
    p = np.asarray(p_human_xy, dtype=float)
    drone_yaw = float(wrap_angle(facing_yaw + math.pi))
    heading = drone_yaw + math.pi  # == facing_yaw: the paper's (theta + pi)
    p_handover = np.array(
        [
            p[0] + distance_m * math.cos(heading),
            p[1] + distance_m * math.sin(heading),
            ground_z_m + chest_height_m,
        ]
    )
    return p_handover, drone_yaw


def torso_center(pose: HumanPose, threshold: float = 0.5) -> tuple[np.ndarray, np.ndarray] | None:
    """(p_world (3,), px (2,)): mean of the visible shoulders and hips; None if none is visible."""
    idx = [LANDMARK_INDEX[n] for n in _TORSO if pose.visible(n, threshold)]
    if not idx:
        return None
    px = pose.keypoints_px[idx]
    px = px[np.all(np.isfinite(px), axis=1)]
    center_px = px.mean(axis=0) if len(px) else np.full(2, np.nan)
    return pose.keypoints_world[idx].mean(axis=0), center_px


def depth_at_pixels(depth_m: np.ndarray, uv: np.ndarray, radius_px: int = 2) -> np.ndarray:
    """(n,) median valid depth in a (2r+1)^2 window around each pixel of `uv` (n, 2); NaN where none.

    All windows at once: the image padded with NaN (no reading) by `radius_px`, so a window cut by the
    border holds the same valid pixels as the cut window; per window the median of its valid values,
    taken from the sorted window as np.median takes it (the mean of the two middle ones if even)."""
    h, w = depth_m.shape[:2]
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    out = np.full(len(uv), np.nan)
    finite = np.all(np.isfinite(uv), axis=1)
    cr = np.zeros((len(uv), 2), dtype=np.int64)
    cr[finite] = np.rint(uv[finite])  # round half to even, as round() does
    inside = finite & (cr[:, 0] >= 0) & (cr[:, 0] < w) & (cr[:, 1] >= 0) & (cr[:, 1] < h)
    if not inside.any():
        return out
    r = radius_px
    padded = np.full((h + 2 * r, w + 2 * r), np.nan)
    padded[r : r + h, r : r + w] = depth_m[:h, :w]
    padded[~(padded > 0.0)] = np.nan  # invalid: zero, negative or NaN (and inf, below)
    padded[np.isinf(padded)] = np.nan
    c, rows = cr[inside, 0], cr[inside, 1]
    d = np.arange(2 * r + 1)
    windows = padded[rows[:, None, None] + d[None, :, None], c[:, None, None] + d[None, None, :]]
    windows = np.sort(windows.reshape(len(c), -1), axis=1)  # NaN sorts last
    n = np.sum(~np.isnan(windows), axis=1)
    k = np.arange(len(c))
    lo, hi = windows[k, np.maximum((n - 1) // 2, 0)], windows[k, np.maximum(n // 2, 0)]
    med = np.where(n % 2 == 1, hi, (lo + hi) / 2.0)
    out[np.flatnonzero(inside)] = np.where(n > 0, med, np.nan)
    return out


def _depth_at_pixels_reference(depth_m: np.ndarray, uv: np.ndarray, radius_px: int = 2) -> np.ndarray:
    """`depth_at_pixels` one window at a time (what the tests compare it with)."""
    h, w = depth_m.shape[:2]
    out = np.full(len(uv), np.nan)
    for i, (x, y) in enumerate(uv):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        c, r = int(round(x)), int(round(y))
        if not (0 <= c < w and 0 <= r < h):
            continue
        patch = np.asarray(depth_m[max(r - radius_px, 0) : r + radius_px + 1,
                                   max(c - radius_px, 0) : c + radius_px + 1], dtype=float)  # fmt: skip
        valid = patch[np.isfinite(patch) & (patch > 0.0)]
        if valid.size:
            out[i] = float(np.median(valid))
    return out


# The torso's colour signature: a hue-saturation histogram (OpenCV) of the chest's pixels, the band from
# APPEARANCE_BAND[0] to APPEARANCE_BAND[1] of the way from the shoulders down to the hips, narrowed by
# APPEARANCE_SHRINK toward its centre line (the silhouette's edge shows the wall behind); what of it is in
# the image. Re-identification by clothing colour, as people trackers do.
APPEARANCE_BINS = (18, 4)
APPEARANCE_BAND = (0.15, 0.65)
APPEARANCE_SHRINK = 0.25
APPEARANCE_MIN_PX = 40
APPEARANCE_DEPTH_M = 0.2


def torso_appearance(rgb: np.ndarray, keypoints_px: np.ndarray, visibility: np.ndarray,
                     depth_m: np.ndarray | None = None,
                     threshold: float = 0.5) -> np.ndarray | None:  # fmt: skip
    """(18 * 4,) the normalised hue-saturation histogram of the chest in `rgb`, or None when fewer than two
    torso joints are visible, one has no pixel, or under APPEARANCE_MIN_PX pixels of the chest show.
    Hidden joints' pixels (where the skeleton puts them) still bound the band: a drone low at the table
    sees a standing person's chest with the shoulders above the image. With `depth_m` (the frame's), only
    pixels within APPEARANCE_DEPTH_M of the visible torso joints' depth count: not the object the drone
    holds up in front of its camera, its own gripper (no depth: the self-filter removed it), or the wall
    beside a body seen side-on."""
    idx = [LANDMARK_INDEX[n] for n in ("left_shoulder", "right_shoulder", "right_hip", "left_hip")]
    px = np.asarray(keypoints_px, dtype=float)[idx]
    if not np.all(np.isfinite(px)) or int(np.sum(np.asarray(visibility)[idx] >= threshold)) < 2:
        return None
    sh_l, sh_r, hip_r, hip_l = px
    top, bottom = APPEARANCE_BAND
    quad = np.array([sh_l + top * (hip_l - sh_l), sh_r + top * (hip_r - sh_r),
                     sh_r + bottom * (hip_r - sh_r), sh_l + bottom * (hip_l - sh_l)])  # fmt: skip
    centre_line = 0.5 * (quad + quad[[1, 0, 3, 2]])
    quad = quad + APPEARANCE_SHRINK * (centre_line - quad)
    h, w = rgb.shape[:2]
    x0, y0 = np.clip(np.floor(quad.min(axis=0)).astype(int), 0, [w, h])
    x1, y1 = np.clip(np.ceil(quad.max(axis=0)).astype(int) + 1, 0, [w, h])
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    patch = np.ascontiguousarray(rgb[y0:y1, x0:x1])
    mask = np.zeros(patch.shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, np.rint(quad - [x0, y0]).astype(np.int32), 1)
    if depth_m is not None:
        seen = np.asarray(visibility)[idx] >= threshold
        z_joints = depth_at_pixels(depth_m, px[seen])
        if not np.isfinite(z_joints).any():
            return None
        z_body = float(np.nanmedian(z_joints))
        z = np.asarray(depth_m[y0:y1, x0:x1], dtype=float)
        near = np.isfinite(z) & (z > 0.0) & (np.abs(z - z_body) <= APPEARANCE_DEPTH_M)
        mask = (mask.astype(bool) & near).astype(np.uint8)
    if int(mask.sum()) < APPEARANCE_MIN_PX:
        return None
    hsv = cv2.cvtColor(patch, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1], mask, list(APPEARANCE_BINS), [0, 180, 0, 256]).ravel()
    return (hist / max(float(hist.sum()), 1.0)).astype(np.float32)


def appearance_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Bhattacharyya distance of two torso signatures: 0 the same colours, 1 none in common."""
    a32, b32 = np.asarray(a, np.float32), np.asarray(b, np.float32)
    return float(cv2.compareHist(a32, b32, cv2.HISTCMP_BHATTACHARYYA))


class SimPoseEstimator:
    """`PoseEstimator` for the simulator: the simulated person's true skeleton, seen by the camera.

    `keypoints_source()` returns the 33 world keypoints (MediaPipe order, `types.POSE_LANDMARKS`)
    or None when there is no person. A keypoint is visible (1.0, else `hidden_visibility`) when it
    is in front of the camera, inside the image and not occluded: the rendered depth at its pixel
    is not more than `occlusion_tol_m` nearer than the keypoint (joints lie inside the body, a few
    cm behind the skin the camera sees, hence the tolerance), and the pixel shows the person when
    `frame.person_mask` is given. Pixel and world noise are Gaussian, from `rng`.
    """

    def __init__(
        self,
        keypoints_source: Callable[[], np.ndarray | None],
        rng: np.random.Generator,
        noise_px: float = 1.0,
        noise_world_m: float = 0.01,
        occlusion_tol_m: float = 0.15,
        min_visible: int = 5,
        hidden_visibility: float = 0.1,
        mask_radius_px: int = 4,
        realism: PoseRealism | None = None,
    ) -> None:
        self.mask_radius_px = mask_radius_px
        # The realism profile's lifting, misses and range; the ideal world's draw nothing extra.
        self.realism = PoseRealism() if realism is None else realism
        self.keypoints_source = keypoints_source
        self.rng = rng
        self.noise_px = noise_px
        self.noise_world_m = noise_world_m
        self.occlusion_tol_m = occlusion_tol_m
        self.min_visible = min_visible
        self.hidden_visibility = hidden_visibility

    @property
    def places_hidden_joints(self) -> bool:
        """Whether hidden joints are placed by the skeleton's shape about the depth-lifted ones
        (`lift: depth`): the world model then centres a half-hidden torso on all four joints and sets the
        facing from square views only. Under `lift: truth` (the ideal world) it keeps the rules its recorded
        missions used."""
        return self.realism.lift == "depth"

    def estimate(self, frame: Frame) -> list[HumanPose]:
        """Every person seen in `frame` (the source's order: the person who asks first); a person with fewer
        than `min_visible` keypoints visible is not seen. The source gives (33, 3) for one person or
        (people, 33, 3); each person draws its noise in turn, so one person alone draws as it always did."""
        kp = self.keypoints_source()
        if kp is None:
            return []
        people = np.asarray(kp, dtype=float).reshape(-1, len(POSE_LANDMARKS), 3)
        return [pose for p_world in people if (pose := self._one(frame, p_world)) is not None]

    def _one(self, frame: Frame, p_world: np.ndarray) -> HumanPose | None:
        p_cam = transform_points(invert_transform(frame.T_world_cam), p_world)
        uv = project(p_cam, frame.intrinsics)  # NaN behind the camera
        visible = self._visible(frame, p_cam, uv)
        if int(visible.sum()) < self.min_visible:
            return None
        if self._missed(frame, p_world):
            return None
        n = len(p_world)
        uv_noisy = uv + self.rng.normal(0.0, self.noise_px, (n, 2))
        if self.realism.lift == "depth":
            world_noisy = self._lift(frame, uv_noisy, p_cam, visible)
            if world_noisy is None:
                return None
        else:
            world_noisy = p_world + self.rng.normal(0.0, self.noise_world_m, (n, 3))
        visibility = np.where(visible, 1.0, self.hidden_visibility)
        appearance = torso_appearance(frame.rgb, uv_noisy, visibility, frame.depth_m)
        return HumanPose(frame.t, keypoints_px=uv_noisy, keypoints_world=world_noisy, visibility=visibility,
                         appearance=appearance)  # fmt: skip

    @classmethod
    def from_realism(cls, keypoints_source: Callable[[], np.ndarray | None], rng: np.random.Generator,
                     realism: PoseRealism) -> SimPoseEstimator:  # fmt: skip
        """The sim's pose estimator with the errors of a realism profile's `pose:` block."""
        return cls(keypoints_source, rng, noise_px=realism.noise_px, noise_world_m=realism.noise_world_m,
                   realism=realism)  # fmt: skip

    def _missed(self, frame: Frame, p_world: np.ndarray) -> bool:
        """Whether the detector misses the person: more often from behind, never found beyond its range."""
        r = self.realism
        if r.miss_rate <= 0.0 and r.back_miss_rate <= 0.0 and r.max_range_m is None:
            return False
        p_cam_world = frame.T_world_cam[:3, 3]
        hips = 0.5 * (p_world[LANDMARK_INDEX["left_hip"]] + p_world[LANDMARK_INDEX["right_hip"]])
        to_camera = (p_cam_world - hips)[:2]
        distance_m = float(np.linalg.norm(to_camera))
        if r.max_range_m is not None and distance_m > r.max_range_m:
            return True
        facing = human_yaw_from_shoulders(p_world[LANDMARK_INDEX["left_shoulder"]],
                                          p_world[LANDMARK_INDEX["right_shoulder"]])  # fmt: skip
        cos_to_camera = float(np.dot([math.cos(facing), math.sin(facing)], to_camera) / max(distance_m, 1e-6))
        p_miss = min(1.0, r.miss_rate + r.back_miss_rate * max(0.0, -cos_to_camera))
        return bool(self.rng.random() < p_miss)

    def _lift(
        self, frame: Frame, uv: np.ndarray, p_cam: np.ndarray, visible: np.ndarray
    ) -> np.ndarray | None:
        """World keypoints from the depth at their (noisy) pixels, as the real MediaPipe path lifts them:
        the visible keypoints with depth are deprojected; the others keep the skeleton's shape, moved by
        the median offset of the lifted ones (MediaPipe's hip-centred world landmarks play that part)."""
        z = depth_at_pixels(frame.depth_m, uv, radius_px=2)
        lifted = np.isfinite(z) & visible
        if lifted.sum() < 2:
            return None  # no depth on the person: no world position to give
        # A keypoint near the silhouette whose pixel landed on the wall behind (or on a nearer object)
        # reads a depth far from the body's: it is not lifted, the skeleton places it.
        lifted &= np.abs(z - np.median(z[lifted])) <= BODY_DEPTH_SPAN_M
        if lifted.sum() < 2:
            return None
        p_lifted = deproject(uv[:, 0], uv[:, 1], np.nan_to_num(z, nan=1.0), frame.intrinsics)
        offset = np.median(p_lifted[lifted] - p_cam[lifted], axis=0)
        p_out = np.where(lifted[:, None], p_lifted, p_cam + offset)
        return transform_points(frame.T_world_cam, p_out)

    def _visible(self, frame: Frame, p_cam: np.ndarray, uv: np.ndarray) -> np.ndarray:
        h, w = frame.depth_m.shape[:2]
        z = p_cam[:, 2]
        in_front = z > 1e-3
        uv_safe = np.where(np.isfinite(uv), uv, -1.0)
        ui = np.rint(uv_safe[:, 0]).astype(np.int64)
        vi = np.rint(uv_safe[:, 1]).astype(np.int64)
        inside = in_front & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        ui_c, vi_c = np.clip(ui, 0, w - 1), np.clip(vi, 0, h - 1)
        d = np.asarray(frame.depth_m[vi_c, ui_c], dtype=float)
        # No depth measurement at the pixel is no evidence of an occluder.
        depth_valid = np.isfinite(d) & (d > 0.0)
        not_occluded = ~depth_valid | (d >= z - self.occlusion_tol_m)
        visible = inside & not_occluded
        if frame.person_mask is not None:
            # A joint counts as seen when some of the person shows right around it (a wrist half hidden
            # behind the cup it takes is still found, as a learned estimator finds it from the arm).
            r = self.mask_radius_px
            mask = np.asarray(frame.person_mask, dtype=np.uint8)
            near = cv2.dilate(mask, np.ones((2 * r + 1, 2 * r + 1), np.uint8)) if r > 0 else mask
            visible &= near[vi_c, ui_c].astype(bool)
        return visible
