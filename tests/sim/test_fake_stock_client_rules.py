"""The fake autopilot's rules a stock client (MAVSDK, QGroundControl) relies on, each checked as the
firmware has it, over real UDP in lockstep with a bare pymavlink ground station: the PARAM protocol
(PX4 bytewise, ArduPilot cast encoding), ArduPilot's stream requests (REQUEST_DATA_STREAM, SR0_*),
GPS_RAW_INT, PX4's offboard rule (one recent setpoint), the mode after disarming, DO_REPOSITION."""

from __future__ import annotations

import math
import struct

import pytest

from dronevla_cli.backends.sim import build_sim_backend
from dronevla_cli.config import with_realism
from dronevla_cli.sim.mavlink_bridge import HOME_ALT_M, HOME_LAT_DEG, HOME_LON_DEG, MavlinkBridge
from dronevla_cli.vehicle.mavlink_io import mavlink, mavutil

M = mavlink
pytestmark = pytest.mark.timeout(60)


class Gcs:
    """A bare ground station on udpin, and the bridge stepped by hand (sim time)."""

    def __init__(self, specs, autopilot: str):
        platform, world, mission = specs
        # The protocol's rules, on the perfect world's vehicle: it climbs to exactly the altitude asked.
        self.base = build_sim_backend(with_realism(platform, "ideal"), world, mission, 3)
        self.link = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
        port = self.link.port.getsockname()[1]
        self.bridge = MavlinkBridge(self.base.sim, self.base.vehicle, autopilot, f"udpout:127.0.0.1:{port}")
        self.mav = self.link.mav
        self.run(0.05)  # the first heartbeat tells the ground station where the bridge is

    def run(self, duration_s: float) -> list:
        """Fly `duration_s` of sim time with our heartbeat at 1 Hz; every message received meanwhile."""
        got, sim = [], self.base.sim
        t_end = sim.t + duration_s
        while sim.t < t_end - 1e-9:
            if math.floor(sim.t) != math.floor(sim.t + sim.control_dt) or sim.t == 0:
                self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.bridge.step_to(sim.t + sim.control_dt)
            while (msg := self.link.recv_match(blocking=False)) is not None:
                got.append(msg)
        return got

    def command(self, cmd: int, *params: float, as_int: bool = False, frame: int = 0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        if as_int:
            self.mav.command_int_send(1, 1, frame, cmd, 0, 0, *p[:4], int(p[4]), int(p[5]), p[6])
        else:
            self.mav.command_long_send(1, 1, cmd, 0, *p)
        acks = [m for m in self.run(0.1) if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        assert acks, f"no COMMAND_ACK for {cmd}"
        return acks[-1].result

    def close(self) -> None:
        self.bridge.close()
        self.link.close()
        self.base.sim.close()


@pytest.fixture
def px4(specs):
    gcs = Gcs(specs, "px4")
    yield gcs
    gcs.close()


@pytest.fixture
def ardupilot(specs):
    gcs = Gcs(specs, "ardupilot")
    yield gcs
    gcs.close()


def _values(msgs) -> dict[str, object]:
    return {m.param_id: m for m in msgs if m.get_type() == "PARAM_VALUE"}


def _bytewise(number: int) -> float:
    return struct.unpack("<f", struct.pack("<i", number))[0]


def test_px4_param_protocol_floats_and_bytewise_integers(px4):
    px4.mav.param_request_list_send(1, 1)
    listed = _values(px4.run(0.1))
    assert set(listed) == {"MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "COM_DL_LOSS_T", "NAV_DLL_ACT", "COM_OBL_RC_ACT",
                           "COM_DLL_EXCEPT"}  # fmt: skip
    assert all(m.param_count == 6 for m in listed.values())
    assert listed["COM_OBL_RC_ACT"].param_value == listed["COM_DLL_EXCEPT"].param_value == _bytewise(0)  # stock
    assert listed["MIS_TAKEOFF_ALT"].param_value == pytest.approx(2.5)  # PX4's default
    # An INT32 travels bytewise in PX4's float (10 s as an int, not 10.0).
    assert listed["COM_DL_LOSS_T"].param_value == pytest.approx(_bytewise(10), abs=0)
    px4.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 1.75, M.MAV_PARAM_TYPE_REAL32)
    px4.mav.param_set_send(1, 1, b"NAV_DLL_ACT", _bytewise(3), M.MAV_PARAM_TYPE_INT32)
    echoed = _values(px4.run(0.1))
    assert echoed["MIS_TAKEOFF_ALT"].param_value == pytest.approx(1.75)
    params = px4.bridge.params
    assert params.mis_takeoff_alt == pytest.approx(1.75) and params.nav_dll_act == "LAND"
    # A name the firmware does not have: silence (the client times out), nothing changed.
    px4.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert _values(px4.run(0.1)) == {}
    # NAV_TAKEOFF with NaN altitude climbs to the MIS_TAKEOFF_ALT just set (below the fence's 2.5 m ceiling).
    px4.run(1.0)  # the estimator is ready after 1 s
    z0 = px4.base.sim.drone_state().p_world[2]  # MIS_TAKEOFF_ALT is above home, where it stands
    assert px4.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert px4.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == M.MAV_RESULT_ACCEPTED
    px4.run(9.0)
    assert px4.base.sim.drone_state().p_world[2] - z0 == pytest.approx(1.75, abs=0.05)


def test_ardupilot_streams_nothing_unasked_then_what_sr0_and_request_data_stream_ask(ardupilot):
    kinds = {m.get_type() for m in ardupilot.run(2.0)}
    assert kinds == {"HEARTBEAT"}
    # SR0_EXT_STAT is an INT16, cast into the float: SYS_STATUS and GPS_RAW_INT at 5 Hz.
    ardupilot.mav.param_set_send(1, 1, b"SR0_EXT_STAT", 5.0, M.MAV_PARAM_TYPE_INT16)
    msgs = ardupilot.run(2.0)
    assert _values(msgs)["SR0_EXT_STAT"].param_value == 5.0
    n_sys = sum(m.get_type() == "SYS_STATUS" for m in msgs)
    gps = [m for m in msgs if m.get_type() == "GPS_RAW_INT"]
    assert 9 <= n_sys <= 11 and 9 <= len(gps) <= 11
    assert gps[-1].fix_type == M.GPS_FIX_TYPE_3D_FIX
    assert gps[-1].lat == pytest.approx(HOME_LAT_DEG * 1e7, abs=1e3)
    ardupilot.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 4, 1)
    n_pos = sum(m.get_type() == "GLOBAL_POSITION_INT" for m in ardupilot.run(2.0))
    assert 7 <= n_pos <= 9
    ardupilot.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 0, 0)  # stop everything
    ardupilot.run(0.1)
    assert {m.get_type() for m in ardupilot.run(1.5)} == {"HEARTBEAT"}


