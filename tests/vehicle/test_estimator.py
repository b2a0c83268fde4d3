"""The state estimator of the realism profiles: the truth when ideal; mocap noise and latency, VIO drift
as the shipped `paper` and `harsh` profiles state them; the camera pose that follows the estimate."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from dronevla_cli.config import load_platform
from dronevla_cli.config.realism_vehicle import EstimationModel
from dronevla_cli.geometry import quat_from_yaw, transform_from_pose
from dronevla_cli.vehicle.estimator import EstimatedPoseCamera, StateEstimator

DT_S = 0.02  # the control rate the vehicle asks at
Q0 = np.array([1.0, 0.0, 0.0, 0.0])


def _profiles():
    realism = load_platform(None)[0].realism
    return realism.get("paper").estimation, realism.get("harsh").estimation


def _fly_straight(est: StateEstimator, speed_m_s: float, duration_s: float):
    """Feed a straight flight along x at `speed_m_s`; (t, truth at t, estimate at t) per tick."""
    out = []
    for k in range(int(round(duration_s / DT_S)) + 1):
        t = k * DT_S
        p = np.array([speed_m_s * t, 0.0, 1.5])
        out.append((t, p, est.update(t, p, np.array([speed_m_s, 0.0, 0.0]), Q0)))
    return out


def test_the_ideal_estimator_returns_the_truth_exactly():
    est = StateEstimator(EstimationModel(), np.random.default_rng(0))
    assert EstimationModel().is_ideal
    rng = np.random.default_rng(1)
    for k in range(50):
        p, v, q = rng.normal(size=3), rng.normal(size=3), rng.normal(size=4)
        q /= np.linalg.norm(q)
        e = est.update(k * DT_S, p, v, q)
        assert np.array_equal(e.p_world, p) and np.array_equal(e.v_world, v)
        assert np.array_equal(e.q_world_body, q) and e.age_s == 0.0


def test_mocap_noise_and_latency_are_the_stated_figures():
    paper, _ = _profiles()
    est = StateEstimator(paper, np.random.default_rng(7))
    speed = 1.0
    ticks = _fly_straight(est, speed, 60.0)[10:]
    # Noise: the estimate against the truth at the instant it was measured.
    err = np.array([e.p_world - np.array([speed * e.t_sample, 0.0, 1.5]) for _, _, e in ticks])
    std = err.std(axis=0)
    assert np.all(std > paper.noise_m / 1.5) and np.all(std < paper.noise_m * 1.5)
    # Latency: how far behind the truth the estimate lags, at 1 m/s, is the latency (samples at 100 Hz
    # line up with the 50 Hz ticks, so no hold adds to it).
    lag_s = np.mean([(p[0] - e.p_world[0]) / speed for _, p, e in ticks])
    assert paper.latency_s / 1.5 < lag_s < paper.latency_s * 1.5
    assert np.mean([e.age_s for _, _, e in ticks]) == pytest.approx(paper.latency_s, abs=1e-9)
    yaw_err = np.degrees([e.yaw_rad for _, _, e in ticks])
    assert paper.noise_yaw_deg / 1.5 < yaw_err.std() < paper.noise_yaw_deg * 1.5


def test_vio_drift_grows_with_the_distance_flown():
    _, harsh = _profiles()
    assert harsh.drift_per_m > 0
    est = StateEstimator(harsh, np.random.default_rng(3))
    ticks = _fly_straight(est, 1.0, 10.0)
    t, p, e = ticks[-1]
    flown_m = e.t_sample * 1.0
    drift_m = float(np.linalg.norm(e.p_world - np.array([flown_m, 0.0, 1.5])))
    # 1% of ~10 m, plus a few mm of white noise.
    assert drift_m == pytest.approx(harsh.drift_per_m * flown_m, abs=3 * harsh.noise_m * math.sqrt(3))
    heading_drift = abs(math.degrees(e.yaw_rad))
    assert heading_drift == pytest.approx(harsh.drift_yaw_deg_per_m * flown_m, abs=4 * harsh.noise_yaw_deg)


def test_the_gnss_bias_wanders_with_its_stated_spread_and_correlation_time():
    gps = load_platform(None)[0].realism.get("gps").estimation
    assert gps.bias_sigma_m == (2.1, 2.1, 0.3) and gps.bias_tau_s == 60.0
    fast = EstimationModel(rate_hz=1.0, bias_sigma_m=gps.bias_sigma_m, bias_tau_s=gps.bias_tau_s)
    errors = []
    for seed in range(8):  # eight hour-long hovers at 1 Hz: the bias's steady spread and its memory
        est, p = StateEstimator(fast, np.random.default_rng(seed)), np.array([0.0, 0.0, 1.5])
        errors.append([est.update(float(t), p, np.zeros(3), Q0).p_world - p for t in range(3600)])
    e = np.array(errors)  # (flight, second, axis)
    spread = e.reshape(-1, 3).std(axis=0)
    assert spread == pytest.approx([2.1, 2.1, 0.3], rel=0.1)  # measured 2.06, 2.11, 0.31
    x = e[:, :, 0] - e[:, :, 0].mean(axis=1, keepdims=True)
    lag = int(gps.bias_tau_s)  # one correlation time apart: exp(-1) = 0.37
    rho = float((x[:, :-lag] * x[:, lag:]).mean() / (x * x).mean())
    assert 0.25 < rho < 0.42  # measured 0.32 (less than 0.37: each flight's mean is taken out)
    # Where the bias is off (the other profiles), the estimator draws nothing more: paper is unchanged.
    assert not any(load_platform(None)[0].realism.get("paper").estimation.bias_sigma_m)


def test_the_same_seed_gives_the_same_estimates():
    paper, _ = _profiles()
    a = _fly_straight(StateEstimator(paper, np.random.default_rng(5)), 0.8, 2.0)
    b = _fly_straight(StateEstimator(paper, np.random.default_rng(5)), 0.8, 2.0)
    assert all(np.array_equal(x[2].p_world, y[2].p_world) for x, y in zip(a, b, strict=True))


@dataclass
class _Frame:
    T_world_cam: np.ndarray  # noqa: N815


class _Camera:
    def __init__(self, t_world_cam: np.ndarray) -> None:
        self.t_world_cam = t_world_cam

    def render(self, segmentation: bool = True):
        return _Frame(self.t_world_cam)


def test_the_frames_carry_the_camera_pose_the_estimate_implies():
    p_true, q_true = np.array([1.0, 2.0, 1.5]), quat_from_yaw(0.3)
    p_est, q_est = np.array([1.05, 1.97, 1.52]), quat_from_yaw(0.32)
    t_body_cam = transform_from_pose([0.05, 0.0, 0.02], quat_from_yaw(0.0))
    cam = _Camera(transform_from_pose(p_true, q_true) @ t_body_cam)
    est = StateEstimator(EstimationModel(), np.random.default_rng(0))
    estimate = est.update(0.0, p_est, np.zeros(3), q_est)
    wrapped = EstimatedPoseCamera(cam, lambda: estimate, lambda: (p_true, q_true))
    frame = wrapped.render()
    assert np.allclose(frame.T_world_cam, transform_from_pose(p_est, q_est) @ t_body_cam, atol=1e-12)


def test_asking_again_at_the_same_time_changes_nothing():
    # A tick reads the estimate several times (telemetry, setpoints, the camera): a repeated call answers
    # what the first did and draws nothing, so how often a tick asks cannot change a seeded flight.
    for model in _profiles():
        once, thrice = (StateEstimator(model, np.random.default_rng(5)) for _ in range(2))
        for k in range(200):
            t, p = k * DT_S, np.array([0.3 * k * DT_S, 0.1, 1.5])
            a = once.update(t, p, np.array([0.3, 0.0, 0.0]), Q0)
            answers = [thrice.update(t, p + 0.01 * i, np.array([0.3, 0.0, 0.0]), Q0) for i in range(3)]
            for b in answers:
                assert b.t == a.t and b.t_sample == a.t_sample and b.yaw_rad == a.yaw_rad
                assert np.array_equal(b.p_world, a.p_world) and np.array_equal(b.q_world_body, a.q_world_body)
        assert once.rng.random() == thrice.rng.random()
