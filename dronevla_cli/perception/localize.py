"""3D localisation of detections (paper, "3D Localization") and multi-view fusion.

The paper's pipeline: box centroid (u, v) -> aligned depth at (u, v) -> deproject with the
intrinsics -> world frame through the camera pose at the frame's timestamp. Here the single depth
pixel is replaced by a robust statistic over the box centre (see `robust_box_depth`), and
`ObjectFuser` combines the views of a survey into one estimate per object.

Pixel coordinates follow OpenCV: the centre of pixel column i is at u = i, so a box whose corners
are the extreme visible pixel centres has its centroid where the pinhole model puts the object.

    >>> from dronevla_cli.types import CameraIntrinsics
    >>> K = CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0)
    >>> deproject(420.0, 240.0, 2.0, K).tolist()
    [0.4, 0.0, 2.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from dronevla_cli.geometry import invert_transform, transform_points
from dronevla_cli.types import CameraIntrinsics, Detection, Frame


def deproject(u: ArrayLike, v: ArrayLike, depth_m: ArrayLike, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Camera-frame point(s) (..., 3) in metres of pixel(s) (u, v) at optical-axis depth `depth_m`.

    A lens distortion in the intrinsics (a RealSense stream's) is undone as librealsense does it.
    """
    if intrinsics.distortion != "none":
        from dronevla_cli.cameras.distortion import deproject_pixel

        uv = np.stack(np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float)), axis=-1)
        return deproject_pixel(uv, depth_m, intrinsics)
    z = np.asarray(depth_m, dtype=float)
    x = (np.asarray(u, dtype=float) - intrinsics.cx) / intrinsics.fx * z
    y = (np.asarray(v, dtype=float) - intrinsics.cy) / intrinsics.fy * z
    x, y, z = np.broadcast_arrays(x, y, z)
    return np.stack([x, y, z], axis=-1)


