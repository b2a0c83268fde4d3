"""The Vehicle over MAVLink: a ground station for PX4 (offboard) and ArduPilot (GUIDED), via pymavlink.

    from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle
    with MavlinkVehicle("udpin:0.0.0.0:14550", autopilot="auto") as vehicle:   # waits for a heartbeat
        vehicle.arm(); vehicle.takeoff(1.5)
        vehicle.set_position_target(np.array([1.0, 0.0, 1.5]), yaw_rad=0.0)
        vehicle.land()

What it does on the wire:
- waits for the vehicle's first HEARTBEAT (timeout, clear error), takes the autopilot from it, sends our
  GCS HEARTBEAT at 1 Hz and asks for its telemetry with MAV_CMD_SET_MESSAGE_INTERVAL;
- every command is a COMMAND_LONG answered by COMMAND_ACK: resent (confirmation + 1) when no ACK comes,
  retried while the answer is "temporarily rejected", a VehicleError otherwise;
- PX4: SET_POSITION_TARGET_LOCAL_NED is streamed at `stream_hz` from arming on, so the stream runs before
  the switch to OFFBOARD (PX4 refuses the switch without it); NAV_LAND, NAV_RETURN_TO_LAUNCH;
- ArduPilot: GUIDED, arm, NAV_TAKEOFF, targets, LAND and RTL modes;
- world ENU <-> local NED here and nowhere else (`local_origin_world`: where local NED's origin is in the
  world; indoors that is the motion-capture frame the autopilot's estimator is fed with).

Liveness: the stream and our heartbeat go out only while the mission loop is alive, i.e. calls
telemetry() or sends a target at least every `loop_timeout_s`. If the loop hangs or dies, both stop and
the autopilot's own offboard-loss / GCS failsafe takes over (a link that kept streaming for a dead
program would defeat it).

Timing: with a real-time clock an I/O thread reads the link and streams; with a lockstep clock (the
in-process SITL, `clock.lockstep` is True) there is no thread: the clock calls `service()` after each
step of the simulated autopilot, so a dry-run is deterministic and faster than real time.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from dronevla_cli.clock import Clock, WallClock
from dronevla_cli.geometry import (
    enu_to_ned,
    ned_to_enu,
    quat_ned_frd_to_enu_flu,
    rotmat_from_rpy,
    rotmat_to_quat,
    yaw_enu_to_ned,
)
from dronevla_cli.types import GripperCommand, Setpoint, Telemetry
from dronevla_cli.vehicle.base import Geofence, Vehicle, VehicleError
from dronevla_cli.vehicle.mavlink_io import (
    ConnectionStringError,
    ardupilot_mode,
    enable_signing,
    mavlink,
    mode_name,
    open_link,
    parse_connection,
    px4_mode,
    result_name,
)

AUTOPILOTS = {"px4": mavlink.MAV_AUTOPILOT_PX4, "ardupilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}
_IGNORE_ACCEL = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
# Position + velocity feed-forward + yaw; and velocity + yaw rate.
TYPE_MASK_POSITION = _IGNORE_ACCEL | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
TYPE_MASK_VELOCITY = (
    _IGNORE_ACCEL
    | mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
)
# Mode names (pymavlink's) in which the vehicle follows our targets.
FOLLOWS_TARGETS = {"px4": {"OFFBOARD"}, "ardupilot": {"GUIDED"}}
RETRYABLE = {mavlink.MAV_RESULT_TEMPORARILY_REJECTED}
LANDED_STATES = {mavlink.MAV_LANDED_STATE_ON_GROUND}
_IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS


@dataclass
class _State:
    """What the vehicle last told us; times are on the driver's clock."""

    autopilot: str | None = None
    system: int = 0
    component: int = 0
    base_mode: int = 0
    custom_mode: int = 0
    mode: str = "UNKNOWN"
    armed: bool = False
    system_status: int = 0
    p_ned: np.ndarray | None = None
    v_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q_ned_frd: np.ndarray | None = None
    unsupported: int | None = None  # the MAV_AUTOPILOT of a heartbeat from an autopilot we do not drive
    has_quaternion: bool = False
    landed_state: int = mavlink.MAV_LANDED_STATE_UNDEFINED
    battery_frac: float | None = None
    voltage_v: float | None = None
    sensors_health: int = 0
    sensors_present: int = 0
    last_rx_t: float | None = None
    signed_rx: int = 0
    signed_unverified: int = 0
    version: object | None = None
    mav_type: int | None = None  # the HEARTBEAT's MAV_TYPE: ArduPilot's mode numbers depend on it


