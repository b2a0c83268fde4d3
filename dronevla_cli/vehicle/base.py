"""The Vehicle interface every backend implements (sim, MAVLink PX4 / ArduPilot).

    from dronevla_cli.vehicle.sim_vehicle import SimVehicle
    with SimVehicle(sim) as vehicle:            # connect() ... close()
        vehicle.arm(); vehicle.takeoff(1.5)
        sent = vehicle.set_position_target(np.array([9.0, 0.0, 1.5]), yaw_rad=0.0)
        sent.setpoint.p_world, sent.clamped     # what really went out, and whether the fence moved it

A Vehicle reports and obeys; it never decides mission logic. Targets are world ENU, SI units. Every
target goes through the geofence box (room minus a margin, z in [z_min, z_max]) before it is sent, and
the caller gets back what was actually sent. Failures raise VehicleError(result, where).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from types import TracebackType

import numpy as np

from dronevla_cli.geometry import BRAKE_M_S2, VEHICLE_RESPONSE_S, Geofence  # noqa: F401  (Geofence: re-exported)
from dronevla_cli.types import GripperCommand, Setpoint, Telemetry


class VehicleError(Exception):
    """A vehicle refused or failed a command: `result` says what happened, `where` which call."""

    def __init__(self, result: str, where: str, detail: str = ""):
        self.result = result
        self.where = where
        self.detail = detail
        super().__init__(f"{where}: {result}" + (f" ({detail})" if detail else ""))


@dataclass(frozen=True, eq=False)
class PositionTargetSent:
    """What `set_position_target` sent: the setpoint after the geofence, and whether the fence moved it.

    `accepted` is False when the vehicle's mode does not follow targets (disarmed, LAND, RTL).
    """

    setpoint: Setpoint
    clamped: bool
    accepted: bool = True


@dataclass(frozen=True, eq=False)
class VelocityTargetSent:
    """What `set_velocity_target` sent (m/s world, rad/s) and whether the geofence changed it."""

    v_world: np.ndarray
    yaw_rate_rad_s: float
    clamped: bool
    accepted: bool = True


class Vehicle(ABC):
    """A quadrotor with a gripper, driven by targets. Use as a context manager: connect ... close.

    Implementations provide the abstract methods; `set_position_target` and `set_velocity_target` apply
    the geofence here and hand the result to `_send_position_target` / `_send_velocity_target`.
    """

    geofence: Geofence

    def __enter__(self) -> Vehicle:
        self.connect()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    @property
    @abstractmethod
    def is_connected(self) -> bool: ...

    @abstractmethod
    def connect(self) -> None:
        """Open the link; raise VehicleError if the vehicle does not answer."""

    @abstractmethod
    def close(self) -> None:
        """Release the link (idempotent)."""

    @abstractmethod
    def arm(self) -> None: ...

    @abstractmethod
    def disarm(self) -> None:
        """Stop the motors; refused (VehicleError) in flight."""

    @abstractmethod
    def takeoff(self, alt_m: float) -> None:
        """Climb to `alt_m` above the floor where the vehicle stands; returns at once (watch telemetry)."""

    def set_position_target(
        self, p_world: np.ndarray, yaw_rad: float, v_world: np.ndarray | None = None
    ) -> PositionTargetSent:
        """Fly to `p_world` (m) facing `yaw_rad`, with feed-forward `v_world` (m/s); returns what was sent."""
        p, clamped = self.geofence.clamp(p_world)
        v = np.zeros(3) if v_world is None else np.array(v_world, dtype=float)
        if clamped:
            # A clamped target is a stop at the fence: no feed-forward that would carry on through it.
            v, _ = self.geofence.limit_velocity(p, v, tolerance_m=0.0)
        sp = Setpoint(p_world=p, yaw_rad=float(yaw_rad), v_world=v)
        accepted = self._send_position_target(sp)
        return PositionTargetSent(setpoint=sp, clamped=clamped, accepted=accepted)

    def set_velocity_target(self, v_world: np.ndarray, yaw_rate_rad_s: float) -> VelocityTargetSent:
        """Fly at `v_world` (m/s) turning at `yaw_rate_rad_s`; no velocity out through the geofence."""
        v, clamped = self.geofence.limit_velocity(
            self.telemetry().p_world, v_world, brake_m_s2=BRAKE_M_S2, response_s=VEHICLE_RESPONSE_S
        )
        accepted = self._send_velocity_target(v, float(yaw_rate_rad_s))
        return VelocityTargetSent(
            v_world=v, yaw_rate_rad_s=float(yaw_rate_rad_s), clamped=clamped, accepted=accepted
        )

    @abstractmethod
    def _send_position_target(self, sp: Setpoint) -> bool:
        """Send an already fenced setpoint; return whether the vehicle's mode follows it."""

    @abstractmethod
    def _send_velocity_target(self, v_world: np.ndarray, yaw_rate_rad_s: float) -> bool: ...

    @abstractmethod
    def hold(self) -> None:
        """Stop and hover where the vehicle is."""

    @abstractmethod
    def land(self) -> None:
        """Descend where the vehicle is and disarm on touchdown."""

    @abstractmethod
    def return_home(self) -> None:
        """Fly home at the current altitude, then land."""

    @abstractmethod
    def gripper(self, command: GripperCommand) -> None: ...

    @abstractmethod
    def telemetry(self) -> Telemetry: ...