def test_px4_offboard_needs_only_a_setpoint_younger_than_com_of_loss_t(px4):
    px4.run(1.0)
    offboard = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)  # PX4 main mode 6: OFFBOARD
    assert px4.command(M.MAV_CMD_DO_SET_MODE, *offboard) == M.MAV_RESULT_TEMPORARILY_REJECTED  # none yet
    hold_here = 0b0000_1111_1111_1000  # position only
    px4.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, hold_here, 0, 0, -1, 0, 0, 0,
                                               0, 0, 0, 0, 0)  # fmt: skip
    px4.run(0.9)  # one setpoint, 0.9 s old: still recent (COM_OF_LOSS_T 1 s)
    assert px4.command(M.MAV_CMD_DO_SET_MODE, *offboard) == M.MAV_RESULT_ACCEPTED
    hold = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 3)  # AUTO.LOITER
    assert px4.command(M.MAV_CMD_DO_SET_MODE, *hold) == M.MAV_RESULT_ACCEPTED
    px4.run(0.5)  # now 1.5 s old: refused again
    assert px4.command(M.MAV_CMD_DO_SET_MODE, *offboard) == M.MAV_RESULT_TEMPORARILY_REJECTED


def _hop(gcs) -> None:
    gcs.run(1.0)
    if gcs.bridge.autopilot == "ardupilot":
        assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED  # GUIDED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.0) == M.MAV_RESULT_ACCEPTED
    gcs.run(3.0)
    assert gcs.command(M.MAV_CMD_NAV_LAND, *[0] * 3, math.nan) == M.MAV_RESULT_ACCEPTED
    gcs.run(6.0)
    assert not gcs.base.sim.motors_enabled


def test_px4_leaves_land_on_disarming_so_the_next_arm_works(px4):
    _hop(px4)
    assert px4.bridge.mode == "LOITER"  # the last armable mode asked for (here the start mode)
    assert px4.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED


def test_ardupilot_stays_in_land_after_disarming_and_refuses_to_arm_there(ardupilot):
    _hop(ardupilot)
    assert ardupilot.bridge.mode == "LAND"
    assert ardupilot.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_do_reposition_flies_to_a_latitude_longitude(specs, autopilot):
    gcs = Gcs(specs, autopilot)
    try:
        lat = HOME_LAT_DEG + math.degrees(1.5 / 6_378_137.0)  # 1.5 m north of the origin
        args = (M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat * 1e7, HOME_LON_DEG * 1e7, HOME_ALT_M + 1.2)
        on_pad = gcs.command(*args, as_int=True, frame=M.MAV_FRAME_GLOBAL_INT)
        assert on_pad == M.MAV_RESULT_DENIED
        if autopilot == "ardupilot":
            gcs.run(1.0)
            assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED
        else:
            gcs.run(1.0)
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0.8) == M.MAV_RESULT_ACCEPTED
        gcs.run(0.5)  # still climbing: the reposition takes over
        assert gcs.command(*args, as_int=True, frame=M.MAV_FRAME_GLOBAL_INT) == M.MAV_RESULT_ACCEPTED
        gcs.run(6.0)
        p = gcs.base.sim.drone_state().p_world
        assert p[1] == pytest.approx(1.5, abs=0.05) and p[2] == pytest.approx(1.2, abs=0.05)
        assert gcs.bridge.mode == ("LOITER" if autopilot == "px4" else "GUIDED")
    finally:
        gcs.close()


def test_battery_status_remaining_is_in_its_own_field(px4):
    msgs = [m for m in px4.run(1.5) if m.get_type() in ("BATTERY_STATUS", "SYS_STATUS")]
    battery = next(m for m in msgs if m.get_type() == "BATTERY_STATUS")
    sys_status = next(m for m in msgs if m.get_type() == "SYS_STATUS")
    pct = round(100 * px4.base.sim.battery_frac)
    assert battery.battery_remaining == pct and battery.time_remaining == 0
    assert battery.current_battery == -1 and sys_status.battery_remaining == pct
    assert sum(v for v in battery.voltages if v != 65535) == pytest.approx(sys_status.voltage_battery, abs=4)