def project(p_cam: ArrayLike, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Pixel coordinates (..., 2) of camera-frame point(s) (..., 3); `u, v = project(p, K)`.

    Points at or behind the camera (z <= 0) give NaN. A lens distortion in the intrinsics is applied.
    """
    if intrinsics.distortion != "none":
        from dronevla_cli.cameras.distortion import project_point

        return project_point(p_cam, intrinsics)
    p = np.asarray(p_cam, dtype=float)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = np.where(z > 0.0, 1.0 / np.where(z > 0.0, z, 1.0), np.nan)
    u = intrinsics.fx * p[..., 0] * inv_z + intrinsics.cx
    v = intrinsics.fy * p[..., 1] * inv_z + intrinsics.cy
    return np.stack([u, v], axis=-1)


def robust_box_depth(
    depth_m: np.ndarray,
    box_xyxy: tuple[float, float, float, float],
    central_fraction: float = 0.5,
    min_valid: int = 5,
) -> float | None:
    """Depth (m) of the object in a box: median of the valid depths in the box's central region.

    Why not the centroid pixel alone (as in the paper): the box of a cup also holds the table and
    the background near its edges, and the centroid pixel can land on a stereo hole (0), through a
    handle, or on the background. So we
      * keep only the central `central_fraction` of the box in each axis, which drops the edge
        pixels where background and object mix (and depth has flying-pixel artefacts);
      * drop invalid pixels (0, NaN, inf: the sensor's "no measurement");
      * take the median, which ignores the background pixels that remain as long as they are
        fewer than half, and is robust to the depth noise of the rest.
    Returns None when fewer than `min_valid` valid pixels remain (too little evidence).

    The result is the depth of the object's visible front surface, not of its centre; callers
    who want the centre pass `surface_offset_m` to `localize_detection`.
    """
    h, w = depth_m.shape[:2]
    x0, y0, x1, y1 = (float(c) for c in box_xyxy)
    cu, cv = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    half_w = 0.5 * central_fraction * abs(x1 - x0)
    half_h = 0.5 * central_fraction * abs(y1 - y0)
    c0, c1 = math.ceil(cu - half_w), math.floor(cu + half_w)
    r0, r1 = math.ceil(cv - half_h), math.floor(cv + half_h)
    if c0 > c1:  # box narrower than a pixel once shrunk: use the centre column
        c0 = c1 = round(cu)
    if r0 > r1:
        r0 = r1 = round(cv)
    c0, c1 = max(c0, 0), min(c1, w - 1)
    r0, r1 = max(r0, 0), min(r1, h - 1)
    if c0 > c1 or r0 > r1:
        return None
    patch = np.asarray(depth_m[r0 : r1 + 1, c0 : c1 + 1], dtype=float)
    valid = patch[np.isfinite(patch) & (patch > 0.0)]
    if valid.size < min_valid:
        return None
    return float(np.median(valid))


def localize_detection(
    frame: Frame,
    detection: Detection,
    central_fraction: float = 0.5,
    min_valid: int = 5,
    surface_offset_m: float = 0.0,
) -> np.ndarray | None:
    """World (ENU) position (3,) of a detection, or None when the box has no usable depth.

    The box centroid is deprojected at the robust box depth and moved by `surface_offset_m` along
    the viewing ray (e.g. half the object's thickness, to aim at its centre rather than its
    visible surface); then mapped to the world with the frame's own `T_world_cam`, i.e. the pose at
    the image's timestamp, not the latest pose.
    """
    depth = robust_box_depth(frame.depth_m, detection.box_xyxy, central_fraction, min_valid)
    if depth is None:
        return None
    u, v = detection.center_px
    p_cam = deproject(u, v, depth, frame.intrinsics)
    if surface_offset_m:
        p_cam = p_cam + surface_offset_m * p_cam / np.linalg.norm(p_cam)
    return transform_points(frame.T_world_cam, p_cam)


@dataclass
class _Track:
    weight_sum: float = 0.0
    weighted_sum: np.ndarray = field(default_factory=lambda: np.zeros(3))
    n_views: int = 0
    n_rejected: int = 0
    n_replaced: int = 0  # times a run of agreeing rejected views outweighed and replaced the estimate
    challenger: _Track | None = None  # rejected views that agree with each other

    def add(self, p: np.ndarray, w: float) -> None:
        self.weight_sum += w
        self.weighted_sum = self.weighted_sum + w * p
        self.n_views += 1

    @property
    def mean(self) -> np.ndarray:
        return self.weighted_sum / self.weight_sum

    @property
    def sigma_m(self) -> float:
        return 1.0 / math.sqrt(self.weight_sum)


class ObjectFuser:
    """Fuses several views of the same object (keyed by label) into one world position.

    Each view gets the stereo depth noise model sigma(z) = sigma_a_m + sigma_b_per_m * z**2 (the
    defaults fit a RealSense D435: 2 cm, about 1 %, at 2 m) and the estimate is the inverse-variance
    weighted mean, so near views count more than far ones. Once a label has `min_views_for_gating`
    views, a new view further than max(outlier_k * sigma, outlier_min_m) from the estimate is
    rejected, sigma combining the view's and the estimate's. The floor exists because views of
    the same object from different sides see different surfaces and boxes: a few cm of spread is
    real and must not count as an outlier. Gating trusts the first views, but not for ever: rejected
    views that agree with each other build a challenger, and once it has `min_views_for_gating`
    views and more weight than the estimate, it replaces it. Far survey views that were wrong (a
    false positive, a box on the wrong object) thus give way to a few close views of the real object,
    which weigh far more, while a lone outlier, however close, never moves the estimate.
    """

    def __init__(
        self,
        sigma_a_m: float = 0.005,
        sigma_b_per_m: float = 0.00375,
        outlier_k: float = 3.0,
        outlier_min_m: float = 0.15,
        min_views_for_gating: int = 3,
    ) -> None:
        self.sigma_a_m = sigma_a_m
        self.sigma_b_per_m = sigma_b_per_m
        self.outlier_k = outlier_k
        self.outlier_min_m = outlier_min_m
        self.min_views_for_gating = min_views_for_gating
        self._tracks: dict[str, _Track] = {}

    def view_sigma_m(self, depth_m: float) -> float:
        """Standard deviation (m) of one view's position at optical-axis depth `depth_m`."""
        return self.sigma_a_m + self.sigma_b_per_m * depth_m * depth_m

    def add(self, label: str, p_world: ArrayLike, depth_m: float) -> bool:
        """Add one view at depth `depth_m`; returns False when it was rejected as an outlier (True when
        it completed a challenger that replaced the estimate)."""
        p = np.asarray(p_world, dtype=float).reshape(3)
        if not np.all(np.isfinite(p)):
            return False
        sigma = self.view_sigma_m(float(depth_m))
        track = self._tracks.setdefault(label, _Track())
        w = 1.0 / (sigma * sigma)
        if track.n_views >= self.min_views_for_gating and not self._within_gate(track, p, sigma):
            track.n_rejected += 1
            alt = track.challenger
            if alt is None or not self._within_gate(alt, p, sigma):
                alt = track.challenger = _Track()
            alt.add(p, w)
            if alt.n_views < self.min_views_for_gating or alt.weight_sum <= track.weight_sum:
                return False
            alt.n_rejected, alt.n_replaced, alt.challenger = track.n_rejected, track.n_replaced + 1, None
            self._tracks[label] = alt
            return True
        track.add(p, w)
        return True

    def _within_gate(self, track: _Track, p: np.ndarray, sigma: float) -> bool:
        gate = max(self.outlier_k * math.hypot(sigma, track.sigma_m), self.outlier_min_m)
        return float(np.linalg.norm(p - track.mean)) <= gate

    def add_detection(
        self,
        frame: Frame,
        detection: Detection,
        central_fraction: float = 0.5,
        min_valid: int = 5,
        surface_offset_m: float = 0.0,
    ) -> bool:
        """Localise a detection in its frame (see `localize_detection`) and add it under its label.

        Returns False when it has no usable depth or was rejected.
        """
        p_world = localize_detection(frame, detection, central_fraction, min_valid, surface_offset_m)
        if p_world is None:
            return False
        depth = float(transform_points(invert_transform(frame.T_world_cam), p_world)[2])
        return self.add(detection.label, p_world, depth)

    def estimate(self, label: str) -> tuple[np.ndarray, int, float] | None:
        """(p_world (3,), n_views, sigma_m) of a label, or None if it was never seen."""
        track = self._tracks.get(label)
        if track is None or track.n_views == 0:
            return None
        return track.mean.copy(), track.n_views, track.sigma_m

    def n_replaced(self, label: str) -> int:
        """How many times agreeing rejected views of `label` replaced its estimate."""
        track = self._tracks.get(label)
        return 0 if track is None else track.n_replaced

    def n_rejected(self, label: str) -> int:
        """How many views of `label` were rejected as outliers."""
        track = self._tracks.get(label)
        return 0 if track is None else track.n_rejected

    def labels(self) -> list[str]:
        """Labels with at least one accepted view, in the order first seen."""
        return [k for k, t in self._tracks.items() if t.n_views > 0]

    def reset(self, label: str | None = None) -> None:
        """Forget one label (e.g. the object was moved) or, with None, everything."""
        if label is None:
            self._tracks.clear()
        else:
            self._tracks.pop(label, None)
