"""`--backend ardupilot`: the real ArduCopter firmware flies our MuJoCo drone (JSON physics, lockstep).

    with build_ardupilot_backend(platform, world, mission, seed=3) as backend:
        MissionRunner(..., backend, ...).run()

What runs: ArduPilot's SITL binary (`sim.ardupilot_sitl`) with `--model JSON`, our Simulation as its
physics (`sim.json_physics`: each 400 Hz servo packet steps MuJoCo once), the camera rendered from MuJoCo,
and the mission flying through MavlinkVehicle over the firmware's TCP port: EKF3, arming checks, GUIDED,
LAND, RTL and the GCS failsafe are ArduPilot's own. Sim time is the one clock: the mission loop, the
driver's heartbeats and the firmware all run on it.

GCS failsafe: stock ArduCopter ships FS_GCS_ENABLE 0, no reaction at all to losing us. Before anything can
arm, `warm_up` sets FS_GCS_ENABLE from the mission's `safety.failsafe` (land -> 5 Land, return -> 1 RTL)
and FS_GCS_TIMEOUT after our own link guard, with PARAM_SET, and waits for each PARAM_VALUE echo; a
firmware that does not confirm them is refused (exit 3): we never fly without its failsafe.

Start-up: the EKF needs ~40 s of sim time on the pad before it has a position and the pre-arm checks
pass. That warm-up runs as fast as the lockstep allows (a few seconds of wall time), reports progress,
and is then cut off: sim time restarts at 0 for the mission, and the world frame is anchored where the
drone stands (local NED's origin -> its known start position in the world).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from dronevla_cli.backends.base import (
    BackendError,
    Detector,
    MissionLog,
    PoseEstimator,
    Seams,
    drain_statustext,
)
from dronevla_cli.backends.observers import mission_observers
from dronevla_cli.backends.sim import SimBackend, sim_parts
from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec
from dronevla_cli.sim.ardupilot_sitl import ArdupilotSitl, SitlError, find_sitl_binary
from dronevla_cli.sim.json_physics import ArdupilotClock, JsonPhysics, PhysicsError
from dronevla_cli.vehicle import mavlink_failsafe as _failsafe
from dronevla_cli.vehicle.base import VehicleError
from dronevla_cli.vehicle.mavlink_failsafe import (  # noqa: F401  (re-exported: the GCS failsafe's tables)
    FS_GCS_ACTIONS,
    FS_GCS_AFTER_OURS_S,
    FS_GCS_FOR_FAILSAFE,
    FS_GCS_TIMEOUT_RANGE_S,
    PARAM_ECHO_TIMEOUT_S,
    PARAM_SET_TRIES,
    GcsFailsafe,
)

PHYSICS_HZ = 400.0  # SIM_RATE_HZ: one firmware packet, one MuJoCo step
PREARM_OK = 1 << 28  # MAV_SYS_STATUS_PREARM_CHECK in SYS_STATUS health: the pre-arm checks pass
WARMUP_LIMIT_S = 150.0  # sim seconds the EKF may take to be ready (measured: ~41 s)


class ArdupilotBackendError(BackendError):
    """The firmware could not be found, started or brought to ready; `exit_code` 2 (setup) or 3."""

    def __init__(self, message: str, exit_code: int = 3) -> None:
        super().__init__(message, exit_code)


def _as_backend_error(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The shared failsafe code (vehicle.mavlink_failsafe, also `--backend mavlink`'s) raising this backend's
    ArdupilotBackendError: the same message and exit code."""

    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except _failsafe.FailsafeError as exc:
            raise ArdupilotBackendError(str(exc), exc.exit_code) from None

    return wrapped


gcs_failsafe_for = _as_backend_error(_failsafe.gcs_failsafe_for)
set_params_confirmed = _as_backend_error(_failsafe.set_params_confirmed)
set_gcs_failsafe = _as_backend_error(_failsafe.set_gcs_failsafe)


