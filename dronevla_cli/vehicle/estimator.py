"""The vehicle's state estimate: what the autopilot believes, not the simulator's truth (issue 17).

    est = StateEstimator(profile.estimation, np.random.default_rng([seed, 17]))
    e = est.update(t, p_true, v_true, q_true)          # every control tick and every telemetry read
    e.p_world, e.yaw_rad, e.age_s                        # the estimate the mission flies on

A position source (motion capture, VIO) measures the truth at `rate_hz`; each measurement reaches the
autopilot `latency_s` after it was taken, with white noise (`noise_m`, `noise_yaw_deg`) and a drift
that grows with the distance flown in a direction drawn once per flight (`drift_per_m`: VIO's scale
and odometry error). Between measurements the estimate holds the last one. The model's defaults
(`ideal`) give back the truth itself; callers then skip the estimator entirely.

`EstimatedPoseCamera` tags each frame with the camera pose the estimate implies, so localisation in
the world carries the estimation error as it does on a real vehicle.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from dronevla_cli.config.realism_vehicle import EstimationModel
from dronevla_cli.geometry import (
    invert_transform,
    quat_from_yaw,
    quat_multiply,
    transform_from_pose,
    yaw_from_quat,
)

if TYPE_CHECKING:
    from dronevla_cli.types import Frame

_HISTORY_S = 0.5  # truth kept for interpolation beyond the latency and one sample period


@dataclass(frozen=True)
class Estimate:
    """One state estimate (world frame) and the time of the measurement it holds (`t_sample`)."""

    t: float
    t_sample: float
    p_world: np.ndarray
    v_world: np.ndarray
    q_world_body: np.ndarray  # w, x, y, z
    yaw_rad: float

    @property
    def age_s(self) -> float:
        """How old the measurement behind this estimate is (latency plus the hold since it arrived)."""
        return self.t - self.t_sample


class StateEstimator:
    """The estimate of a position source with a rate, a latency, noise and drift (see the module doc)."""

    def __init__(self, model: EstimationModel, rng: np.random.Generator) -> None:
        self.model = model
        self.rng = rng
        self._history: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque()
        self._next_k = 0  # index of the next measurement to arrive
        self._latest: Estimate | None = None
        self._drift_m = np.zeros(3)
        self._drift_yaw_rad = 0.0
        self._last_sample_p: np.ndarray | None = None
        # The drift's direction and the heading drift's sign: drawn once per flight.
        u = rng.normal(size=3)
        self._drift_dir = u / max(float(np.linalg.norm(u)), 1e-9)
        self._drift_yaw_sign = 1.0 if rng.random() < 0.5 else -1.0
        self._bias_m = np.zeros(3)  # the GNSS-like bias: drawn from its steady state at the first sample
        self._bias_t: float | None = None
        self._repeat: Estimate | None = None  # the answer to a second call at the same time (same object)
        self._repeat_of: Estimate | None = None

    @property
    def period_s(self) -> float | None:
        return None if self.model.rate_hz is None else 1.0 / self.model.rate_hz

    def update(
        self, t: float, p_world: np.ndarray, v_world: np.ndarray, q_world_body: np.ndarray
    ) -> Estimate:
        """Take the truth at time `t` (called once or more per tick) and return the estimate at `t`."""
        period = self.period_s
        if self._nothing_new(t, period):
            # A second call at a time already seen (the truth is kept once per time) with no measurement
            # due: the estimate of the first call, as that call would compute it again.
            latest = self._latest
            assert latest is not None
            if self._repeat is None or self._repeat.t != t or self._repeat_of is not latest:
                self._repeat, self._repeat_of = _at(latest, t), latest
            return self._repeat
        p, v, q = (np.asarray(a, dtype=float).copy() for a in (p_world, v_world, q_world_body))
        if not self._history or t > self._history[-1][0] + 1e-12:
            self._history.append((t, p, v, q))
            while len(self._history) > 2 and self._history[1][0] < t - _HISTORY_S - self.model.latency_s:
                self._history.popleft()
        if period is None:  # a measurement at every call, only late and noisy
            self._arrive(t, t - self.model.latency_s)
        else:
            while self._next_k * period + self.model.latency_s <= t + 1e-9:
                self._arrive(t, self._next_k * period)
                self._next_k += 1
        if self._latest is None:  # nothing has arrived yet: the first truth, as a source starting up
            self._arrive(t, self._history[0][0])
        assert self._latest is not None
        return _at(self._latest, t)

    def _nothing_new(self, t: float, period: float | None) -> bool:
        """`t` adds no truth to the history and no measurement arrives by it (a periodic source only: an
        every-call source draws new noise at each call)."""
        h = self._history
        return (period is not None and self._latest is not None and bool(h) and t <= h[-1][0] + 1e-12
                and self._next_k * period + self.model.latency_s > t + 1e-9)  # fmt: skip

    @property
    def latest(self) -> Estimate | None:
        return self._latest

    def _truth_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The truth at `t_s`, linearly interpolated from the history (held beyond its ends)."""
        h = self._history
        if t_s >= h[-1][0] - 1e-12:  # the newest truth, exactly (the `ideal` case: no latency)
            return h[-1][1], h[-1][2], h[-1][3]
        if t_s <= h[0][0]:
            return h[0][1], h[0][2], h[0][3]
        # The first truth at or after t_s: the times rise strictly and t_s lies inside them, and a latency
        # puts t_s near the newest end, so look from there (a forward scan copied the whole history).
        j = len(h) - 1
        while j > 1 and h[j - 1][0] >= t_s:
            j -= 1
        (t0, p0, v0, q0), (t1, p1, v1, q1) = h[j - 1], h[j]
        a = (t_s - t0) / (t1 - t0) if t1 > t0 else 1.0
        q1 = q1 if float(np.dot(q0, q1)) >= 0 else -q1
        q = q0 + a * (q1 - q0)
        return p0 + a * (p1 - p0), v0 + a * (v1 - v0), q / float(np.linalg.norm(q))

    def _arrive(self, t: float, t_sample: float) -> None:
        """The measurement taken at `t_sample` reaches the autopilot at `t`."""
        m = self.model
        p, v, q = self._truth_at(t_sample)
        if self._last_sample_p is not None and (m.drift_per_m > 0 or m.drift_yaw_deg_per_m > 0):
            flown = float(np.linalg.norm(p - self._last_sample_p))
            self._drift_m = self._drift_m + m.drift_per_m * flown * self._drift_dir
            self._drift_yaw_rad += math.radians(m.drift_yaw_deg_per_m) * flown * self._drift_yaw_sign
        self._last_sample_p = p
        noise = self.rng.normal(0.0, m.noise_m, 3) if m.noise_m > 0 else np.zeros(3)
        if any(m.bias_sigma_m):
            self._wander(t_sample)
        dyaw = self._drift_yaw_rad + (float(self.rng.normal(0.0, math.radians(m.noise_yaw_deg)))
                                      if m.noise_yaw_deg > 0 else 0.0)  # fmt: skip
        q_est = quat_multiply(quat_from_yaw(dyaw), q) if dyaw else q
        p_est = p + self._drift_m + self._bias_m + noise
        self._latest = Estimate(t=t, t_sample=t_sample, p_world=p_est, v_world=v,
                                q_world_body=q_est, yaw_rad=yaw_from_quat(q_est))  # fmt: skip

    def _wander(self, t_sample: float) -> None:
        """Step the first-order Gauss-Markov bias to `t_sample`: exact discretisation, so its spread stays
        `bias_sigma_m` whatever the rate (b' = phi b + sqrt(1 - phi^2) sigma w, phi = exp(-dt / tau))."""
        m = self.model
        sigma = np.asarray(m.bias_sigma_m, dtype=float)
        if self._bias_t is None:
            self._bias_m = self.rng.normal(0.0, 1.0, 3) * sigma
        else:
            phi = math.exp(-max(t_sample - self._bias_t, 0.0) / m.bias_tau_s)
            step = self.rng.normal(0.0, 1.0, 3) * sigma
            self._bias_m = phi * self._bias_m + math.sqrt(1.0 - phi * phi) * step
        self._bias_t = t_sample


