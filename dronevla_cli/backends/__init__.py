"""Backends: what a mission flies on, built in one place.

    backend = build_backend(SitlBackendConfig(autopilot="px4"), (platform, world, mission), seed=3)

`build_backend` imports each implementation only when asked for it (`dronevla --help` loads no
MuJoCo, pymavlink or firmware), builds its components with the faults wired in, and returns a
`Backend` to be closed (it is a context manager).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from dronevla_cli.backends.base import Backend, Detector, Disturbance, PoseEstimator
from dronevla_cli.backends.config import (
    ArdupilotBackendConfig,
    BackendConfig,
    MavlinkBackendConfig,
    SimBackendConfig,
    SitlBackendConfig,
)

if TYPE_CHECKING:
    from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec

Specs = tuple["PlatformConfig", "WorldSpec", "MissionSpec"]

__all__ = ["Backend", "BackendConfig", "build_backend"]


def build_backend(
    config: BackendConfig,
    specs: Specs,
    seed: int,
    faults: Sequence[Disturbance] = (),
    *,
    detector: Detector | None = None,
    pose_estimator: PoseEstimator | None = None,
    progress: Callable[[str], None] | None = None,
) -> Backend:
    """The backend `config` names for (platform, world, mission) and `seed`, `faults` wired into it.

    `detector` / `pose_estimator`: real models to run on a sim backend's frames instead of the sim's.
    Raises what the implementation raises when it cannot be built (a BackendError with its exit code,
    a VehicleError for a bridge that does not answer)."""
    platform, world, mission = specs
    # A fault that walks a second person in needs them in the scene (only then: other scenes stay the same).
    bystander = any(getattr(f, "needs_bystander", False) for f in faults)
    backend: Backend
    if isinstance(config, SimBackendConfig):
        from dronevla_cli.backends.sim import build_sim_backend

        backend = build_sim_backend(platform, world, mission, seed, detector, pose_estimator, bystander)
    elif isinstance(config, SitlBackendConfig):
        backend = _sitl(config, specs, seed, detector, pose_estimator, bystander)
    elif isinstance(config, ArdupilotBackendConfig):
        from dronevla_cli.backends.ardupilot import build_ardupilot_backend

        backend = build_ardupilot_backend(
            platform, world, mission, seed, sitl_path=config.sitl_path, params=config.params,
            signing_key=config.signing_key, require_signing=config.require_signing, progress=progress,
            position_source=config.position_source, detector=detector, pose_estimator=pose_estimator,
        )  # fmt: skip
    elif isinstance(config, MavlinkBackendConfig):
        from dronevla_cli.backends.mavlink import build_mavlink_backend

        backend = build_mavlink_backend(platform, world, mission, config.connect, autopilot=config.autopilot,
                                        seed=seed, signing_key=config.signing_key,
                                        require_signing=config.require_signing,
                                        progress=progress)  # fmt: skip
    else:  # pragma: no cover - the union is closed
        raise TypeError(f"not a backend config: {config!r}")
    try:
        backend.inject(faults)
    except BaseException:
        backend.close()
        raise
    return backend


def _sitl(config: SitlBackendConfig, specs: Specs, seed: int, detector: Detector | None,
          pose_estimator: PoseEstimator | None, bystander: bool = False) -> Backend:  # fmt: skip
    """The SITL backend, its driver connected to the bridge (a bridge that does not answer: VehicleError)."""
    from dronevla_cli.backends.sitl import build_sitl_backend

    backend = build_sitl_backend(*specs, seed, config.autopilot, mavlink_out=config.mavlink_out,
                                 signing_key=config.signing_key, require_signing=config.require_signing,
                                 detector=detector, pose_estimator=pose_estimator,
                                 bystander=bystander)  # fmt: skip
    try:
        backend.vehicle.connect()
    except BaseException:
        backend.close()
        raise
    return backend