class ArdupilotBackend(SimBackend):
    """The sim world flown by the real firmware (lockstep on sim time: not `realtime`); `close()` stops
    everything it started."""

    sitl: Any = None
    physics: Any = None
    warmup_sim_s: float = 0.0
    mocap_feed: Any = None  # --position-source mocap: the simulated Vicon feeding the EKF (mocap.sitl_feed)
    gcs_failsafe: GcsFailsafe | None = None  # set on the firmware by warm_up, before anything can arm
    gcs_failsafe_confirmed = False  # warm_up saw every PARAM_VALUE echo
    _failsafe_logged = False

    def seams(self) -> Seams:
        return Seams(vehicle=self.vehicle, link=self.vehicle, sim=self.sim, mocap_feed=self.mocap_feed)

    def poll(self, log: MissionLog) -> None:
        if not self._failsafe_logged and self.gcs_failsafe is not None:
            self._failsafe_logged = True  # what the firmware was set to, once, in the mission log
            fs = self.gcs_failsafe
            log.log_event("autopilot_params", FS_GCS_ENABLE=fs.enable, FS_GCS_TIMEOUT=fs.timeout_s,
                          source=fs.source, confirmed=self.gcs_failsafe_confirmed)  # fmt: skip
        drain_statustext(self.vehicle, log)

    def close(self) -> None:
        """Driver, firmware (its whole process group, its scratch folder), physics socket, GL context."""
        feed_close = self.mocap_feed.close if self.mocap_feed is not None else (lambda: None)
        for fn in (self.vehicle.close, feed_close, self.sitl.close, self.physics.close, self.sim.close):
            with contextlib.suppress(Exception):  # close the rest whatever one of them raises
                fn()


def _platform_400hz(platform: PlatformConfig) -> PlatformConfig:
    rates = platform.rates.model_copy(update={"physics_hz": PHYSICS_HZ})
    return platform.model_copy(update={"rates": rates})


def build_ardupilot_backend(
    platform: PlatformConfig,
    world: WorldSpec,
    mission: MissionSpec,
    seed: int,
    *,
    sitl_path: str | None = None,
    params: dict[str, float] | None = None,
    signing_key: bytes | None = None,
    require_signing: bool = False,
    progress: Callable[[str], None] | None = None,
    local_origin_world: tuple[float, float, float] | None = None,
    warm: bool = True,
    position_source: str = "gps",
    detector: Detector | None = None,
    pose_estimator: PoseEstimator | None = None,
) -> ArdupilotBackend:
    """Start the firmware on our physics, warm its EKF up and connect the driver; ArdupilotBackendError.

    `local_origin_world`: a configured world <- local NED transform (where local NED's origin is in the
    world) instead of anchoring the world frame where the drone stands after the warm-up.
    `warm` False: only start the firmware and open its port (tests of what it does before it is ready;
    `warm_up(backend)` later).
    `position_source` "mocap": GPS off on the firmware, its EKF fed by the simulated Vicon (mocap.sitl_feed).
    """
    from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

    try:
        binary = find_sitl_binary(sitl_path)
    except SitlError as exc:
        raise ArdupilotBackendError(str(exc), exit_code=2) from None
    platform = _platform_400hz(platform)
    base = sim_parts(platform, world, mission, seed, detector, pose_estimator)
    sim = base.sim
    boot_params, gcs_failsafe = _firmware_params(world, mission, position_source, params)
    sitl = ArdupilotSitl(binary, params=boot_params)
    physics = vehicle = None
    try:
        physics = JsonPhysics(sim, sitl.json_port)
        clock = ArdupilotClock(sim, physics)
        sitl.start()
        vehicle = MavlinkVehicle(
            sitl.mavlink_url, autopilot="ardupilot", clock=clock, geofence=base.vehicle.geofence,
            stream_hz=platform.rates.control_hz, telemetry_hz=platform.rates.control_hz,
            signing_key=signing_key, require_signing=require_signing, position_timeout_s=WARMUP_LIMIT_S,
        )  # fmt: skip
        clock.services.append(vehicle.service)
        backend = ArdupilotBackend(sim, vehicle, clock, base.camera, base.detector, base.pose_estimator,
                                   base.actor)  # fmt: skip
        backend.sitl, backend.physics, backend.gcs_failsafe = sitl, physics, gcs_failsafe
        backend.observers = mission_observers(backend, mission, world)
        if position_source == "mocap":
            backend.mocap_feed = _mocap_feed(sim, sitl, physics, vehicle, seed)
            clock.services.append(backend.mocap_feed.service)
    except BaseException:
        for fn in (sitl.close, *(x.close for x in (physics, sim) if x is not None)):
            fn()
        raise
    try:
        if not warm:
            _connect_tcp(vehicle, sitl)
            return backend
        backend.warmup_sim_s = warm_up(backend, progress, anchor=local_origin_world is None)
        if local_origin_world is not None:
            vehicle.origin = np.asarray(local_origin_world, dtype=float)
    except BaseException as exc:
        tail = sitl.stderr_tail()  # before close() deletes the scratch folder
        backend.close()
        if isinstance(exc, (VehicleError, PhysicsError, SitlError, OSError)):
            said = f" (firmware said: {tail})" if tail else ""
            raise ArdupilotBackendError(f"ArduPilot SITL did not get ready: {exc}{said}") from None
        raise
    return backend


