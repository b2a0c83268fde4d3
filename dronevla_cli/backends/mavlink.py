"""The `--backend mavlink` flight: a real vehicle over MAVLink, a real camera and models, on the wall clock.

    with build_mavlink_backend(platform, world, mission, "udpin:0.0.0.0:14550", autopilot="auto") as backend:
        MissionRunner(..., backend, ...).run()

There is no simulation behind it (`backend.sim` is None): no ground truth is logged and of the safety
invariants only the geofence and the setpoint stream are checked. It flies on the wall clock
(`realtime`): the grasp policy and the detector run on worker threads.

Perception is built before the link opens, so a missing model or camera fails
before anything talks to the vehicle; then the driver connects and the pre-flight checks of
`dronevla vehicle check` run on the same link, and a failing one refuses the mission.

The autopilot's own link-loss failsafe (ArduCopter FS_GCS_ENABLE / FS_GCS_TIMEOUT, PX4 NAV_DLL_ACT /
COM_DL_LOSS_T; vehicle.mavlink_failsafe) is one of those checks. Off, as the firmware ships it, and with
every other check passing, it is set from the mission's `safety.failsafe` and confirmed by its PARAM_VALUE
echo before anything can arm; the owner's own failsafe is kept and said so; neither confirmed: refused
(exit 3), the vehicle left disarmed. What was used goes into the mission log (`autopilot_params`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from dronevla_cli.backends.base import (
    Backend,
    BackendError,
    Camera,
    Detector,
    MissionLog,
    PoseEstimator,
    drain_statustext,
)
from dronevla_cli.backends.observers import mission_observers
from dronevla_cli.clock import Clock, WallClock
from dronevla_cli.config import MissionSpec, PlatformConfig, SafetySpec, WorldSpec
from dronevla_cli.geometry import Geofence, camera_mount_transform
from dronevla_cli.types import Telemetry
from dronevla_cli.vehicle.base import Vehicle

PREFLIGHT_LISTEN_S = 2.0  # long enough to measure 50 Hz telemetry rates, short enough to wait for
HEARTBEAT_TIMEOUT_S = 10.0  # as `dronevla vehicle check`


class MavlinkBackendError(BackendError):
    """The real backend cannot be built: a bad sensor choice (usage, `exit_code` 2) or a vehicle that
    does not answer or fails a pre-flight check (`exit_code` 3)."""


class MavlinkBackend(Backend):
    """A real vehicle: a MavlinkVehicle, a real camera and real perception, on the wall clock."""

    realtime = True

    def __init__(self, vehicle: Vehicle, clock: Clock, camera: Camera, detector: Detector,
                 pose_estimator: PoseEstimator) -> None:  # fmt: skip
        super().__init__(vehicle, clock, camera, detector, pose_estimator)
        self.check: Any = None  # the pre-flight CheckReport
        self.link_failsafe: Any = None  # the GcsFailsafe in use (vehicle.mavlink_failsafe), confirmed
        self.link_failsafe_set = False  # True: we set it from the mission; False: the vehicle's own
        self._failsafe_logged = False

    def poll(self, log: MissionLog) -> None:
        if not self._failsafe_logged and self.link_failsafe is not None:
            self._failsafe_logged = True  # what the autopilot's failsafe was, once, in the mission log
            log.log_event("autopilot_params", **self.link_failsafe.event(), set=self.link_failsafe_set,
                          confirmed=True)  # fmt: skip
        drain_statustext(self.vehicle, log)

    def advance(self, t: float, telemetry: Telemetry) -> None:
        add_pose = getattr(self.camera, "add_pose", None)  # a camera that stamps frames with the pose
        if add_pose is not None:
            add_pose(t, telemetry.p_world, telemetry.q_world_body)

    def close(self) -> None:
        for part in (self.detector, self.camera, self.vehicle):
            close = getattr(part, "close", None)
            if close is not None:
                close()


class _Since:
    """`clock`'s time since `restart()`: the mission's (and camera's) time starts after the pre-flight
    checks, so a log camera plays its flight from the mission's first tick and the mission time limit
    does not count the checks. The driver keeps the underlying clock: its timeouts are its own."""

    def __init__(self, clock: Clock) -> None:
        self._clock, self._t0 = clock, clock.now()

    def restart(self) -> None:
        self._t0 = self._clock.now()

    def now(self) -> float:
        return self._clock.now() - self._t0

    def sleep_until(self, t: float) -> None:
        self._clock.sleep_until(t + self._t0)


def check_sensor_choices(platform: PlatformConfig) -> None:
    """A clear usage error for a camera or model that needs the simulation."""
    cam, det, pose = platform.camera, platform.perception.detector, platform.perception.pose_estimator
    if cam.type == "sim":
        raise MavlinkBackendError(
            "--backend mavlink flies a real vehicle: the sim camera does not exist there; "
            "use --camera realsense or --camera log:PATH"
        )
    if det.type == "oracle" and cam.type != "log":
        raise MavlinkBackendError(
            "the oracle detector reads the simulator's segmentation, which a RealSense does not give: "
            "use --detector grounding-dino (or --camera log:PATH of a dry-run log)"
        )
    if pose.type == "sim":
        raise MavlinkBackendError(
            "the sim pose estimator reads the simulated person: with --backend mavlink use --pose mediapipe"
        )


def build_perception(platform: PlatformConfig, clock: Any, seed: int) -> tuple[Any, Any, Any]:
    """(camera, detector, pose estimator) as the config names them, the camera on `clock`;
    MavlinkBackendError when one is missing or cannot work with the others."""
    from dronevla_cli.perception.errors import UnavailableError
    from dronevla_cli.perception.factory import build_camera, build_detector, build_pose_estimator
    from dronevla_cli.perception.threaded import ThreadedDetector

    check_sensor_choices(platform)
    mount = platform.camera.mount
    T_body_cam = camera_mount_transform(mount.offset_m, math.radians(mount.pitch_down_deg))  # noqa: N806
    camera = detector = None
    try:
        camera = build_camera(platform.camera, T_body_cam, clock)
        if platform.perception.detector.type == "oracle" and not getattr(camera, "has_segmentation", False):
            raise MavlinkBackendError(
                f"{getattr(platform.camera, 'log', platform.camera.type)}: the oracle detector needs the "
                "log's segmentation (/truth/segmentation, in sim dry-run logs); use --detector grounding-dino"
            )
        # A real flight does not wait for the model: it detects in a worker thread, which reports a
        # frame the detector fails on (the oracle on a log frame without segmentation) and goes on.
        detector = build_detector(platform.perception.detector, seed=seed, threaded=True)
        if not isinstance(detector, ThreadedDetector):
            detector = ThreadedDetector(detector, max_hz=platform.perception.detector.max_hz)
        pose = build_pose_estimator(platform.perception.pose_estimator)
    except BaseException as exc:
        for part in (detector, camera):
            if part is not None and hasattr(part, "close"):
                part.close()
        if isinstance(exc, UnavailableError):
            raise MavlinkBackendError(str(exc)) from None
        raise
    return camera, detector, pose


def preflight_failure(report: Any) -> str:
    """One line: every failed check and why."""
    failed = [f"{i.name} {i.value} ({i.why})" if i.why else f"{i.name} {i.value}" for i in report.items
              if i.ok is False]  # fmt: skip
    return f"pre-flight check on {report.connect} failed, not arming: " + "; ".join(failed)


def preflight(
    vehicle: Any, connect: str, safety: SafetySpec, *, listen_s: float = PREFLIGHT_LISTEN_S,
    require_signing: bool = False,
) -> tuple[Any, Any, bool]:  # fmt: skip
    """`dronevla vehicle check` on a connected, disarmed MavlinkVehicle, then its link-loss failsafe: kept
    where the owner set one, set from `safety.failsafe` and confirmed where it is off. (the CheckReport, the
    GcsFailsafe in use, whether we set it); MavlinkBackendError (exit 3) naming every failed check."""
    from dronevla_cli.vehicle.check import LINK_FAILSAFE, CheckReport, check_vehicle
    from dronevla_cli.vehicle.mavlink_failsafe import FailsafeError, ensure_link_failsafe

    report = check_vehicle(vehicle, CheckReport(connect), listen_s=listen_s, require_signing=require_signing)
    reading = report.link_failsafe
    others_fail = any(i.ok is False and i.name != LINK_FAILSAFE for i in report.items)
    if others_fail or not (report.passed or reading.disabled):
        raise MavlinkBackendError(preflight_failure(report), exit_code=3)  # nothing written
    try:
        used, was_set = ensure_link_failsafe(vehicle, safety, reading)
    except FailsafeError as exc:
        raise MavlinkBackendError(str(exc), exc.exit_code) from None
    item = next(i for i in report.items if i.name == LINK_FAILSAFE)  # now: what is used, and whence
    how = "set and confirmed" if was_set else "kept"
    item.value, item.ok, item.why = f"{how}: {used.describe()}", True, ""
    return report, used, was_set


def build_mavlink_backend(
    platform: PlatformConfig,
    world: WorldSpec,
    mission: MissionSpec,
    connect: str,
    *,
    autopilot: str = "auto",
    seed: int = 0,
    signing_key: bytes | None = None,
    require_signing: bool = False,
    listen_s: float = PREFLIGHT_LISTEN_S,
    progress: Callable[[str], None] | None = None,
) -> MavlinkBackend:
    """Perception, the vehicle on `connect`, then the pre-flight checks and the autopilot's link-loss
    failsafe (`preflight`; `progress` is told which failsafe is in use); MavlinkBackendError if one fails."""
    from dronevla_cli.vehicle.base import VehicleError
    from dronevla_cli.vehicle.mavlink_io import ConnectionStringError
    from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

    if autopilot not in ("auto", "px4", "ardupilot"):
        raise MavlinkBackendError(f"--autopilot must be auto, px4 or ardupilot, not {autopilot!r}")
    clock = WallClock()  # the driver's I/O thread; the camera and the mission loop read `mission_clock`
    mission_clock = _Since(clock)
    geofence = Geofence.from_world(world, mission)
    try:
        vehicle = MavlinkVehicle(
            connect,
            autopilot=autopilot,
            clock=clock,
            geofence=geofence,
            heartbeat_timeout_s=HEARTBEAT_TIMEOUT_S,
            stream_hz=platform.rates.control_hz,
            telemetry_hz=platform.rates.control_hz,
            signing_key=signing_key,
            require_signing=require_signing,
        )
    except (ConnectionStringError, ValueError) as exc:
        raise MavlinkBackendError(f"--connect: {exc}") from None
    camera, detector, pose = build_perception(platform, mission_clock, seed)
    backend = MavlinkBackend(vehicle, mission_clock, camera, detector, pose)
    backend.observers = mission_observers(backend, mission, world)
    try:
        try:
            vehicle.connect(wait_for_position=False)
        except VehicleError as exc:
            raise MavlinkBackendError(str(exc), exit_code=3) from None
        backend.check, backend.link_failsafe, backend.link_failsafe_set = preflight(
            vehicle, connect, mission.safety, listen_s=listen_s, require_signing=require_signing
        )
        if progress is not None:
            how = "set and confirmed" if backend.link_failsafe_set else "kept"
            progress(f"link-loss failsafe {how}: {backend.link_failsafe.describe()}")
    except BaseException:
        backend.close()
        raise
    mission_clock.restart()
    return backend