def _at(est: Estimate, t: float) -> Estimate:
    """`est` held to time `t` (dataclasses.replace, without its cost)."""
    return Estimate(t, est.t_sample, est.p_world, est.v_world, est.q_world_body, est.yaw_rad)


def frame_correction(est: Estimate, p_true: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """T_est_true (4, 4): maps a point measured from the true body pose to where the estimate puts it
    (T_world_body_est T_world_body_true^-1), as everything the camera measures moves with the estimate."""
    return transform_from_pose(est.p_world, est.q_world_body) @ invert_transform(
        transform_from_pose(p_true, q_true)
    )


def in_estimated_frame(
    points_world: Callable[[], np.ndarray | None],
    estimate: Callable[[], Estimate],
    truth: Callable[[], tuple[np.ndarray, np.ndarray]],
) -> Callable[[], np.ndarray | None]:
    """`points_world()` (N, 3, or None) as a camera on the estimated pose would measure them."""

    def measured() -> np.ndarray | None:
        pts = points_world()
        if pts is None:
            return None
        t = frame_correction(estimate(), *truth())
        return np.asarray(pts, dtype=float) @ t[:3, :3].T + t[:3, 3]

    return measured


class EstimatedPoseCamera:
    """A camera whose frames carry the camera pose the state estimate implies (not the true one).

    `estimate()` gives the autopilot's current estimate, `truth()` the true (p, q) at the frame."""

    def __init__(self, camera, estimate, truth) -> None:  # noqa: ANN001 - a Camera and two callables
        self.camera, self._estimate, self._truth = camera, estimate, truth

    def render(self, segmentation: bool = True) -> Frame | None:
        frame = self.camera.render(segmentation=segmentation)
        if frame is None:
            return None
        est: Estimate = self._estimate()
        p_true, q_true = self._truth()
        # T_world_cam_est = T_world_body_est T_body_cam, where T_body_cam = T_world_body_true^-1 T_world_cam.
        return replace(frame, T_world_cam=frame_correction(est, p_true, q_true) @ frame.T_world_cam)

    def __getattr__(self, name: str):  # noqa: ANN204 - the wrapped camera's other attributes
        return getattr(self.camera, name)