def _firmware_params(world: WorldSpec, mission: MissionSpec, position_source: str,
                     params: dict[str, float] | None) -> tuple[dict[str, float], Any]:  # fmt: skip
    """(the firmware's boot-file parameters, the GCS failsafe to set over MAVLink once it is up)."""
    # RTL (its GCS failsafe's action) at the mission's take-off height: the stock 15 m is above the ceiling.
    room_params = {"RTL_ALT": round(100 * min(mission.altitudes.takeoff_m, world.room.height_m - 0.8))}
    if position_source not in ("gps", "mocap"):
        raise ArdupilotBackendError(f"--position-source {position_source!r}: use gps or mocap", exit_code=2)
    from dronevla_cli.mocap.sitl_feed import MOCAP_PARAMS

    source_params = MOCAP_PARAMS if position_source == "mocap" else {}
    gcs_failsafe = gcs_failsafe_for(mission.safety, params)  # a user's FS_GCS_ENABLE 0 refused here
    # The GCS failsafe is not in the boot file: it is set over MAVLink and confirmed, as on a real copter.
    boot_params = {k: v for k, v in (params or {}).items() if k not in gcs_failsafe.params()}
    return {**room_params, **source_params, **boot_params}, gcs_failsafe


def _mocap_feed(sim: Any, sitl: ArdupilotSitl, physics: JsonPhysics, vehicle: Any, seed: int) -> Any:
    from dronevla_cli.mocap.sitl_feed import SitlMocapFeed
    from dronevla_cli.sim.ardupilot_sitl import HOME

    lat, lon, alt_m = (float(x) for x in HOME.split(",")[:3])
    return SitlMocapFeed(sim, sitl, physics, vehicle, seed, home=(lat, lon, alt_m))


def _connect_tcp(vehicle: Any, sitl: ArdupilotSitl, timeout_s: float = 10.0) -> None:
    """The firmware listens on its TCP port shortly after it starts: open it, retrying until then."""
    import time

    t_end = time.monotonic() + timeout_s
    while True:
        try:
            vehicle.open()
            return
        except VehicleError:
            if sitl.exited() is not None:
                raise SitlError(f"the firmware exited with status {sitl.exited()}") from None
            if time.monotonic() > t_end:
                raise
            time.sleep(0.05)


def warm_up(
    backend: ArdupilotBackend, progress: Callable[[str], None] | None = None, anchor: bool = True
) -> float:
    """Fly the pad (motors off) until the EKF has a position and the pre-arm checks pass; then restart
    sim time at 0 and anchor the world frame. The sim seconds it took."""
    vehicle: Any = backend.vehicle  # the MavlinkVehicle on the firmware's port
    sim = backend.sim
    _connect_tcp(vehicle, backend.sitl)
    vehicle.connect(wait_for_position=False)  # the loop below waits for the position, with progress
    if backend.gcs_failsafe is not None:
        set_gcs_failsafe(vehicle, backend.gcs_failsafe, progress)
        backend.gcs_failsafe_confirmed = True
    next_report = 0.0
    while not (vehicle.state.sensors_health & PREARM_OK and vehicle.state.p_ned is not None):
        if sim.t > WARMUP_LIMIT_S:
            raise VehicleError("timeout", "warm-up", f"pre-arm checks still failing after "
                               f"{WARMUP_LIMIT_S:g} s of sim time ({vehicle.last_statustext()})")  # fmt: skip
        if progress is not None and sim.t >= next_report:
            next_report = sim.t + 5.0
            progress(f"ArduPilot EKF warm-up: {sim.t:4.0f} s of sim time ({vehicle.last_statustext()})")
        vehicle.pause(0.1)  # the link serviced, and our heartbeat going out (else: "GCS failsafe on")
    warmup_s = float(backend.physics.restart_sim_clock())
    vehicle.restart_clock()
    if backend.mocap_feed is not None:
        backend.mocap_feed.restart_clock()
    if anchor:  # the world frame where the drone stands: local NED's origin is wherever the EKF put it
        vehicle.anchor_world(np.asarray(sim.drone_state().p_world, dtype=float))
    if progress is not None:
        progress(f"ArduPilot ready after {warmup_s:.0f} s of sim time; the mission clock starts now")
    return warmup_s
