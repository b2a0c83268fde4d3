"""The `--backend sitl` dry-run: the sim world behind the MAVLink bridge, flown through MavlinkVehicle.

    backend = build_sitl_backend(platform, world, mission, seed=3, autopilot="px4")
    ...  # MissionRunner(..., backend, ...).run(); then backend.close()

The bridge and the driver talk over a real UDP socket on 127.0.0.1 (the driver listens on a port the OS
picks; the bridge sends to it). Time is lockstep: the mission's clock is the sim clock, and each
`sleep_until` lets the bridge handle what arrived, fly the sim one control tick at a time and send its
telemetry, which the driver reads before the mission's next tick. So the dry-run is deterministic and
faster than real time, like the `sim` backend; `dronevla sim serve` runs the same bridge in real time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from dronevla_cli.backends.base import Detector, MissionLog, PoseEstimator, Seams, drain_statustext
from dronevla_cli.backends.observers import mission_observers
from dronevla_cli.backends.sim import SimBackend, sim_parts
from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec

if TYPE_CHECKING:
    from dronevla_cli.sim.mavlink_bridge import BridgeParams, MavlinkBridge


class SitlBackend(SimBackend):
    """The sim world flown by a MavlinkVehicle talking to `bridge` (the imitated autopilot) over UDP."""

    bridge: MavlinkBridge

    def seams(self) -> Seams:
        return Seams(vehicle=self.vehicle, link=self.bridge, sim=self.sim)  # a link loss drops the radio

    def poll(self, log: MissionLog) -> None:
        drain_statustext(self.vehicle, log)

    def close(self) -> None:
        self.vehicle.close()
        self.bridge.close()
        super().close()


def bridge_params_for(mission: MissionSpec, autopilot: str) -> BridgeParams:
    """The autopilot's link-loss action set as the mission's failsafe says (return or land)."""
    from dronevla_cli.sim.mavlink_bridge import BridgeParams

    action = "RTL" if mission.safety.failsafe == "return" else "LAND"
    return BridgeParams(nav_dll_act=action, fs_gcs_enable=action)


def build_sitl_backend(
    platform: PlatformConfig,
    world: WorldSpec,
    mission: MissionSpec,
    seed: int,
    autopilot: str,
    *,
    mavlink_out: str | None = None,
    signing_key: bytes | None = None,
    require_signing: bool = False,
    ekf_ready_s: float = 1.0,
    detector: Detector | None = None,
    pose_estimator: PoseEstimator | None = None,
    bystander: bool = False,
) -> SitlBackend:
    """Build the sim world, the bridge imitating `autopilot` (px4 | ardupilot) and the driver on it."""
    from dronevla_cli.sim.mavlink_bridge import LockstepClock, MavlinkBridge
    from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

    if autopilot not in ("px4", "ardupilot"):
        raise ValueError("--backend sitl needs --autopilot px4 or ardupilot")
    base = sim_parts(platform, world, mission, seed, detector, pose_estimator, bystander=bystander)
    sim_vehicle: Any = base.vehicle
    clock = LockstepClock(base.sim)
    # The driver listens on a free port; the bridge (the autopilot) sends to it, as PX4's SITL does.
    vehicle = MavlinkVehicle(
        "udpin:127.0.0.1:0",
        autopilot=autopilot,
        clock=clock,
        geofence=sim_vehicle.geofence,
        stream_hz=platform.rates.control_hz,
        telemetry_hz=platform.rates.control_hz,
        signing_key=signing_key,
        require_signing=require_signing,
    )
    port = vehicle.open()
    try:
        bridge = MavlinkBridge(
            base.sim,
            sim_vehicle,
            autopilot,
            f"udpout:127.0.0.1:{port}",
            params=bridge_params_for(mission, autopilot),
            ekf_ready_s=ekf_ready_s,
            signing_key=signing_key,
            mirror=mavlink_out,
        )
    except BaseException:
        vehicle.close()
        raise
    clock.bridge = bridge
    clock.services.append(vehicle.service)
    backend = SitlBackend(
        base.sim, vehicle, clock, base.camera, base.detector, base.pose_estimator, base.actor
    )
    backend.bridge = bridge
    backend.observers = mission_observers(backend, mission, world)
    return backend
