"""The Vehicle backed by the in-process MuJoCo simulation, with a small autopilot of its own.

    sim = Simulation(platform, world, seed=7)
    clock = SimClock(sim)
    with SimVehicle(sim) as vehicle:
        vehicle.arm(); vehicle.takeoff(1.5)
        while vehicle.telemetry().p_world[2] < 1.45:
            clock.sleep_until(clock.now() + 0.02)

Modes (Telemetry.mode, ArduPilot-like names):
- "TAKEOFF" climbs at `climb_m_s` to the takeoff altitude above where the vehicle stands (like PX4's
  takeoff mode, targets are not taken until it is up), then switches to
- "GUIDED", which follows targets;
- "LAND" descends at `land_speed_m_s` where it is and disarms once landed for `landed_disarm_s`;
- "RTL" flies home at the current altitude at `rtl_speed_m_s`, then lands; the autopilot's own failsafe
  after `gcs_failsafe_s` without a link retraces the path flown instead (SmartRTL), then lands;
- "HOLD" brakes and hovers after `offboard_timeout_s` without targets while the link is lost; the next
  target after the link is back re-engages GUIDED.
Targets are ignored in TAKEOFF, LAND and RTL and while disarmed (the returned `accepted` is False).

State estimation (issue 17): with an `estimator` (vehicle/estimator.py) telemetry carries its pose
estimate, not the truth, and the autopilot flies on it: each position target reaches the sim's
controller (which reads the truth) shifted by the estimate's error, so the vehicle truly ends up where
its estimate is wrong. Without one (`ideal`), telemetry is the truth itself.

Fault injection: `inject_link_loss(start_t, duration_s)`: inside the window no target reaches the
autopilot, commands (arm, land, gripper, ...) raise VehicleError("timeout", ...), and telemetry() keeps
returning the last state received before the loss, its `link_age_s` growing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from dronevla_cli.sim.simulation import Simulation
from dronevla_cli.types import GripperCommand, Setpoint, Telemetry
from dronevla_cli.vehicle.base import Geofence, Vehicle, VehicleError
from dronevla_cli.vehicle.estimator import Estimate, StateEstimator


class _Ramp:
    """A straight move from p0 to p1 at a constant speed: the setpoint and its feed-forward at time t."""

    def __init__(self, p0: np.ndarray, p1: np.ndarray, speed_m_s: float, t0: float, yaw_rad: float):
        self.p0, self.p1 = np.array(p0, dtype=float), np.array(p1, dtype=float)
        self.t0, self.yaw_rad = t0, yaw_rad
        length = float(np.linalg.norm(self.p1 - self.p0))
        self.duration = length / speed_m_s if length > 1e-9 else 0.0
        self.v = (self.p1 - self.p0) / self.duration if self.duration > 0 else np.zeros(3)

    def done(self, t: float) -> bool:
        return t >= self.t0 + self.duration

    def setpoint(self, t: float) -> Setpoint:
        if self.done(t):
            return Setpoint(p_world=self.p1.copy(), yaw_rad=self.yaw_rad)
        return Setpoint(p_world=self.p0 + self.v * (t - self.t0), yaw_rad=self.yaw_rad, v_world=self.v.copy())


class SimVehicle(Vehicle):
    """A Vehicle on a Simulation; its autopilot runs at the sim's control rate (a tick callback)."""

    def __init__(
        self,
        sim: Simulation,
        geofence: Geofence | tuple[float, float, float, float, float] | None = None,
        *,
        climb_m_s: float = 0.5,
        land_speed_m_s: float = 0.4,
        rtl_speed_m_s: float = 0.8,
        landed_disarm_s: float = 0.5,
        offboard_timeout_s: float = 1.0,
        brake_m_s2: float = 3.0,
        geofence_margin_m: float = 0.4,
        gcs_failsafe_s: float = 5.0,
        gcs_failsafe_action: str = "RTL",
        estimator: StateEstimator | None = None,
    ):
        self.sim = sim
        self.estimator = estimator  # None: telemetry is the truth (the `ideal` profile)
        self.geofence = (
            Geofence.of(geofence)
            if geofence is not None
            else Geofence.from_room(sim.world.room, geofence_margin_m)
        )
        self.climb_m_s = climb_m_s
        self.land_speed_m_s = land_speed_m_s
        self.rtl_speed_m_s = rtl_speed_m_s
        self.landed_disarm_s = landed_disarm_s
        self.offboard_timeout_s = offboard_timeout_s
        self.brake_m_s2 = brake_m_s2
        # The autopilot's own ground-station failsafe (ArduCopter FS_GCS_TIMEOUT, 5 s by default): with
        # the link down this long it returns home (or lands) on its own.
        self.gcs_failsafe_s = gcs_failsafe_s
        if gcs_failsafe_action not in ("RTL", "LAND"):
            raise ValueError(f"gcs_failsafe_action must be RTL or LAND, not {gcs_failsafe_action!r}")
        self.gcs_failsafe_action = gcs_failsafe_action
        self._connected = False
        self._mode = "GUIDED"
        self._ramp: _Ramp | None = None
        self._landed_since: float | None = None
        self._link_loss: tuple[float, float] | None = None
        # A stalled position source (mocap): hold on the IMU alone, then the EKF failsafe lands. 8 s is
        # what the real ArduCopter took from the mocap stopping to LAND (tests/ardupilot/test_mocap_firmware).
        self._position_lost_t: float | None = None
        self.ekf_failsafe_s = 8.0
        self._frozen: Telemetry | None = None
        self._last_target_t = 0.0
        self._breadcrumbs: list[np.ndarray] = []  # where GUIDED flight went, for the failsafe's SmartRTL
        self._rtl_queue: list[np.ndarray] = []
        # A mode the mission did not ask for (the failsafes'): the mission yields to it, as with a real
        # autopilot (MavlinkVehicle._watch_mode). The ground-station failsafe's is known only once the
        # link is back and a heartbeat shows it (`_failsafe_mode` until then).
        self.takeover_mode: str | None = None
        self._failsafe_mode: str | None = None
        sim.add_tick_callback(self._tick)

    # --- link --------------------------------------------------------------------------------------------

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    def inject_link_loss(self, start_t: float, duration_s: float) -> None:
        """Lose the link from sim time `start_t` for `duration_s` (see the module docstring)."""
        self._link_loss = (float(start_t), float(start_t) + float(duration_s))

    def inject_position_loss(self, start_t: float) -> None:
        """The autopilot's position source (mocap) stops at sim time `start_t`, for the rest of the flight."""
        self._position_lost_t = float(start_t)

    def _position_lost(self, t: float) -> bool:
        return self._position_lost_t is not None and t >= self._position_lost_t

    def _link_down(self) -> bool:
        if self._link_loss is None:
            return False
        t0, t1 = self._link_loss
        return t0 <= self.sim.t < t1

    def _command(self, where: str) -> None:
        if not self._connected:
            raise VehicleError("not connected", where)
        if self._link_down():
            raise VehicleError("timeout", where, "no acknowledgement: the link is down")

    # --- commands ----------------------------------------------------------------------------------------

    def arm(self) -> None:
        self._command("arm()")
        if self.sim.battery_frac <= 0.0:
            raise VehicleError("denied", "arm()", "battery empty")
        if not self.sim.motors_enabled:
            self.sim.motors_enabled = True
            self._mode = "GUIDED"
            self._ramp = None
            self._landed_since = None

    def disarm(self) -> None:
        self._command("disarm()")
        if self.sim.motors_enabled and not self.sim.drone_state().landed:
            raise VehicleError("denied", "disarm()", "in flight")
        self.sim.motors_enabled = False

    def takeoff(self, alt_m: float) -> None:
        self._command("takeoff()")
        if not self.sim.motors_enabled:
            raise VehicleError("denied", "takeoff()", "not armed")
        s = self.sim.drone_state()
        target, _ = self.geofence.clamp(np.array([s.p_world[0], s.p_world[1], alt_m]))
        self._mode = "TAKEOFF"
        self._start_ramp(target, self.climb_m_s, s.yaw_rad)

    def _send_position_target(self, sp: Setpoint) -> bool:
        return self._send_target("set_position_target()", lambda: self._fly_to(sp))

    def _send_velocity_target(self, v_world: np.ndarray, yaw_rate_rad_s: float) -> bool:
        return self._send_target(
            "set_velocity_target()", lambda: self.sim.set_velocity_setpoint(v_world, yaw_rate_rad_s)
        )

    def _send_target(self, where: str, apply: Callable[[], None]) -> bool:
        """Whether the vehicle follows targets now (False: the autopilot has control); over a live link
        the target is applied and the vehicle flies GUIDED."""
        if not self._connected:
            raise VehicleError("not connected", where)
        if not self._follows_targets():
            return False
        if not self._link_down():
            self._mode = "GUIDED"
            self._ramp = None
            self._last_target_t = self.sim.t
            apply()
        return True

    @property
    def setpoint_age_s(self) -> float:
        """Seconds since this vehicle last took a position or velocity target (for the safety invariant)."""
        return self.sim.t - self._last_target_t

    def _follows_targets(self) -> bool:
        if self._position_lost(self.sim.t):  # no position: targets mean nothing to the autopilot
            return False
        return self.sim.motors_enabled and self._mode in ("GUIDED", "HOLD")

    def hold(self) -> None:
        self._command("hold()")
        self._hold_here()

    def land(self) -> None:
        self._command("land()")
        self._begin_land()

    def return_home(self) -> None:
        self._command("return_home()")
        s = self.sim.drone_state()
        hx, hy = self.sim.layout.home_m
        target, _ = self.geofence.clamp(np.array([hx, hy, s.p_world[2]]))
        self._mode = "RTL"
        self._start_ramp(target, self.rtl_speed_m_s, s.yaw_rad)

    def guided(self) -> None:
        """Take targets again, hovering where the vehicle is until one comes (an autopilot switching back
        to its guided / offboard mode from one of its own)."""
        self._command("guided()")
        self._mode = "GUIDED"
        self._rtl_queue = []
        if self.sim.motors_enabled and not self.sim.drone_state().landed:
            self._hold_here()
        else:
            self._ramp = None

    def smart_rtl(self) -> None:
        """The failsafe return: retrace the path flown (SmartRTL), then land at home."""
        self._command("smart_rtl()")
        self._begin_rtl()

    def gripper(self, command: GripperCommand) -> None:
        self._command("gripper()")
        self.sim.set_gripper(GripperCommand(command) == GripperCommand.CLOSE)

    # --- state -------------------------------------------------------------------------------------------

    def telemetry(self) -> Telemetry:
        if self._link_down():
            if self._frozen is None:
                self._frozen = self._fresh_telemetry()
            # the last telemetry before the link went down, growing older
            return replace(self._frozen, link_age_s=self.sim.t - self._frozen.t)
        self._frozen = None
        self._heard_failsafe()
        return self._fresh_telemetry()

    def _heard_failsafe(self) -> None:
        """The link is up: the first heartbeat after it came back shows the failsafe's mode, if one acted."""
        if self._failsafe_mode is not None and self.takeover_mode is None:
            self.takeover_mode = self._failsafe_mode

    def estimate(self) -> Estimate | None:
        """The autopilot's state estimate now (None without an estimator: the truth is the estimate)."""
        if self.estimator is None:
            return None
        s = self.sim.drone_state()
        return self.estimator.update(s.t, s.p_world, s.v_world, s.q_world_body)

    def _fly_to(self, sp: Setpoint) -> None:
        """A position target to the sim's controller: shifted by the estimate's error, as the autopilot
        flying on its estimate would fly (the controller itself reads the truth)."""
        est = self.estimate()
        if est is not None:
            s = self.sim.drone_state()
            sp = replace(sp, p_world=np.asarray(sp.p_world, dtype=float) - (est.p_world - s.p_world),
                         yaw_rad=sp.yaw_rad - math.remainder(est.yaw_rad - s.yaw_rad, math.tau))  # fmt: skip
        self.sim.set_position_setpoint(sp)

    def _fresh_telemetry(self) -> Telemetry:
        s = self.sim.drone_state()
        est = self.estimate()
        return Telemetry(
            t=s.t,
            p_world=s.p_world if est is None else est.p_world,
            v_world=s.v_world if est is None else est.v_world,
            q_world_body=s.q_world_body if est is None else est.q_world_body,
            yaw_rad=s.yaw_rad if est is None else est.yaw_rad,
            armed=self.sim.motors_enabled,
            mode=self._mode,
            landed=s.landed,
            battery_frac=self.sim.battery_frac,
            link_age_s=0.0,
            gripper_closed=self.sim.gripper_closed,
            holding_object=self.sim.held_object(),
            gripper_gap_m=self.sim.gripper_gap_m(),
        )

    @property
    def mode(self) -> str:
        return self._mode

    # --- the autopilot (one call per control tick) -------------------------------------------------------

    def _start_ramp(self, target: np.ndarray, speed_m_s: float, yaw_rad: float) -> None:
        p = self.sim.drone_state().p_world
        self._ramp = _Ramp(p, target, speed_m_s, self.sim.t, yaw_rad)
        self._fly_to(self._ramp.setpoint(self.sim.t))

    def _hold_here(self) -> None:
        """Brake and hover: hold where the vehicle comes to rest, braking at `brake_m_s2`."""
        s = self.sim.drone_state()
        self._ramp = None
        stop = s.p_world + s.v_world * (float(np.linalg.norm(s.v_world)) / (2.0 * self.brake_m_s2))
        self._fly_to(Setpoint(p_world=self.geofence.clamp(stop)[0], yaw_rad=s.yaw_rad))

    def _begin_rtl(self) -> None:
        """The autopilot's own return (on a lost link): retrace the path flown, as ArduCopter's
        SmartRTL does, so it keeps the clearances the mission planned; then land at home."""
        self._mode = "RTL"
        # Never below the altitude it began at: the path flown may have gone down to the table, and a
        # held object hanging under the gripper would now meet it (a choice; ArduCopter retraces in 3D).
        z0 = float(self.sim.drone_state().p_world[2])
        self._rtl_queue = [np.array([b[0], b[1], max(float(b[2]), z0)]) for b in reversed(self._breadcrumbs)]
        self._next_rtl_leg()

    def _next_rtl_leg(self) -> None:
        s = self.sim.drone_state()
        if not self._rtl_queue:
            self._begin_land()
            return
        target, _ = self.geofence.clamp(self._rtl_queue.pop(0))
        self._start_ramp(target, self.rtl_speed_m_s, s.yaw_rad)

    def _position_failsafe(self, t: float) -> None:
        """Position lost in flight: hold where it is, then (EKF failsafe) land."""
        if self._mode in ("GUIDED", "TAKEOFF", "RTL"):
            self._mode = "HOLD"
            self._hold_here()
            self.takeover_mode = "HOLD"  # not asked for: the mission yields and watches it land
        elif self._mode == "HOLD" and t - self._position_lost_t >= self.ekf_failsafe_s:
            self._begin_land()

    def _begin_land(self) -> None:
        s = self.sim.drone_state()
        self._mode = "LAND"
        self._landed_since = None
        # Aim a little below the floor so the legs settle; the landed check then disarms.
        ground = np.array([s.p_world[0], s.p_world[1], -self.sim.geometry.leg_bottom_z - 0.3])
        self._start_ramp(ground, self.land_speed_m_s, s.yaw_rad)

    def _tick(self, t: float) -> None:
        if self.estimator is not None:  # the estimate follows the truth at least once per control tick
            self.estimate()
        if self._position_lost(t) and self.sim.motors_enabled:
            self._position_failsafe(t)
        if self._link_down():
            if self._frozen is None:
                self._frozen = self._fresh_telemetry()
            if self._mode == "GUIDED" and t - self._last_target_t >= self.offboard_timeout_s:
                self._mode = "HOLD"
                self._hold_here()
            t_lost = self._link_loss[0] if self._link_loss is not None else t
            if (
                self._mode in ("GUIDED", "HOLD")
                and t - t_lost >= self.gcs_failsafe_s
                and self.sim.motors_enabled
            ):
                if self.gcs_failsafe_action == "RTL":
                    self._begin_rtl()
                else:
                    self._begin_land()
                self._failsafe_mode = self._mode
        else:
            self._heard_failsafe()
        if not self.sim.motors_enabled:
            return
        if self._mode == "GUIDED" and not self._link_down():
            p = self.sim.drone_state().p_world
            if not self._breadcrumbs or np.linalg.norm(p - self._breadcrumbs[-1]) > 0.3:
                self._breadcrumbs.append(p.copy())
        if self._ramp is not None:
            self._fly_to(self._ramp.setpoint(t))
            if self._mode == "RTL" and self._ramp.done(t):
                if self._rtl_queue:
                    self._next_rtl_leg()
                else:
                    self._begin_land()
            elif self._mode == "TAKEOFF" and self._ramp.done(t):
                self._mode = "GUIDED"  # at altitude: hover there and take targets
                self._ramp = None
        if self._mode == "LAND":
            if self.sim.drone_state().landed:
                if self._landed_since is None:
                    self._landed_since = t
                if t - self._landed_since >= self.landed_disarm_s:
                    self.sim.motors_enabled = False
                    self._ramp = None
            else:
                self._landed_since = None
