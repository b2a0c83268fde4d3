"""The MuJoCo sim vehicle behind a MAVLink endpoint that behaves like PX4 or like ArduCopter (a SITL).

    dronevla sim serve --autopilot px4 --seed 3 --mavlink udpout:127.0.0.1:14550     # real time

    bridge = MavlinkBridge(sim, SimVehicle(sim), "px4", "udpout:127.0.0.1:14550")
    clock = LockstepClock(sim, bridge)         # in-process: the bridge steps the sim when the mission sleeps
    bridge.serve(stop=threading.Event())       # standalone: steps the sim in real time

What it imitates, with each autopilot's numbers (see NOTES.md):
- HEARTBEAT 1 Hz (MAV_TYPE_QUADROTOR; MAV_AUTOPILOT_PX4 or _ARDUPILOTMEGA; base_mode armed flag; the
  custom_mode numbers: PX4 main mode << 16 | sub mode << 24, ArduCopter GUIDED 4, RTL 6, LAND 9);
- COMMAND_LONG / COMMAND_INT -> COMMAND_ACK: DO_SET_MODE, COMPONENT_ARM_DISARM, NAV_TAKEOFF, NAV_LAND,
  NAV_RETURN_TO_LAUNCH, DO_REPOSITION, DO_GRIPPER, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE; SET_MODE;
- telemetry at the rates asked for (PX4 streams by default, ArduPilot sends nothing unasked and is
  asked by SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM or its SR0_* parameters):
  LOCAL_POSITION_NED (only once the estimator has a position), ATTITUDE_QUATERNION, ATTITUDE,
  EXTENDED_SYS_STATE, SYS_STATUS, BATTERY_STATUS, GPS_RAW_INT, GLOBAL_POSITION_INT, HOME_POSITION;
  STATUSTEXT saying why a command was refused;
- arming rules: no arming before the estimator is ready (`ekf_ready_s`), on an empty battery, or in a
  mode that is not armable; no disarming in flight unless forced;
- PX4: OFFBOARD refused unless a SET_POSITION_TARGET_LOCAL_NED came within COM_OF_LOSS_T (PX4's
  offboardCheck.cpp: one recent setpoint is enough); COM_OF_LOSS_T (1 s) without setpoints in
  OFFBOARD -> COM_OBL_RC_ACT (stock 0, Position mode: with no RC, as here, Hold; Return or Land);
  COM_DL_LOSS_T without a GCS heartbeat -> NAV_DLL_ACT (RTL or Land), unless COM_DLL_EXCEPT's bit 2
  exempts the Offboard mode the user chose (an offboard-loss Hold keeps that intention); on disarming,
  back to the last armable mode asked for (the next arm works);
- the PARAM protocol for the parameters modelled (sim/autopilot_params.py);
- ArduCopter: GUIDED holds a single target; a velocity target stops after GUID_TIMEOUT (3 s);
  FS_GCS_TIMEOUT (5 s) without a GCS heartbeat -> FS_GCS_ENABLE's action (RTL, SmartRTL or Land);
- MAVLink 2 signing: with a key, unsigned or wrongly signed messages are dropped, ours are signed.

Local NED's origin is the world origin (indoors the autopilot's estimator runs in the room's frame).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from dronevla_cli.geometry import (
    enu_to_ned,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_to_rotmat,
    rpy_from_rotmat,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from dronevla_cli.sim.autopilot_params import ParamServer
from dronevla_cli.types import GripperCommand
from dronevla_cli.vehicle.base import VehicleError
from dronevla_cli.vehicle.mavlink_io import (
    ardupilot_mode,
    enable_signing,
    mavlink,
    mavutil,
    open_link,
    parse_connection,
    px4_custom_mode,
    px4_mode,
)
from dronevla_cli.vehicle.sim_vehicle import SimVehicle

M = mavlink
FORCE_DISARM = 21196  # COMPONENT_ARM_DISARM param2 that forces a disarm in flight
# Messages the bridge can send on a schedule, and each autopilot's default rate (Hz; None: not unasked).
TELEMETRY = {
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: {"px4": 30.0, "ardupilot": None},
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: {"px4": 50.0, "ardupilot": None},
    M.MAVLINK_MSG_ID_ATTITUDE: {"px4": 10.0, "ardupilot": None},
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: {"px4": 5.0, "ardupilot": None},
    M.MAVLINK_MSG_ID_SYS_STATUS: {"px4": 1.0, "ardupilot": None},
    M.MAVLINK_MSG_ID_BATTERY_STATUS: {"px4": 1.0, "ardupilot": None},
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: {"px4": 5.0, "ardupilot": None},
    M.MAVLINK_MSG_ID_HOME_POSITION: {"px4": 0.5, "ardupilot": None},
    M.MAVLINK_MSG_ID_GPS_RAW_INT: {"px4": 1.0, "ardupilot": None},
}
# ArduCopter's REQUEST_DATA_STREAM groups (GCS_Mavlink.cpp's STREAM_* lists) of the messages modelled.
AP_STREAM_GROUPS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_GPS_RAW_INT,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    ),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_BATTERY_STATUS,),
}
# Where the local origin is on the Earth (PX4 SITL's default home), for the global messages a stock
# client (MAVSDK, QGroundControl) needs: flat-earth offsets are exact enough for a room.
HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = 47.397742, 8.545594, 488.0
EARTH_RADIUS_M = 6_378_137.0
PARAM_MESSAGES = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET")
PARAM_ENCODING = {  # how PARAM_VALUE carries integers (sim/autopilot_params.py)
    "px4": M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    "ardupilot": M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
}
FIRMWARE = {"px4": (1, 15, 0), "ardupilot": (4, 5, 0)}  # the versions whose behaviour is imitated
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
CELLS, CELL_FULL_V, CELL_EMPTY_V = 4, 4.2, 3.5
# ArduCopter's base_mode as a real one sends it (fixtures/README.md): 89 disarmed, 217 armed.
AP_BASE_MODE = (
    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | M.MAV_MODE_FLAG_GUIDED_ENABLED
    | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
)
PX4_MODES = {"OFFBOARD", "LOITER", "LAND", "RTL", "TAKEOFF", "POSCTL", "ALTCTL", "MANUAL", "STABILIZED"}
AP_MODES = {"GUIDED", "LAND", "RTL", "SMART_RTL", "BRAKE", "LOITER", "STABILIZE", "ALT_HOLD", "POSHOLD"}
AP_NOT_ARMABLE = {"LAND", "RTL", "SMART_RTL", "BRAKE"}
HOLD_MODES = {
    "LOITER",
    "BRAKE",
    "POSCTL",
    "ALTCTL",
    "MANUAL",
    "STABILIZED",
    "STABILIZE",
    "ALT_HOLD",
    "POSHOLD",
}


@dataclass
class BridgeParams:
    """The autopilot parameters the bridge honours (PX4 / ArduCopter names; defaults are theirs)."""

    com_of_loss_t: float = 1.0  # PX4: offboard setpoints missing this long -> Hold
    com_dl_loss_t: float = 10.0  # PX4: no GCS heartbeat this long -> NAV_DLL_ACT
    nav_dll_act: str = "RTL"  # PX4: RTL (NAV_DLL_ACT 2), LAND (3) or NONE (0, PX4's own default: disabled)
    com_obl_rc_act: str = "POSITION"  # PX4: the offboard-loss action (autopilot_params.PX4_OBL_ACT), stock 0
    com_dll_except: int = 0  # PX4: modes exempt from the data-link-loss failsafe (bit 2: Offboard), stock 0
    fs_gcs_timeout: float = 5.0  # ArduCopter: no GCS heartbeat this long -> FS_GCS_ENABLE
    # ArduCopter: RTL (FS_GCS_ENABLE 1), SMART_RTL (3: SmartRTL or RTL; ArduCopter/Parameters.cpp), LAND (5),
    # or NONE (0, the stock value). The real firmware flies plain RTL for 1 (tests/ardupilot/test_contract).
    # These defaults are a mission's (sitl.bridge_params_for), not stock: a stock vehicle's test sets NONE.
    fs_gcs_enable: str = "RTL"
    guid_timeout: float = 3.0  # ArduCopter: a velocity target lapses after this long
    # PX4 engages OFFBOARD once a setpoint is younger than COM_OF_LOSS_T (offboardCheck.cpp); a longer
    # stream can be demanded here, as PX4's docs advise clients (0: PX4's own rule)
    offboard_min_stream_s: float = 0.0
    mis_takeoff_alt: float = 2.5  # PX4: the take-off height when NAV_TAKEOFF's param7 is NaN (MAVSDK's)


class MavlinkBridge:
    """One simulated autopilot on one MAVLink link (see the module docstring)."""

    def __init__(
        self,
        sim,
        vehicle: SimVehicle,
        autopilot: str,
        connect: str = "udpout:127.0.0.1:14550",
        *,
        params: BridgeParams | None = None,
        ekf_ready_s: float = 1.0,
        signing_key: bytes | None = None,
        mirror: str | None = None,
        system: int = 1,
        component: int = M.MAV_COMP_ID_AUTOPILOT1,
    ):
        if autopilot not in ("px4", "ardupilot"):
            raise ValueError(f"the bridge imitates px4 or ardupilot, not {autopilot!r}")
        self.sim, self.vehicle, self.autopilot = sim, vehicle, autopilot
        self.params = params or BridgeParams()
        self.ekf_ready_s = ekf_ready_s
        self.system, self.component = system, component
        endpoint = parse_connection(connect)
        self.link = open_link(endpoint, system, component)
        if endpoint.kind == "udpout":
            self.link.port.bind(("", 0))  # a local port from the start (`port`), not only after a first send
        self.signing_key = signing_key
        if signing_key is not None:
            enable_signing(self.link, signing_key)
        self.mirror = open_link(parse_connection(mirror), system, component) if mirror else None
        if self.mirror is not None:
            self.link.mav.set_send_callback(self._copy_to_mirror)
        self.param_server = ParamServer(autopilot, self.params, self._set_stream_rate)
        self.vehicle.connect()
        self.mode = "LOITER" if autopilot == "px4" else "STABILIZE"
        self._mode_after_disarm = self.mode  # PX4 leaves a landing mode on disarm; ArduPilot stays
        self._was_armed = False
        self._failsafe_rtl = False
        self._user_mode = self.mode
        self.intervals: dict[int, float | None] = {
            k: (1.0 / v[autopilot] if v[autopilot] else None) for k, v in TELEMETRY.items()
        }
        self._next_tx: dict[int, float] = {k: 0.0 for k in TELEMETRY}
        self._next_hb = 0.0
        self._last_sp_t = -math.inf
        self._stream_since = -math.inf
        self._velocity_since: float | None = None
        self._last_gcs_t: float | None = None
        self._cmd_frame: int | None = None  # the frame of the COMMAND_INT being handled (None: COMMAND_LONG)
        self._link_loss: tuple[float, float] | None = None
        self.events: list[tuple[float, str]] = []  # what happened, for tests and the serve console
        self.rx_counts: dict[str, int] = {}

    # --- the link ----------------------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The local port of the bridge's socket."""
        return int(self.link.port.getsockname()[1])

    @property
    def rejected_unsigned(self) -> int:
        """Messages dropped for a missing or wrong signature."""
        return int(self.link.mav.signing.reject_count + self.link.mav.signing.badsig_count)

    def _copy_to_mirror(self, msg, *args, **kwargs) -> None:  # noqa: ARG002
        self.mirror.write(msg.get_msgbuf())

    def inject_link_loss(self, start_t: float, duration_s: float) -> None:
        """Drop every message both ways from sim time `start_t` for `duration_s` (a radio out of range)."""
        self._link_loss = (float(start_t), float(start_t) + float(duration_s))
        self._event(f"link loss injected for {duration_s:.1f} s")

    def _link_down(self) -> bool:
        return self._link_loss is not None and self._link_loss[0] <= self.sim.t < self._link_loss[1]

    def close(self) -> None:
        for link in (self.link, self.mirror):
            if link is not None:
                link.close()
        self.mirror = None

    def _event(self, text: str) -> None:
        self.events.append((self.sim.t, text))

    def _say(self, severity: int, text: str) -> None:
        self._event(text)
        if not self._link_down():
            self.link.mav.statustext_send(severity, text.encode()[:50])

    # --- time --------------------------------------------------------------------------------------------

    def step_to(self, t: float) -> None:
        """Handle what arrived, then fly the sim to `t` one control tick at a time, failsafes and telemetry
        after each."""
        self._receive()
        dt = self.sim.control_dt
        while self.sim.t < t - 1e-9:
            t_next = min(t, (math.floor(self.sim.t / dt + 1e-6) + 1) * dt)
            self.sim.advance_to(t_next)
            self._follow_vehicle_mode()
            self._failsafes()
            self._transmit_due()

    def serve(
        self, stop: threading.Event | None = None, duration_s: float | None = None, on_event=None
    ) -> None:
        """Run in real time until `stop` is set or `duration_s` has passed; `on_event(t, text)` per event."""
        wall0, sim0 = time.monotonic(), self.sim.t
        seen = 0
        while (stop is None or not stop.is_set()) and (duration_s is None or self.sim.t - sim0 < duration_s):
            self.step_to(self.sim.t + self.sim.control_dt)
            if on_event is not None:
                for t, text in self.events[seen:]:
                    on_event(t, text)
                seen = len(self.events)
            ahead = (self.sim.t - sim0) - (time.monotonic() - wall0)
            if ahead > 0:  # what arrives meanwhile waits for the next tick, at most one control period
                time.sleep(ahead)

    # --- incoming ----------------------------------------------------------------------------------------

    def _receive(self) -> None:
        while True:
            msg = self.link.recv_match(blocking=False)
            if msg is None:
                break
            if self._link_down():
                continue
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            self.rx_counts[kind] = self.rx_counts.get(kind, 0) + 1
            if kind == "HEARTBEAT":
                if msg.type == M.MAV_TYPE_GCS:
                    self._last_gcs_t = self.sim.t
            elif kind == "COMMAND_LONG":
                if self._for_me(msg):
                    self._cmd_frame = None
                    self._command(msg, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                        msg.param6, msg.param7))  # fmt: skip
            elif kind == "COMMAND_INT":  # the same commands; x, y arrive as integers (degE7 for lat/lon)
                if self._for_me(msg):
                    self._cmd_frame = msg.frame
                    self._command(msg, (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x),
                                        float(msg.y), msg.z))  # fmt: skip
            elif kind == "SET_MODE" and msg.target_system in (0, self.system):
                self._set_mode_numbers(msg.custom_mode)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED" and self._for_me(msg):
                self._setpoint(msg)
            elif kind == "REQUEST_DATA_STREAM" and self._for_me(msg):
                self._request_data_stream(msg)
            elif kind in PARAM_MESSAGES and self._for_me(msg):
                self.param_server.handle(self.link.mav, msg)
        if self.mirror is not None:
            while self.mirror.recv_match(blocking=False) is not None:
                pass  # a watching ground station; it does not command

    def _for_me(self, msg) -> bool:
        return msg.target_system in (0, self.system) and msg.target_component in (0, self.component)

    def _command(self, msg, p: tuple[float, ...]) -> None:
        cmd = msg.command
        handler = {
            M.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm,
            M.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            M.MAV_CMD_NAV_LAND: lambda p: self._enter_mode("LAND"),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p: self._enter_mode("RTL"),
            M.MAV_CMD_DO_GRIPPER: self._cmd_gripper,
            M.MAV_CMD_DO_REPOSITION: self._cmd_reposition,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p: self._cmd_request_message((148.0,)),
        }.get(cmd)
        try:
            result = M.MAV_RESULT_UNSUPPORTED if handler is None else handler(p)
        except (ValueError, OverflowError):  # NaN or out-of-range where a number is needed: refused
            self._say(M.MAV_SEVERITY_WARNING, f"command {cmd}: invalid parameter")
            result = M.MAV_RESULT_DENIED
        if not self._link_down():
            self.link.mav.command_ack_send(cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        if cmd == M.MAV_CMD_REQUEST_MESSAGE and result == M.MAV_RESULT_ACCEPTED:
            self._send_message(int(p[0]))
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES and result == M.MAV_RESULT_ACCEPTED:
            self._send_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def _cmd_set_mode(self, p) -> int:
        if self.autopilot == "px4":
            return self._set_mode_numbers((int(p[1]) << 16) | (int(p[2]) << 24))
        return self._set_mode_numbers(int(p[1]))

    def _set_mode_numbers(self, custom_mode: int) -> int:
        if self.autopilot == "px4":
            name = mavutil.interpret_px4_mode(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)
        else:
            name = mavutil.mode_mapping_acm.get(custom_mode, "")
        return self._enter_mode(name)

    def _ekf_ready(self) -> bool:
        return self.sim.t >= self.ekf_ready_s

    def _in_air(self) -> bool:
        return self.sim.motors_enabled and not self.sim.drone_state().landed

    def _enter_mode(self, name: str) -> int:
        """Switch to mode `name` if the autopilot would; the MAV_RESULT it would answer."""
        known = PX4_MODES if self.autopilot == "px4" else AP_MODES
        if name not in known:
            self._say(M.MAV_SEVERITY_WARNING, f"mode {name or '?'} not supported")
            return M.MAV_RESULT_UNSUPPORTED
        if name == self.mode:
            return M.MAV_RESULT_ACCEPTED
        armed = self.sim.motors_enabled
        if name == "OFFBOARD" and not self._stream_ok():
            self._say(M.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if name in ("GUIDED", "LOITER", "RTL", "SMART_RTL", "TAKEOFF", "OFFBOARD") and not self._ekf_ready():
            self._say(M.MAV_SEVERITY_CRITICAL, f"Mode change to {name} failed: requires position")
            return M.MAV_RESULT_FAILED if self.autopilot == "ardupilot" else M.MAV_RESULT_TEMPORARILY_REJECTED
        if name in ("LAND", "RTL", "SMART_RTL") and not armed and self.autopilot == "px4":
            return M.MAV_RESULT_DENIED  # PX4 will not start a landing on the ground
        self._failsafe_rtl = False
        if name not in ("LAND", "RTL", "TAKEOFF"):  # PX4's _nav_state_after_disarming (UserModeIntention)
            self._mode_after_disarm = name
        self._user_mode = name  # what a failsafe's own mode change leaves as the user's intention
        self._set_mode(name)
        return M.MAV_RESULT_ACCEPTED

    def _set_mode(self, name: str) -> None:
        previous, self.mode = self.mode, name
        v = self.vehicle
        self._event(f"mode {previous} -> {name}")
        if not self.sim.motors_enabled:
            return
        if name in ("OFFBOARD", "GUIDED"):
            v.guided()
        elif name == "LAND":
            v.land()
        elif name == "RTL":
            v.smart_rtl() if self._failsafe_rtl else v.return_home()
        elif name == "SMART_RTL":
            v.smart_rtl()
        elif name in HOLD_MODES and self._in_air():
            v.guided()  # hover where it is; the bridge forwards no targets in these modes

    def _cmd_arm(self, p) -> int:
        if p[0] < 0.5:
            if self._in_air() and int(p[1]) != FORCE_DISARM:
                self._say(M.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
                return M.MAV_RESULT_FAILED if self.autopilot == "ardupilot" else M.MAV_RESULT_DENIED
            self.sim.motors_enabled = False
            self._event("disarmed")
            return M.MAV_RESULT_ACCEPTED
        if self.sim.motors_enabled:
            return M.MAV_RESULT_ACCEPTED
        why = None
        if not self._ekf_ready():
            why = (
                "PreArm: Need Position Estimate"
                if self.autopilot == "ardupilot"
                else "Arming denied: ekf2 not ready"
            )
        elif self.sim.battery_frac < 0.1:
            why = (
                "PreArm: Battery below minimum"
                if self.autopilot == "ardupilot"
                else "Arming denied: low battery"
            )
        elif self.autopilot == "ardupilot" and self.mode in AP_NOT_ARMABLE:
            why = "Arm: Mode not armable"
        elif self.autopilot == "px4" and self.mode in ("LAND", "RTL"):
            why = "Arming denied: not armable in this mode"
        if why is not None:
            self._say(M.MAV_SEVERITY_CRITICAL, why)
            return M.MAV_RESULT_FAILED if self.autopilot == "ardupilot" else M.MAV_RESULT_TEMPORARILY_REJECTED
        try:
            self.vehicle.arm()
        except VehicleError as exc:
            self._say(M.MAV_SEVERITY_CRITICAL, f"Arming denied: {exc.detail or exc.result}")
            return M.MAV_RESULT_FAILED
        if self.mode in ("OFFBOARD", "GUIDED"):
            self.vehicle.guided()
        self._event("armed")
        return M.MAV_RESULT_ACCEPTED

    def _cmd_takeoff(self, p) -> int:
        if not self.sim.motors_enabled:
            self._say(M.MAV_SEVERITY_WARNING, "Takeoff denied: not armed")
            return M.MAV_RESULT_FAILED if self.autopilot == "ardupilot" else M.MAV_RESULT_DENIED
        if self.autopilot == "ardupilot" and self.mode != "GUIDED":
            return M.MAV_RESULT_FAILED
        z0 = self.sim.drone_state().p_world[2]
        # ArduPilot: param7 is relative to where it stands; PX4: an altitude, here above the local origin.
        if math.isnan(p[6]):  # PX4 reads NaN as "use MIS_TAKEOFF_ALT"; ArduPilot needs a number
            if self.autopilot == "ardupilot":
                return M.MAV_RESULT_DENIED
            alt = z0 + self.params.mis_takeoff_alt
        else:
            alt = z0 + p[6] if self.autopilot == "ardupilot" else p[6]
        self.vehicle.takeoff(float(alt))
        if self.autopilot == "px4":
            self.mode = "TAKEOFF"
            self._event("mode -> TAKEOFF")
        return M.MAV_RESULT_ACCEPTED

    def _cmd_reposition(self, p) -> int:
        """DO_REPOSITION (MAVSDK's goto_location): fly to a latitude / longitude / altitude; PX4 flies it in
        Hold (navigator's reposition), ArduCopter in GUIDED. NaN keeps that coordinate (and the yaw)."""
        if not self._in_air() or not self._ekf_ready():
            return M.MAV_RESULT_DENIED
        s = self.sim.drone_state()
        scale = 1e-7 if self._cmd_frame is not None else 1.0  # COMMAND_INT carries degE7
        relative = self._cmd_frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        if self.autopilot == "ardupilot" and self._cmd_frame is None:
            relative = False
        target = s.p_world.copy()
        if math.isfinite(p[4]) and math.isfinite(p[5]) and not (p[4] == 0 and p[5] == 0):
            target[:2] = enu_from_global(p[4] * scale, p[5] * scale)
        if math.isfinite(p[6]):
            target[2] = p[6] if relative else p[6] - HOME_ALT_M
        yaw = yaw_ned_to_enu(p[3]) if self.autopilot == "px4" and math.isfinite(p[3]) else s.yaw_rad
        self._failsafe_rtl = False
        mode = "LOITER" if self.autopilot == "px4" else "GUIDED"
        if self.mode != mode:
            self._set_mode(mode)
        self.vehicle.guided()  # a take-off still climbing gives way (ArduCopter's guided set_destination)
        self.vehicle.set_position_target(target, yaw)
        return M.MAV_RESULT_ACCEPTED

    def _cmd_gripper(self, p) -> int:
        closed = int(p[1]) == M.GRIPPER_ACTION_GRAB
        self.vehicle.gripper(GripperCommand.CLOSE if closed else GripperCommand.OPEN)
        return M.MAV_RESULT_ACCEPTED

    def _cmd_interval(self, p) -> int:
        msg_id, interval_us = int(p[0]), p[1]
        if msg_id not in TELEMETRY:
            return M.MAV_RESULT_UNSUPPORTED if msg_id != M.MAVLINK_MSG_ID_HEARTBEAT else M.MAV_RESULT_DENIED
        if interval_us < 0:
            self.intervals[msg_id] = None
        elif interval_us == 0:
            rate = TELEMETRY[msg_id][self.autopilot]
            self.intervals[msg_id] = 1.0 / rate if rate else None
        else:
            self.intervals[msg_id] = max(interval_us * 1e-6, self.sim.control_dt)
        self._next_tx[msg_id] = self.sim.t
        return M.MAV_RESULT_ACCEPTED

    def _request_data_stream(self, msg) -> None:
        """ArduPilot sets a group's rate (SRn_*; rate 0 or start_stop 0 stops it); PX4 ignores the message."""
        if self.autopilot != "ardupilot":
            return
        groups = AP_STREAM_GROUPS if msg.req_stream_id == M.MAV_DATA_STREAM_ALL else {}
        groups = groups or {msg.req_stream_id: AP_STREAM_GROUPS.get(msg.req_stream_id, ())}
        rate_hz = msg.req_message_rate if msg.start_stop else 0
        for stream_id in groups:
            self._set_stream_rate(stream_id, rate_hz)

    def _set_stream_rate(self, stream_id: int, rate_hz: float) -> None:
        """An ArduPilot stream group at `rate_hz` (0 stops it), from REQUEST_DATA_STREAM or SR0_*."""
        for msg_id in AP_STREAM_GROUPS.get(stream_id, ()):
            self.intervals[msg_id] = 1.0 / rate_hz if rate_hz > 0 else None
            self._next_tx[msg_id] = self.sim.t

    def _cmd_request_message(self, p) -> int:
        msg_id = int(p[0])
        ok = msg_id in TELEMETRY or msg_id in (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, M.MAVLINK_MSG_ID_HEARTBEAT)
        return M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_UNSUPPORTED

    def _setpoint(self, msg) -> None:
        t = self.sim.t
        if t - self._last_sp_t > 0.5:  # below 2 Hz: a new stream starts
            self._stream_since = t
        self._last_sp_t = t
        if self.mode not in ("OFFBOARD", "GUIDED") or not self.sim.motors_enabled:
            return
        if msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
            return
        mask = msg.type_mask
        v = self.vehicle
        has_pos = not mask & M.POSITION_TARGET_TYPEMASK_X_IGNORE
        has_vel = not mask & M.POSITION_TARGET_TYPEMASK_VX_IGNORE
        yaw_now = self.sim.drone_state().yaw_rad
        if has_pos:
            yaw = yaw_now if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else yaw_ned_to_enu(msg.yaw)
            v_ff = ned_to_enu([msg.vx, msg.vy, msg.vz]) if has_vel else None
            v.set_position_target(ned_to_enu([msg.x, msg.y, msg.z]), yaw, v_ff)
            self._velocity_since = None
        elif has_vel:
            rate = 0.0 if mask & M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else -msg.yaw_rate
            v.set_velocity_target(ned_to_enu([msg.vx, msg.vy, msg.vz]), rate)
            self._velocity_since = t

    def _stream_ok(self) -> bool:
        t = self.sim.t
        return (
            t - self._last_sp_t < self.params.com_of_loss_t
            and t - self._stream_since >= self.params.offboard_min_stream_s
        )

    # --- the autopilot's own decisions -------------------------------------------------------------------

    def _follow_vehicle_mode(self) -> None:
        """Mode changes the flight code made by itself: PX4's take-off ends in Hold; on disarming (a landing
        ends with it) PX4 goes back to the last mode the user chose that allows arming, so the next arm
        works (UserModeIntention::onDisarm); ArduCopter stays in LAND or RTL."""
        armed = self.sim.motors_enabled
        disarmed_now, self._was_armed = self._was_armed and not armed, armed
        if self.autopilot != "px4":
            return
        if self.mode == "TAKEOFF" and self.vehicle.mode == "GUIDED":
            self._set_mode("LOITER")
        elif disarmed_now and self.mode != self._mode_after_disarm:
            self._set_mode(self._mode_after_disarm)

    def _failsafes(self) -> None:
        t, p = self.sim.t, self.params
        if not self.sim.motors_enabled:
            return
        if self.autopilot == "px4":
            if self.mode == "OFFBOARD" and t - self._last_sp_t > p.com_of_loss_t:
                # Position, Altitude and Stabilized need sticks: with no RC PX4 holds instead.
                action = p.com_obl_rc_act if p.com_obl_rc_act in ("RTL", "LAND") else "LOITER"
                said = {"LOITER": "holding", "RTL": "returning", "LAND": "landing"}[action]
                self._say(M.MAV_SEVERITY_CRITICAL, f"Failsafe: offboard control lost, {said}")
                self._set_mode(action)
            gcs_lost = self._last_gcs_t is not None and t - self._last_gcs_t > p.com_dl_loss_t
            exempt = bool(int(p.com_dll_except) & (1 << 2)) and self._user_mode == "OFFBOARD"
            if gcs_lost and p.nav_dll_act != "NONE" and not exempt and self.mode not in ("LAND", "RTL") \
                    and self._in_air():
                self._say(
                    M.MAV_SEVERITY_CRITICAL, f"Failsafe: no connection to ground station, {p.nav_dll_act}"
                )
                self._failsafe_rtl = p.nav_dll_act == "RTL"
                self._set_mode(p.nav_dll_act)
        else:
            if (
                self.mode == "GUIDED"
                and self._velocity_since is not None
                and t - max(self._velocity_since, self._last_sp_t) > p.guid_timeout
            ):
                self._velocity_since = None
                self.vehicle.guided()  # the velocity target lapsed: stop and hover
            gcs_lost = self._last_gcs_t is not None and t - self._last_gcs_t > p.fs_gcs_timeout
            if (
                gcs_lost
                and p.fs_gcs_enable != "NONE"
                and self._in_air()
                and self.mode not in ("LAND", "RTL", "SMART_RTL")
            ):
                self._say(M.MAV_SEVERITY_CRITICAL, "GCS Failsafe")
                self._set_mode(p.fs_gcs_enable if p.fs_gcs_enable in ("RTL", "SMART_RTL") else "LAND")

    # --- outgoing ----------------------------------------------------------------------------------------

    def _transmit_due(self) -> None:
        if self._link_down():
            return
        t = self.sim.t
        if t + 1e-9 >= self._next_hb:
            self._next_hb = t + 1.0
            self._send_message(M.MAVLINK_MSG_ID_HEARTBEAT)
        for msg_id, interval in self.intervals.items():
            if interval is not None and t + 1e-9 >= self._next_tx[msg_id]:
                self._next_tx[msg_id] = max(self._next_tx[msg_id] + interval, t + 0.5 * interval)
                self._send_message(msg_id)

    def _send_global(self, msg_id: int, t_ms: int, s) -> None:
        """GLOBAL_POSITION_INT (the drone) or HOME_POSITION (the local origin), degE7 / mm."""
        mav = self.link.mav
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            q = [1.0, 0.0, 0.0, 0.0]
            mav.home_position_send(int(HOME_LAT_DEG * 1e7), int(HOME_LON_DEG * 1e7), int(HOME_ALT_M * 1000),
                                   0.0, 0.0, 0.0, q, 0.0, 0.0, 0.0, int(self.sim.t * 1e6))  # fmt: skip
            return
        n, e, d = enu_to_ned(s.p_world)
        lat = HOME_LAT_DEG + math.degrees(n / EARTH_RADIUS_M)
        lon = HOME_LON_DEG + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))))
        vn, ve, vd = enu_to_ned(s.v_world)
        heading = int(round(math.degrees(yaw_enu_to_ned(s.yaw_rad)) % 360 * 100))
        mav.global_position_int_send(t_ms, int(lat * 1e7), int(lon * 1e7), int((HOME_ALT_M - d) * 1000),
                                     int(-d * 1000), int(vn * 100), int(ve * 100), int(vd * 100),
                                     heading)  # fmt: skip

    def _send_gps(self, t_ms: int, s) -> None:
        """GPS_RAW_INT: a 3D fix once the estimator is ready (none before), at the drone's position."""
        n, e, d = enu_to_ned(s.p_world)
        lat = HOME_LAT_DEG + math.degrees(n / EARTH_RADIUS_M)
        lon = HOME_LON_DEG + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))))
        ready = self._ekf_ready()
        fix = M.GPS_FIX_TYPE_3D_FIX if ready else M.GPS_FIX_TYPE_NO_FIX
        speed_cm_s = int(100 * math.hypot(s.v_world[0], s.v_world[1]))
        self.link.mav.gps_raw_int_send(int(t_ms * 1000), fix, int(lat * 1e7), int(lon * 1e7),
                                       int((HOME_ALT_M - d) * 1000), 80 if ready else 9999,
                                       120 if ready else 9999, speed_cm_s, 65535,
                                       12 if ready else 0)  # fmt: skip

    def custom_mode(self) -> int:
        return px4_custom_mode(self.mode) if self.autopilot == "px4" else ardupilot_mode(self.mode)

    def _send_message(self, msg_id: int) -> None:
        if self._link_down():
            return
        mav, sim = self.link.mav, self.sim
        t_ms = int(sim.t * 1000) & 0xFFFFFFFF
        armed = sim.motors_enabled
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            base = px4_mode(self.mode)[0] if self.autopilot == "px4" else AP_BASE_MODE
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
            ap = M.MAV_AUTOPILOT_PX4 if self.autopilot == "px4" else M.MAV_AUTOPILOT_ARDUPILOTMEGA
            status = M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY
            mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, ap, base, self.custom_mode(), status)
            return
        s = sim.drone_state()
        if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            if not self._ekf_ready():
                return  # no position estimate yet: nothing to send, as a real one does
            p, v = enu_to_ned(s.p_world), enu_to_ned(s.v_world)
            mav.local_position_ned_send(t_ms, *p, *v)
        elif msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            q = quat_enu_flu_to_ned_frd(s.q_world_body)
            w = s.w_body
            mav.attitude_quaternion_send(t_ms, *q, w[0], -w[1], -w[2])
        elif msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            q = quat_enu_flu_to_ned_frd(s.q_world_body)
            roll, pitch, yaw = rpy_from_rotmat(quat_to_rotmat(q))
            w = s.w_body
            mav.attitude_send(t_ms, roll, pitch, yaw, w[0], -w[1], -w[2])
        elif msg_id in (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_HOME_POSITION):
            if self._ekf_ready():  # no global position before the estimator has one
                self._send_global(msg_id, t_ms, s)
        elif msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            self._send_gps(t_ms, s)
        elif msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            mav.extended_sys_state_send(M.MAV_VTOL_STATE_UNDEFINED, self._landed_state(s))
        elif msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            # The pre-arm bit, as the firmware reports it: healthy once its arming checks would pass.
            ready = self._ekf_ready() and sim.battery_frac >= 0.1
            healthy = SENSORS | (M.MAV_SYS_STATUS_SENSOR_GPS if self._ekf_ready() else 0)
            healthy |= M.MAV_SYS_STATUS_PREARM_CHECK if ready else 0
            pct = int(round(100 * sim.battery_frac))
            mav.sys_status_send(
                SENSORS | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK,
                SENSORS | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK,
                healthy,
                250,
                int(self._voltage_v() * 1000),
                -1,
                pct,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        elif msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            cells = [int(self._voltage_v() / CELLS * 1000)] * CELLS + [65535] * (10 - CELLS)
            mav.battery_status_send(
                0,
                M.MAV_BATTERY_FUNCTION_ALL,
                M.MAV_BATTERY_TYPE_LIPO,
                2500,
                cells,
                -1,  # current_battery (cA): not measured
                -1,  # current_consumed (mAh)
                -1,  # energy_consumed (hJ)
                int(round(100 * sim.battery_frac)),  # battery_remaining (%)
                0,  # time_remaining (s): 0, not known
            )
        elif msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            major, minor, patch = FIRMWARE[self.autopilot]
            version = (major << 24) | (minor << 16) | (patch << 8) | 0xFF  # 0xFF: an official release
            caps = (
                M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | PARAM_ENCODING[self.autopilot]
            )
            mav.autopilot_version_send(caps, version, 0, 0, 0, b"dvlasitl", b"\0" * 8, b"\0" * 8, 0, 0, 0)

    def _landed_state(self, s) -> int:
        if not self.sim.motors_enabled or s.landed:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.vehicle.mode == "TAKEOFF":
            return M.MAV_LANDED_STATE_TAKEOFF
        if self.vehicle.mode == "LAND":
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    def _voltage_v(self) -> float:
        return CELLS * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.sim.battery_frac)


def enu_from_global(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """East and north of the local origin (m) for a latitude / longitude, flat-earth."""
    north_m = math.radians(lat_deg - HOME_LAT_DEG) * EARTH_RADIUS_M
    east_m = math.radians(lon_deg - HOME_LON_DEG) * EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))
    return east_m, north_m


class LockstepClock:
    """Sim time shared by the mission and the bridge: `sleep_until(t)` flies the bridge's sim to `t` in
    control ticks and, after each, lets every attached driver read what the bridge sent (`services`)."""

    lockstep = True

    def __init__(self, sim, bridge: MavlinkBridge | None = None):
        self.sim = sim
        self.bridge = bridge
        self.services: list = []

    def now(self) -> float:
        return self.sim.t

    def sleep_until(self, t: float) -> None:
        sim, dt = self.sim, self.sim.control_dt
        while sim.t < t - 1e-9:
            t_next = min(t, (math.floor(sim.t / dt + 1e-6) + 1) * dt)
            if self.bridge is not None:
                self.bridge.step_to(t_next)
            else:
                sim.advance_to(t_next)
            for service in self.services:
                service()