class _Ramp:
    """A straight climb from p0 to p1 at `speed_m_s` (PX4 offboard take-off); setpoint at time t."""

    def __init__(self, p0: np.ndarray, p1: np.ndarray, speed_m_s: float, t0: float, yaw_rad: float):
        self.p0, self.p1, self.t0, self.yaw_rad = p0, p1, t0, yaw_rad
        d = float(np.linalg.norm(p1 - p0))
        self.duration = d / speed_m_s if d > 1e-9 else 0.0
        self.v = (p1 - p0) / self.duration if self.duration > 0 else np.zeros(3)

    def setpoint(self, t: float) -> Setpoint:
        if t >= self.t0 + self.duration:
            return Setpoint(p_world=self.p1.copy(), yaw_rad=self.yaw_rad)
        return Setpoint(p_world=self.p0 + self.v * (t - self.t0), yaw_rad=self.yaw_rad, v_world=self.v.copy())


class MavlinkVehicle(Vehicle):
    """A PX4 or ArduPilot vehicle over a MAVLink link (see the module docstring)."""

    def __init__(
        self,
        connect: str,
        *,
        autopilot: str = "auto",
        clock: Clock | None = None,
        geofence: Geofence | tuple[float, float, float, float, float] = (-50.0, 50.0, -50.0, 50.0, 30.0),
        local_origin_world: tuple[float, float, float] = (0.0, 0.0, 0.0),
        heartbeat_timeout_s: float = 5.0,
        position_timeout_s: float = 60.0,
        command_timeout_s: float = 1.0,
        command_retries: int = 3,
        arm_timeout_s: float = 15.0,
        offboard_timeout_s: float = 5.0,
        stream_hz: float = 20.0,
        telemetry_hz: float = 50.0,
        loop_timeout_s: float = 0.5,
        takeoff_climb_m_s: float = 0.5,
        brake_m_s2: float = 3.0,
        signing_key: bytes | None = None,
        require_signing: bool = False,
        gripper=None,
        source_system: int = 255,
        source_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
    ):
        if autopilot not in ("auto", *AUTOPILOTS):
            raise ValueError(f"autopilot must be auto, px4 or ardupilot, not {autopilot!r}")
        if stream_hz < 2.0:
            raise ValueError("stream_hz must be at least 2 (PX4 leaves offboard below 2 Hz)")
        self.endpoint = parse_connection(connect)  # a malformed string fails here, before anything opens
        self.requested_autopilot = autopilot
        self.clock: Clock = clock if clock is not None else WallClock()
        self.lockstep = bool(getattr(self.clock, "lockstep", False))
        self.geofence = Geofence.of(geofence)
        self.origin = np.asarray(local_origin_world, dtype=float)
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.position_timeout_s = position_timeout_s
        self.command_timeout_s = command_timeout_s
        self.command_retries = command_retries
        self.arm_timeout_s = arm_timeout_s
        self.offboard_timeout_s = offboard_timeout_s
        self.stream_period_s = 1.0 / stream_hz
        self.telemetry_hz = telemetry_hz
        self.loop_timeout_s = loop_timeout_s
        self.takeoff_climb_m_s = takeoff_climb_m_s
        self.brake_m_s2 = brake_m_s2
        self.signing_key = signing_key
        self.require_signing = require_signing
        self.dynamixel = gripper
        self.source_system, self.source_component = source_system, source_component
        self.link = None
        self.state = _State()
        self.statustext: collections.deque[tuple[float, int, str]] = collections.deque(maxlen=200)
        self._new_statustext: collections.deque[tuple[float, int, str]] = collections.deque(maxlen=200)
        self.rx_counts: collections.Counter[str] = collections.Counter()
        self.params: dict[str, float] = {}  # PARAM_VALUE answers, by name
        self._statustext_count = 0  # STATUSTEXT received so far (the deque above keeps only the last 200)
        self._acks: dict[int, tuple[int, int]] = {}
        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._kick_t = -math.inf
        self._last_hb_tx = -math.inf
        self._first_hb_tx: float | None = None  # when our first heartbeat went out
        self._last_sp_tx = -math.inf
        self._stream: tuple[str, object] | None = None  # ("position", Setpoint) | ("velocity", (v, r)) | ramp
        self._ramp: _Ramp | None = None
        self._offboard_wanted = False
        self._last_offboard_ask = -math.inf
        self._gripper_closed = False
        self._asked_mode: str | None = None  # the last mode the autopilot accepted from us
        self._pending_mode: str | None = None  # the mode being asked for, until its answer
        self.takeover_mode: str | None = None  # a mode we did not ask for, seen while armed
        self.takeover_t: float | None = None
        self.stream_started_t: float | None = None  # when the current stream began (tests, vehicle check)

    # --- link --------------------------------------------------------------------------------------------

    @property
    def is_connected(self) -> bool:
        return self.link is not None and self.state.autopilot is not None

    @property
    def autopilot(self) -> str | None:
        return self.state.autopilot

    def connect(self, wait_for_position: bool = True) -> None:
        """Open the link, wait for the first heartbeat, ask for telemetry; VehicleError on silence."""
        if self.is_connected:
            return
        self.open()
        self._kick()
        if not self.lockstep:
            self._stop.clear()
            self._thread = threading.Thread(target=self._io_loop, name="mavlink-io", daemon=True)
            self._thread.start()
        try:
            if not self._wait(lambda: self.state.autopilot is not None, self.heartbeat_timeout_s):
                if self.state.unsupported is not None:
                    enum = mavlink.enums["MAV_AUTOPILOT"]
                    raise VehicleError(
                        "unsupported",
                        "connect()",
                        f"the vehicle's autopilot is "
                        f"{enum[self.state.unsupported].name}; dronevla drives PX4 and ArduPilot",
                    )
                dropped = self.signing_counts()
                if dropped["unsigned_dropped"] or dropped["bad_signature"]:
                    raise VehicleError(
                        "unsigned" if dropped["unsigned_dropped"] else "bad signature",
                        "connect()",
                        f"the vehicle on {self.endpoint} is there, but its messages were dropped: "
                        f"{dropped['unsigned_dropped']} unsigned, {dropped['bad_signature']} signed with "
                        "another key; set up signing on it with this key, or leave the key out",
                    )
                raise VehicleError(
                    "timeout",
                    "connect()",
                    f"no HEARTBEAT from a vehicle on {self.endpoint} within "
                    f"{self.heartbeat_timeout_s:g} s: is the autopilot on, and the address and "
                    f"port right?",
                )
            if self.requested_autopilot != "auto" and self.state.autopilot != self.requested_autopilot:
                raise VehicleError(
                    "mismatch",
                    "connect()",
                    f"--autopilot {self.requested_autopilot} but the vehicle says it is "
                    f"{self.state.autopilot}",
                )
            if self._request_streams():
                self._request(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            if wait_for_position and not self._wait(
                lambda: self.state.p_ned is not None and self.state.q_ned_frd is not None,
                self.position_timeout_s,
            ):
                raise VehicleError(
                    "timeout",
                    "connect()",
                    f"no LOCAL_POSITION_NED / ATTITUDE_QUATERNION within {self.position_timeout_s:g}"
                    f" s: the autopilot has no position estimate yet ({self.last_statustext()})",
                )
        except BaseException:
            self.close()
            raise

    def open(self) -> int:
        """Open the socket or port (idempotent); the local port it is bound to (0 for serial)."""
        if self.link is None:
            try:
                self.link = open_link(self.endpoint, self.source_system, self.source_component)
            except ConnectionStringError as exc:
                # Well formed, but the OS refused it: no such device, connection refused, port in use.
                raise VehicleError("cannot open", "connect()", str(exc)) from None
            if self.signing_key is not None:
                enable_signing(self.link, self.signing_key)
        sock = getattr(self.link, "port", None)
        return int(sock.getsockname()[1]) if hasattr(sock, "getsockname") else 0

    def _request_streams(self) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL for what telemetry() needs (ArduPilot sends none unasked);
        False when the vehicle does not answer commands at all."""
        hz = self.telemetry_hz
        for msg_id, rate in (
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, hz),
            (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, hz),
            (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0),
            (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 2.0),
            (mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0),
        ):
            if not self._request(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate) and (
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL not in self._acks
            ):
                return False  # not answered at all: asking for the others would only wait as long again
        return True

    def _request(self, cmd: int, *params: float) -> bool:
        """A command whose refusal is not fatal (a message rate, a message): whether it was accepted."""
        try:
            self.command(cmd, *params, where="connect()")
        except VehicleError:
            return False
        return True

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.link is not None:
            self.link.close()
            self.link = None
        self.state.autopilot = None
        if self.dynamixel is not None:
            self.dynamixel.close()

    def restart_clock(self) -> None:
        """The clock was set back (the ArduPilot backend restarts sim time after its warm-up): forget the
        times of the old timeline, so heartbeats, the stream and link ages go on from the new one."""
        with self._lock:
            now = self.clock.now()
            self._kick_t = now
            self._last_hb_tx = self._last_sp_tx = self._last_offboard_ask = -math.inf
            self._first_hb_tx = now - 10.0 if self._first_hb_tx is not None else None  # heard long since
            self.stream_started_t = None
            if self.state.last_rx_t is not None:
                self.state.last_rx_t = now

    def anchor_world(self, p_world: np.ndarray) -> None:
        """Anchor the world frame: the vehicle is at `p_world` now (local NED's origin follows from where
        the autopilot's estimator says it is). Call it on the pad, before arming."""
        with self._lock:
            if self.state.p_ned is None:
                raise VehicleError("no position", "anchor_world()", "no LOCAL_POSITION_NED yet to anchor to")
            self.origin = np.asarray(p_world, dtype=float) - ned_to_enu(self.state.p_ned)

    def _check_start_in_fence(self) -> None:
        """Pre-arm: refuse a start outside the geofence (a wrong local_origin_world would otherwise fly
        the vehicle to the fence as soon as a target is clamped). Without a position yet there is nothing
        to check: the autopilot refuses to arm then, and says why."""
        if self.state.p_ned is None:
            return
        p = self._position_world()
        fence = self.geofence
        if not (fence.x_min <= p[0] <= fence.x_max and fence.y_min <= p[1] <= fence.y_max):
            raise VehicleError(
                "denied", "arm()",
                f"the vehicle is at ({p[0]:.2f}, {p[1]:.2f}) m in the world, outside the geofence "
                f"x {fence.x_min:g}..{fence.x_max:g}, y {fence.y_min:g}..{fence.y_max:g}: check where it "
                "stands and the world anchor (local_origin_world)",
            )  # fmt: skip

    def _statustext_since(self, n_before: int) -> str:
        """The STATUSTEXT received after the `n_before`-th one (what the autopilot said about a command)."""
        with self._lock:
            new = self._statustext_count - n_before
            texts = [text for _, _, text in list(self.statustext)[-new:]] if new > 0 else []
        return "; ".join(texts[-3:]) if texts else "no STATUSTEXT since the command"

    def last_statustext(self) -> str:
        return self.statustext[-1][2] if self.statustext else "no STATUSTEXT received"

    def drain_statustext(self) -> list[tuple[float, int, str]]:
        """STATUSTEXT received since the last call: (t, severity, text), for the mission log."""
        with self._lock:
            out = list(self._new_statustext)
            self._new_statustext.clear()
        return out

    def signing_counts(self) -> dict[str, int]:
        """With a signing key: messages dropped for coming unsigned or signed with another key, and those
        that passed (pymavlink counts a bad signature as a rejection too)."""
        sig = getattr(getattr(self.link, "mav", None), "signing", None)
        if sig is None or self.signing_key is None:
            return {"unsigned_dropped": 0, "bad_signature": 0, "good": 0}
        bad = int(sig.badsig_count)
        return {"unsigned_dropped": max(int(sig.reject_count) - bad, 0), "bad_signature": bad,
                "good": int(sig.goodsig_count)}  # fmt: skip

    @property
    def link_signed(self) -> bool:
        """Signing is on and the vehicle's messages arrive with valid signatures."""
        return self.signing_key is not None and self.state.signed_rx > 0

    # --- the I/O loop ------------------------------------------------------------------------------------

    def _io_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.link.select(0.005)
                self.service()
            except (OSError, ValueError, AttributeError):  # the link was closed under us: the loop ends
                if self._stop.is_set() or self.link is None:
                    return
                time.sleep(0.01)

    def service(self) -> None:
        """Read everything waiting on the link; send our heartbeat and the stream when they are due."""
        link = self.link
        if link is None:
            return
        with self._lock:
            while True:
                msg = link.recv_match(blocking=False)
                if msg is None:
                    break
                self._handle(msg)
            now = self.clock.now()
            alive = now - self._kick_t <= self.loop_timeout_s
            if alive and now - self._last_hb_tx >= 1.0:
                self._last_hb_tx = now
                if self._first_hb_tx is None:
                    self._first_hb_tx = now
                link.mav.heartbeat_send(
                    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
                )
            if alive and self._stream is not None and now - self._last_sp_tx >= self.stream_period_s - 1e-6:
                self._transmit_stream(now)
            elif not alive:
                self.stream_started_t = None
            self._cond.notify_all()

    def ingest(self, msg) -> None:
        """Take one message as if it had arrived on the link (e.g. replaying a recorded .tlog)."""
        with self._lock:
            self._handle(msg)

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        st = self.state
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return  # another ground station
            if st.autopilot is None:
                names = {v: k for k, v in AUTOPILOTS.items()}
                if msg.autopilot not in names:
                    st.unsupported = msg.autopilot
                    return
                st.autopilot = names[msg.autopilot]
                st.system, st.component = src, msg.get_srcComponent()
            if src != st.system:
                return
            st.base_mode, st.custom_mode, st.system_status = msg.base_mode, msg.custom_mode, msg.system_status
            st.mav_type = msg.type
            st.mode = mode_name(msg.autopilot, msg.base_mode, msg.custom_mode, msg.type)
            st.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self._watch_mode()
        elif st.autopilot is None or src != st.system:
            return
        elif kind == "PARAM_VALUE":  # answers to PARAM_REQUEST_READ and PARAM_SET (raw: see mavlink_failsafe)
            self.params[msg.param_id] = float(msg.param_value)
        elif kind == "LOCAL_POSITION_NED":
            st.p_ned = np.array([msg.x, msg.y, msg.z], dtype=float)
            st.v_ned = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        elif kind == "ATTITUDE_QUATERNION":
            st.q_ned_frd = np.array([msg.q1, msg.q2, msg.q3, msg.q4], dtype=float)
            st.has_quaternion = True
        elif kind == "ATTITUDE" and not st.has_quaternion:  # an autopilot asked only for ATTITUDE
            st.q_ned_frd = rotmat_to_quat(rotmat_from_rpy(msg.roll, msg.pitch, msg.yaw))
        elif kind == "EXTENDED_SYS_STATE":
            st.landed_state = msg.landed_state
        elif kind == "SYS_STATUS":
            if msg.battery_remaining >= 0:
                st.battery_frac = msg.battery_remaining / 100.0
            st.voltage_v = msg.voltage_battery / 1000.0 if msg.voltage_battery != 65535 else None
            st.sensors_present, st.sensors_health = (
                msg.onboard_control_sensors_present,
                msg.onboard_control_sensors_health,
            )
        elif kind == "BATTERY_STATUS":
            if msg.battery_remaining >= 0:
                st.battery_frac = msg.battery_remaining / 100.0
        elif kind == "COMMAND_ACK":
            if msg.target_system in (0, self.source_system):  # not an answer to another ground station
                self._acks[msg.command] = (msg.result, msg.progress)
        elif kind == "STATUSTEXT":
            item = (self.clock.now(), msg.severity, msg.text)
            self.statustext.append(item)
            self._new_statustext.append(item)
            self._statustext_count += 1
        elif kind == "AUTOPILOT_VERSION":
            st.version = msg
        st.last_rx_t = self.clock.now()
        if msg.get_signed():  # a signature checked against our key
            st.signed_rx += 1
        elif msg.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED:
            st.signed_unverified += 1  # signed, but we have no key to check it with
        self.rx_counts[kind] += 1

    def _watch_mode(self) -> None:
        """In the air, a mode we did not ask for (its failsafe's RTL or LAND, a pilot's LOITER) means the
        autopilot has taken over: remember the first such mode for the mission, which then yields."""
        st = self.state
        if not st.armed or self._asked_mode is None or self.takeover_mode or st.mode in self._modes_asked():
            return
        if st.autopilot == "px4" and st.mode == "LOITER" and self._offboard_wanted:
            return  # PX4's Hold on a late setpoint stream: ours to take back (see _follows)
        self.takeover_mode = st.mode
        self.takeover_t = self.clock.now()

    def _modes_asked(self) -> tuple[str | None, ...]:
        # A HEARTBEAT can show the new mode before its COMMAND_ACK arrives: the one being asked counts too.
        return (self._asked_mode, self._pending_mode)

    def yield_control(self) -> None:
        """The autopilot has taken over: send no more targets and never ask for OFFBOARD again; the
        heartbeat goes on (telemetry() keeps the link alive) so it sees that we are still watching."""
        with self._lock:
            self._offboard_wanted = False
            self._stop_stream()

    def _kick(self) -> None:
        """The mission loop is alive: keep the stream and the heartbeat going."""
        self._kick_t = self.clock.now()

    def _wait(self, predicate, timeout_s: float) -> bool:
        """Wait for `predicate()` on the driver's clock (lockstep: by stepping the simulated autopilot)."""
        deadline = self.clock.now() + timeout_s
        wall_deadline = time.monotonic() + max(timeout_s, 0.0) * 20 + 5.0  # a lockstep clock that never moves
        while True:
            with self._lock:
                if predicate():
                    return True
                if self.clock.now() >= deadline or time.monotonic() > wall_deadline:
                    return False
                self._kick()
                if not self.lockstep:
                    self._cond.wait(timeout=0.02)
            if self.lockstep:
                self.clock.sleep_until(self.clock.now() + 0.01)

    def _wait_for_time(self, dt_s: float) -> None:
        t_end = self.clock.now() + dt_s
        self._wait(lambda: self.clock.now() >= t_end, dt_s + 1.0)

    def pause(self, dt_s: float) -> None:
        """Wait `dt_s` on the driver's clock while the link is serviced (scripts, vehicle check)."""
        self._wait_for_time(dt_s)

    # --- commands ----------------------------------------------------------------------------------------

    def _require(self, where: str) -> None:
        if not self.is_connected:
            raise VehicleError("not connected", where)

    def command(self, cmd: int, *params: float, where: str = "command()", retry_for_s: float = 0.0) -> int:
        """Send COMMAND_LONG `cmd` and wait for its ACK: resent (confirmation + 1) when none comes,
        repeated while temporarily rejected (or, within `retry_for_s`, refused); VehicleError unless
        accepted. An IN_PROGRESS answer extends the wait, up to `command_retries` more periods."""
        self._require(where)
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        n_text0 = self._statustext_count
        now = self.clock.now()
        t_end = now + retry_for_s
        t_busy = now + 3 * self.command_timeout_s  # how long "temporarily rejected" is waited out
        confirmation = 0
        while True:
            with self._lock:
                self._acks.pop(cmd, None)
                self.link.mav.command_long_send(
                    self.state.system, self.state.component, cmd, confirmation, *p
                )
            for _ in range(self.command_retries + 1):
                if self._wait(
                    lambda: self._acks.get(cmd, (_IN_PROGRESS,))[0] != _IN_PROGRESS, self.command_timeout_s
                ):
                    break
                if cmd not in self._acks:  # nothing at all: send it again
                    break
            if cmd not in self._acks or self._acks[cmd][0] == _IN_PROGRESS:
                confirmation += 1
                if confirmation > self.command_retries:
                    hint = ""
                    if self.signing_key is None and self.state.signed_unverified > 0:
                        hint = ": the vehicle signs its messages and ignores unsigned commands; give its key"
                    raise VehicleError(
                        "timeout",
                        where,
                        f"no COMMAND_ACK for {_cmd_name(cmd)} after {self.command_retries + 1} tries{hint}",
                    )
                continue
            result = self._acks[cmd][0]
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return result
            now = self.clock.now()
            if now < t_end or (result in RETRYABLE and now < max(t_end, t_busy)):
                self._wait_for_time(0.2)
                continue
            said = self._statustext_since(n_text0)
            raise VehicleError(result_name(result), where, f"{_cmd_name(cmd)}: {said}")

    def set_mode(self, name: str, where: str = "set_mode()", retry_for_s: float = 0.0) -> None:
        """MAV_CMD_DO_SET_MODE with the autopilot's numbers for mode `name` (pymavlink's names)."""
        self._require(where)
        self._pending_mode = name
        try:
            self._send_set_mode(name, where, retry_for_s)
        finally:
            self._pending_mode = None
        with self._lock:
            self.state.mode = name
            self._asked_mode = name

    def _send_set_mode(self, name: str, where: str, retry_for_s: float) -> None:
        if self.state.autopilot == "px4":
            _, main, sub = px4_mode(name)
            self.command(
                mavlink.MAV_CMD_DO_SET_MODE,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                main,
                sub,
                where=where,
                retry_for_s=retry_for_s,
            )
        else:
            self.command(
                mavlink.MAV_CMD_DO_SET_MODE,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                ardupilot_mode(name, self.state.mav_type),
                where=where,
                retry_for_s=retry_for_s,
            )

    def arm(self) -> None:
        self._require("arm()")
        if self.require_signing and not self.link_signed:
            raise VehicleError("denied", "arm()", "the link is not signed and --require-signing is set")
        self._check_start_in_fence()
        self._wait_heard("arm()")
        if self.state.autopilot == "ardupilot":
            self.set_mode("GUIDED", "arm()")
        else:
            self._hold_stream(self._position_world())  # PX4: the stream runs from here on
        # An autopilot that is not ready yet (estimator, sensors) refuses; it says why in STATUSTEXT.
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, where="arm()", retry_for_s=self.arm_timeout_s)
        with self._lock:
            self.state.armed = True

    def _wait_heard(self, where: str, heard_s: float = 1.5) -> None:
        """ArduPilot refuses to arm ("GCS failsafe on") until it has seen our heartbeat: wait until the
        first one went out `heard_s` ago (the arm's own retry covers the rest)."""

        def heard() -> bool:
            return self._first_hb_tx is not None and self.clock.now() - self._first_hb_tx >= heard_s

        if not heard() and not self._wait(heard, heard_s + 1.0):
            raise VehicleError("timeout", where, "our heartbeat has not gone out: is the mission loop alive?")

    def disarm(self) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, where="disarm()")
        with self._lock:
            self.state.armed = False
            self._stop_stream()

    def takeoff(self, alt_m: float) -> None:
        self._require("takeoff()")
        p = self._position_world()
        target, _ = self.geofence.clamp(np.array([p[0], p[1], alt_m]))
        yaw = self.telemetry().yaw_rad
        if self.state.autopilot == "ardupilot":
            with self._lock:
                self._stop_stream()  # GUIDED takes no targets until the take-off is done
            self.command(
                mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, float(target[2] - p[2]), where="takeoff()"
            )
            return
        # PX4 offboard: the stream (running since arm) must be there before OFFBOARD is accepted.
        with self._lock:
            if self._stream is None:
                self._hold_stream(p, yaw)
        self._engage_offboard("takeoff()")
        with self._lock:
            self._ramp = _Ramp(p, target, self.takeoff_climb_m_s, self.clock.now(), yaw)
            self._stream = ("ramp", None)

    def _engage_offboard(self, where: str) -> None:
        self._offboard_wanted = True
        self.set_mode("OFFBOARD", where, retry_for_s=self.offboard_timeout_s)

    def _send_position_target(self, sp: Setpoint) -> bool:
        self._require("set_position_target()")
        with self._lock:
            self._kick()
            if not self.state.armed or not self._targets_wanted():
                return False
            self._ramp = None
            self._set_stream(("position", sp))
            return self._follows()

    def _send_velocity_target(self, v_world: np.ndarray, yaw_rate_rad_s: float) -> bool:
        self._require("set_velocity_target()")
        with self._lock:
            self._kick()
            if not self.state.armed or not self._targets_wanted():
                return False
            self._ramp = None
            self._set_stream(("velocity", (np.asarray(v_world, dtype=float), float(yaw_rate_rad_s))))
            return self._follows()

    def _targets_wanted(self) -> bool:
        """Targets go out unless we handed the vehicle to one of its own modes (land, return)."""
        return self._stream is not None or self.state.mode in FOLLOWS_TARGETS[self.state.autopilot]

    def _follows(self) -> bool:
        follows = self.state.mode in FOLLOWS_TARGETS[self.state.autopilot]
        now = self.clock.now()
        if (
            not follows
            and self.state.autopilot == "px4"
            and self._offboard_wanted
            and self.state.mode == "LOITER"
            and now - self._last_offboard_ask >= 1.0
        ):
            # PX4 dropped to Hold (offboard loss); the stream is back, so ask for OFFBOARD again, without
            # waiting here for the answer.
            self._last_offboard_ask = now
            _, main, sub = px4_mode("OFFBOARD")
            self.link.mav.command_long_send(
                self.state.system,
                self.state.component,
                mavlink.MAV_CMD_DO_SET_MODE,
                0,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                main,
                sub,
                0,
                0,
                0,
                0,
            )
        return follows

    def hold(self) -> None:
        """Brake and hover: a target at the stopping point where the vehicle follows targets, else its
        own hold (PX4 Hold; ArduPilot: GUIDED at the stopping point)."""
        self._require("hold()")
        tel = self.telemetry()
        speed = float(np.linalg.norm(tel.v_world))
        stop, _ = self.geofence.clamp(tel.p_world + tel.v_world * speed / (2.0 * self.brake_m_s2))
        if self.state.mode in FOLLOWS_TARGETS[self.state.autopilot]:
            with self._lock:
                self._ramp = None
                self._set_stream(("position", Setpoint(p_world=stop, yaw_rad=tel.yaw_rad)))
            return
        if self.state.autopilot == "px4":
            self.set_mode("LOITER", "hold()")
        else:
            self.set_mode("GUIDED", "hold()")
            with self._lock:
                self._set_stream(("position", Setpoint(p_world=stop, yaw_rad=tel.yaw_rad)))

    def land(self) -> None:
        self._require("land()")
        if self.state.autopilot == "px4":
            self._pending_mode = "LAND"
            try:
                self.command(mavlink.MAV_CMD_NAV_LAND, where="land()")
            finally:
                self._pending_mode = None
            with self._lock:
                self.state.mode = self._asked_mode = "LAND"
        else:
            self.set_mode("LAND", "land()")
        with self._lock:
            self._offboard_wanted = False
            self._stop_stream()

    def return_home(self) -> None:
        self._require("return_home()")
        if self.state.autopilot == "px4":
            self._pending_mode = "RTL"
            try:
                self.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, where="return_home()")
            finally:
                self._pending_mode = None
            with self._lock:
                self.state.mode = self._asked_mode = "RTL"
        else:
            self.set_mode("RTL", "return_home()")
        with self._lock:
            self._offboard_wanted = False
            self._stop_stream()

    def check_gripper(self) -> str | None:
        """Pre-flight: open the gripper; why the mission cannot grasp (e.g. no gripper configured on the
        autopilot, GRIP_ENABLE 0), or None."""
        try:
            self.gripper(GripperCommand.OPEN)
        except VehicleError as exc:
            return f"gripper pre-flight check failed: {exc} (is a gripper configured, GRIP_ENABLE 1?)"
        return None

    def gripper(self, command: GripperCommand) -> None:
        closed = GripperCommand(command) == GripperCommand.CLOSE
        if self.dynamixel is not None:
            self.dynamixel.set_closed(closed)
        else:
            action = mavlink.GRIPPER_ACTION_GRAB if closed else mavlink.GRIPPER_ACTION_RELEASE
            self.command(mavlink.MAV_CMD_DO_GRIPPER, 1, action, where="gripper()")
        self._gripper_closed = closed

    # --- the stream --------------------------------------------------------------------------------------

    def _hold_stream(self, p_world: np.ndarray, yaw_rad: float | None = None) -> None:
        with self._lock:
            yaw = self.telemetry().yaw_rad if yaw_rad is None else yaw_rad
            self._ramp = None
            self._set_stream(("position", Setpoint(p_world=np.asarray(p_world, dtype=float), yaw_rad=yaw)))

    def _set_stream(self, item: tuple[str, object]) -> None:
        if self._stream is None:
            self.stream_started_t = self.clock.now()
        self._stream = item
        self._transmit_stream(self.clock.now())

    def _stop_stream(self) -> None:
        self._stream = None
        self._ramp = None
        self.stream_started_t = None

    def _transmit_stream(self, now: float) -> None:
        if self._stream is None or self.link is None:
            return
        kind, value = self._stream
        st = self.state
        t_ms = int(now * 1000) & 0xFFFFFFFF
        if kind == "velocity":
            v, yaw_rate = value
            v_ned = enu_to_ned(v)
            self.link.mav.set_position_target_local_ned_send(
                t_ms,
                st.system,
                st.component,
                mavlink.MAV_FRAME_LOCAL_NED,
                TYPE_MASK_VELOCITY,
                0,
                0,
                0,
                *v_ned,
                0,
                0,
                0,
                0,
                -yaw_rate,
            )
        else:
            sp = self._ramp.setpoint(now) if kind == "ramp" and self._ramp is not None else value
            p_ned = enu_to_ned(sp.p_world - self.origin)
            v_ned = enu_to_ned(sp.v_world)
            self.link.mav.set_position_target_local_ned_send(
                t_ms,
                st.system,
                st.component,
                mavlink.MAV_FRAME_LOCAL_NED,
                TYPE_MASK_POSITION,
                *p_ned,
                *v_ned,
                0,
                0,
                0,
                yaw_enu_to_ned(sp.yaw_rad),
                0,
            )
        self._last_sp_tx = now

    # --- state -------------------------------------------------------------------------------------------

    def _position_world(self) -> np.ndarray:
        p = self.state.p_ned
        if p is None:
            raise VehicleError("no position", "telemetry()", "the vehicle has sent no LOCAL_POSITION_NED yet")
        return ned_to_enu(p) + self.origin

    def telemetry(self) -> Telemetry:
        """The latest state in world ENU; `link_age_s` is the time since anything came from the vehicle."""
        with self._lock:
            self._kick()
            st = self.state
            now = self.clock.now()
            q = st.q_ned_frd if st.q_ned_frd is not None else np.array([1.0, 0.0, 0.0, 0.0])
            q_enu = quat_ned_frd_to_enu_flu(q)
            w, x, y, z = q_enu
            yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            p = ned_to_enu(st.p_ned) + self.origin if st.p_ned is not None else self.origin.copy()
            landed = st.landed_state in LANDED_STATES
            return Telemetry(
                t=now,
                p_world=p,
                v_world=ned_to_enu(st.v_ned),
                q_world_body=q_enu,
                yaw_rad=yaw,
                armed=st.armed,
                mode=st.mode,
                landed=landed,
                battery_frac=1.0 if st.battery_frac is None else st.battery_frac,
                link_age_s=math.inf if st.last_rx_t is None else max(now - st.last_rx_t, 0.0),
                gripper_closed=self._gripper_closed,
            )


def _cmd_name(cmd: int) -> str:
    enum = mavlink.enums["MAV_CMD"]
    return enum[cmd].name if cmd in enum else f"command {cmd}"
