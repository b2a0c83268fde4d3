"""Mission metrics, computed from the same series the log records (so replay can recompute them).

Tracking error is the distance from the drone to the planned polyline of the leg it is flying,
sampled at the control rate over the transit legs only: the paper's figures (max 0.164 m, mean
0.070 m, RMSE 0.084 m) are for the home->object and object->human trajectories.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PAPER_TRACKING_M = {"max": 0.164, "mean": 0.070, "rmse": 0.084}


def distance_to_polyline(p: np.ndarray, waypoints: np.ndarray) -> float:
    """Shortest distance (m) from point p (3,) to the polyline through `waypoints` (N, 3)."""
    pts = np.asarray(waypoints, dtype=float)
    if len(pts) == 1:
        return float(np.linalg.norm(p - pts[0]))
    a, b = pts[:-1], pts[1:]
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(denom > 0, denom, 1.0), 0.0, 1.0)
    closest = a + s[:, None] * ab
    return float(np.min(np.linalg.norm(closest - p, axis=1)))


def error_stats(errors: list[float] | np.ndarray) -> dict[str, float | None]:
    e = np.asarray(errors, dtype=float)
    if e.size == 0:
        return {"max": None, "mean": None, "rmse": None, "n": 0}
    return {"max": float(e.max()), "mean": float(e.mean()), "rmse": float(math.sqrt(np.mean(e * e))), "n": int(e.size)}


@dataclass
class MetricsTracker:
    """Accumulates the metrics of `dronevla run --json` while a mission runs."""

    tracking: dict[str, list[float]] = field(default_factory=dict)  # leg -> errors
    min_clearance_m: float = math.inf  # outside the handover
    min_clearance_handover_m: float = math.inf
    localization_error_m: float | None = None
    handover_error_m: float | None = None
    handover_yaw_error_deg: float | None = None
    collisions: int = 0
    grasp_attempts: int = 0
    clamps: int = 0

    def track(self, leg: str, p_world: np.ndarray, waypoints: np.ndarray) -> float:
        err = distance_to_polyline(p_world, waypoints)
        self.tracking.setdefault(leg, []).append(err)
        return err

    def clearance(self, p_world: np.ndarray, person_xy: np.ndarray, in_handover: bool) -> float:
        d = float(np.hypot(*(np.asarray(p_world[:2]) - np.asarray(person_xy[:2]))))
        if in_handover:
            self.min_clearance_handover_m = min(self.min_clearance_handover_m, d)
        else:
            self.min_clearance_m = min(self.min_clearance_m, d)
        return d

    def as_dict(self) -> dict:
        all_errors = [e for errs in self.tracking.values() for e in errs]
        overall = error_stats(all_errors)

        def finite(x: float) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        return {
            "tracking_error_max_m": overall["max"],
            "tracking_error_mean_m": overall["mean"],
            "tracking_error_rmse_m": overall["rmse"],
            "tracking_samples": overall["n"],
            "tracking_by_leg": {leg: error_stats(errs) for leg, errs in self.tracking.items()},
            "localization_error_m": self.localization_error_m,
            "min_human_clearance_m": finite(self.min_clearance_m),
            "min_human_clearance_handover_m": finite(self.min_clearance_handover_m),
            "handover_error_m": self.handover_error_m,
            "handover_yaw_error_deg": self.handover_yaw_error_deg,
            "collisions": self.collisions,
            "grasp_attempts": self.grasp_attempts,
            "setpoint_clamps": self.clamps,
        }
