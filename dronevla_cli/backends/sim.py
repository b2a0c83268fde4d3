"""`--backend sim`: the in-process MuJoCo world and everything built on it for one seeded mission.

    backend = build_sim_backend(platform, world, mission, seed=3)

The sim backend attaches the observers that need the simulator: ground truth into the log, the
metrics capture that reads it, and the safety invariants checked against it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from dronevla_cli.backends.base import Backend, Camera, Detector, PoseEstimator, Seams
from dronevla_cli.backends.observers import mission_observers
from dronevla_cli.clock import Clock
from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec
from dronevla_cli.geometry import Geofence
from dronevla_cli.types import Telemetry
from dronevla_cli.vehicle.base import Vehicle

if TYPE_CHECKING:
    from dronevla_cli.sim.actors import HandoverActor
    from dronevla_cli.sim.simulation import Simulation
    from dronevla_cli.vehicle.estimator import Estimate, StateEstimator


class SimBackend(Backend):
    """The MuJoCo world, its vehicle, clock and camera, the sim's perception and the person who takes the
    object; `close()` frees the GL context."""

    def __init__(self, sim: Simulation, vehicle: Vehicle, clock: Clock, camera: Camera, detector: Detector,
                 pose_estimator: PoseEstimator, actor: HandoverActor | None) -> None:  # fmt: skip
        super().__init__(vehicle, clock, camera, detector, pose_estimator)
        self.sim: Simulation = sim
        self.actor = actor

    def seams(self) -> Seams:
        return Seams(vehicle=self.vehicle, link=self.vehicle, sim=self.sim)

    def advance(self, t: float, telemetry: Telemetry) -> None:
        if self.actor is not None:
            self.actor.update(t)

    def close(self) -> None:
        self.sim.close()


def sim_parts(platform: PlatformConfig, world: WorldSpec, mission: MissionSpec, seed: int,
              detector: Detector | None = None,
              pose_estimator: PoseEstimator | None = None, *,
              vehicle_realism: bool = False, bystander: bool = False) -> SimBackend:  # fmt: skip
    """The simulation, its vehicle, clock, camera, detector and pose estimator; no observers yet.

    `detector` / `pose_estimator`: real models to run on the rendered frames instead of the sim's;
    `vehicle_realism`: the realism profile's state estimation and dynamics (`--backend sim` only; the
    perception part applies to every simulated backend); `bystander`: a second person in the scene, for a
    fault to walk in (the sim pose estimator then sees everyone)."""
    from dronevla_cli.clock import SimClock
    from dronevla_cli.perception.delayed import delayed
    from dronevla_cli.perception.human import SimPoseEstimator
    from dronevla_cli.perception.oracle import OracleDetector
    from dronevla_cli.sim.actors import HandoverActor
    from dronevla_cli.sim.simulation import Simulation
    from dronevla_cli.vehicle.estimator import EstimatedPoseCamera, in_estimated_frame
    from dronevla_cli.vehicle.sim_vehicle import SimVehicle

    sim = Simulation(platform, world, seed, handover_reach_m=mission.handover.release_reach_m,
                     bystander=bystander)  # fmt: skip
    rngs = np.random.default_rng([seed, 1]).spawn(2)  # [1]: the pose estimator's noise
    realism = platform.realism.active()[1]  # the error models (config/realism.py)
    if detector is None:
        # Seeded per frame (not one stream): `dronevla replay --reprocess` can re-run it on logged frames.
        detector = delayed(OracleDetector.from_realism(realism.detection, seed),
                           realism.latency.detection_s(realism.detection))  # fmt: skip
    # The realism profile's vehicle part (estimation, dynamics) on the in-process sim only: SITL and
    # ArduPilot fly their own estimator on the firmware.
    estimator = realism_parts(platform, sim, seed) if vehicle_realism else None
    if pose_estimator is None:
        keypoints: Callable[[], np.ndarray | None] = (
            sim.people_keypoints_world if sim.has_bystander else sim.person_keypoints_world
        )
        if estimator is not None:  # the person measured by a camera on the estimated pose
            keypoints = in_estimated_frame(keypoints, lambda: _latest(estimator), lambda: _true_pose(sim))
        pose = SimPoseEstimator.from_realism(keypoints, rngs[1], realism.pose)
        pose_estimator = delayed(pose, realism.latency.pose_s(realism.pose))
    failsafe = "RTL" if mission.safety.failsafe == "return" else "LAND"
    vehicle = SimVehicle(sim, geofence=Geofence.from_world(world, mission), gcs_failsafe_action=failsafe,
                         estimator=estimator)  # fmt: skip
    camera: Camera = sim
    if estimator is not None:  # the frames carry the camera pose the estimate implies
        camera = EstimatedPoseCamera(sim, vehicle.estimate, lambda: _true_pose(sim))
    actor = HandoverActor(sim, mission.handover)
    return SimBackend(sim, vehicle, SimClock(sim), camera, detector, pose_estimator, actor)


def _latest(estimator: StateEstimator) -> Estimate:
    """The estimate as the vehicle last reported it (every tick reads the telemetry before perceiving)."""
    assert estimator.latest is not None, "the estimator has seen no truth yet"
    return estimator.latest


def _true_pose(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    s = sim.drone_state()
    return s.p_world, s.q_world_body


def realism_parts(platform: PlatformConfig, sim: Simulation, seed: int) -> StateEstimator | None:
    """The realism profile's vehicle part on `sim`: its dynamics (a tick hook on the sim) and its state
    estimator (None where ideal); `ideal` adds nothing, so earlier seeded missions are unchanged."""
    from dronevla_cli.sim.dynamics import VehicleDynamics
    from dronevla_cli.vehicle.estimator import StateEstimator

    _, profile = platform.realism.active()
    # Their own streams ([seed, 17, k]): the other seeded parts draw exactly as before.
    estimator = None
    if not profile.estimation.is_ideal:
        estimator = StateEstimator(profile.estimation, np.random.default_rng([seed, 17, 1]))
    if not profile.dynamics.is_ideal:
        sim.add_tick_callback(
            VehicleDynamics(profile.dynamics, sim, np.random.default_rng([seed, 17, 2])).tick
        )
    return estimator


def build_sim_backend(platform: PlatformConfig, world: WorldSpec, mission: MissionSpec, seed: int,
                      detector: Detector | None = None,
                      pose_estimator: PoseEstimator | None = None,
                      bystander: bool = False) -> SimBackend:  # fmt: skip
    """The sim backend with its observers attached (see `sim_parts`)."""
    backend = sim_parts(platform, world, mission, seed, detector, pose_estimator, vehicle_realism=True,
                        bystander=bystander)  # fmt: skip
    backend.observers = mission_observers(backend, mission, world)
    return backend
