"""What flying the real ArduCopter firmware showed the driver and the CLI got wrong (issue 16's findings
(3)-(9)), checked fast against our fake autopilot and the CLI; each of these failed before its fix. The
same behaviour against the real firmware: tests/ardupilot/."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from dronevla_cli.backends.sim import build_sim_backend
from dronevla_cli.backends.sitl import build_sitl_backend
from dronevla_cli.cli import app
from dronevla_cli.sim.mavlink_bridge import LockstepClock, MavlinkBridge
from dronevla_cli.vehicle.base import VehicleError
from dronevla_cli.vehicle.mavlink_io import ardupilot_mode, mavlink, mode_name, signing_key_from_text
from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def ardupilot(specs):
    platform, world, mission = specs
    backend = build_sitl_backend(platform, world, mission, 3, "ardupilot")
    backend.vehicle.connect()
    yield backend
    backend.close()
    backend.sim.close()


def _fly(clock, vehicle, dt_s: float) -> None:
    t_end = clock.now() + dt_s
    while clock.now() < t_end:
        vehicle.telemetry()  # the mission loop is alive
        clock.sleep_until(clock.now() + 0.02)


def test_3_a_start_outside_the_geofence_is_refused_before_arming(ardupilot):
    vehicle = ardupilot.vehicle
    vehicle.origin = np.array([8.0, 0.0, 0.0])  # a wrong world <- local transform: 8 m east of the room
    with pytest.raises(VehicleError, match=r"outside the geofence") as info:
        vehicle.arm()
    assert info.value.result == "denied"
    assert not ardupilot.sim.motors_enabled and ardupilot.bridge.mode != "GUIDED"  # nothing was sent


def test_3_the_world_is_anchored_where_the_vehicle_stands(ardupilot):
    vehicle = ardupilot.vehicle
    p_pad = np.array([-2.2, -2.2, 0.09])
    vehicle.anchor_world(p_pad)
    np.testing.assert_allclose(vehicle.telemetry().p_world, p_pad, atol=1e-9)


def test_4_an_unsigned_vehicle_is_told_from_a_missing_one(specs):
    platform, world, mission = specs
    base = build_sim_backend(platform, world, mission, 3)
    clock = LockstepClock(base.sim)
    key = signing_key_from_text("ours")
    vehicle = MavlinkVehicle("udpin:127.0.0.1:0", clock=clock, signing_key=key, heartbeat_timeout_s=2.0)
    port = vehicle.open()
    bridge = MavlinkBridge(base.sim, base.vehicle, "ardupilot", f"udpout:127.0.0.1:{port}")  # unsigned
    clock.bridge = bridge
    clock.services.append(vehicle.service)
    try:
        dropped = r"is there, but its messages were dropped: \d+ unsigned"
        with pytest.raises(VehicleError, match=dropped) as info:
            vehicle.connect(wait_for_position=False)
        assert info.value.result == "unsigned" and "no HEARTBEAT" not in str(info.value)
    finally:
        vehicle.close()
        bridge.close()
        base.sim.close()
    silent = MavlinkVehicle("udpin:127.0.0.1:0", signing_key=key, heartbeat_timeout_s=0.3)
    with pytest.raises(VehicleError, match="no HEARTBEAT"):
        silent.connect()


def test_5_a_refused_command_quotes_only_what_came_after_it(ardupilot):
    vehicle = ardupilot.vehicle
    old = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"MAV_CMD_DO_GRIPPER: Arming motors")
    old._header = mavlink.MAVLink_header(0, srcSystem=vehicle.state.system, srcComponent=1)
    vehicle.ingest(old)
    with pytest.raises(VehicleError) as info:
        vehicle.set_mode("ACRO")  # the fake says "mode ACRO not supported"
    assert "Arming motors" not in str(info.value)
    assert "not supported" in str(info.value)


def test_6_a_gripper_the_autopilot_refuses_fails_the_check_before_arming(ardupilot, monkeypatch):
    vehicle = ardupilot.vehicle
    assert vehicle.check_gripper() is None
    monkeypatch.setattr(ardupilot.bridge, "_cmd_gripper", lambda p: mavlink.MAV_RESULT_FAILED)
    problem = vehicle.check_gripper()
    assert problem and "gripper pre-flight check failed" in problem and "GRIP_ENABLE" in problem


@pytest.mark.parametrize(
    ("mav_type", "custom", "name"),
    [(mavlink.MAV_TYPE_QUADROTOR, 4, "GUIDED"), (mavlink.MAV_TYPE_FIXED_WING, 15, "GUIDED"),
     (mavlink.MAV_TYPE_GROUND_ROVER, 15, "GUIDED"), (mavlink.MAV_TYPE_FIXED_WING, 11, "RTL")],
)  # fmt: skip
def test_7_ardupilot_mode_numbers_by_vehicle_type(mav_type, custom, name):
    assert mode_name(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, custom, mav_type) == name
    assert ardupilot_mode(name, mav_type) == custom


def test_8_arming_waits_until_the_autopilot_has_heard_us(ardupilot):
    vehicle, clock = ardupilot.vehicle, ardupilot.clock
    vehicle.arm()
    assert clock.now() - vehicle._first_hb_tx >= 1.5


def test_2_a_mode_we_did_not_ask_for_is_a_takeover_and_yielding_stops_the_targets(ardupilot):
    vehicle, clock, bridge = ardupilot.vehicle, ardupilot.clock, ardupilot.bridge
    vehicle.arm()
    vehicle.takeoff(1.2)
    _fly(clock, vehicle, 6.0)
    goal = vehicle.telemetry().p_world + np.array([0.3, 0.0, 0.0])
    vehicle.set_position_target(goal, 0.0)
    _fly(clock, vehicle, 1.0)
    assert vehicle.takeover_mode is None  # GUIDED and our LAND request are ours
    bridge._set_mode("LOITER")  # a pilot flips the mode switch
    _fly(clock, vehicle, 0.5)
    assert vehicle.takeover_mode == "LOITER"
    vehicle.yield_control()
    sent = vehicle.set_position_target(goal + np.array([0.5, 0.0, 0.0]), 0.0)
    assert not sent.accepted  # no targets to an autopilot that has the vehicle
    hb0 = vehicle._last_hb_tx
    _fly(clock, vehicle, 2.0)
    assert vehicle._last_hb_tx > hb0  # the heartbeat goes on


def test_9_json_prints_exactly_one_object_when_refused(tmp_path):
    r = CliRunner().invoke(app, ["run", "bring me the red cup", "--backend", "ardupilot", "--ardupilot-sitl",
                                 str(tmp_path / "nope"), "--json", "--log-dir", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 2, r.output
    out = json.loads(r.stdout)
    assert out["outcome"] == "refused" and out["exit_code"] == 2
    assert "./waf configure --board sitl" in out["reason"]
    assert r.stdout.count("\n") == 1


@pytest.mark.parametrize(
    ("args", "says"),
    [(["--autopilot", "px4"], "--backend ardupilot is the real ArduCopter firmware"),
     (["--faults", "link_loss"], "--faults and --mavlink-out are for --backend sim / sitl")],
)  # fmt: skip
def test_ardupilot_backend_usage_errors(args, says, tmp_path):
    r = CliRunner().invoke(app, ["run", "bring me the red cup", "--backend", "ardupilot", *args,
                                 "--log-dir", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 2, r.output
    assert says in r.stderr and "Traceback" not in r.output


def test_px4_takeoff_with_nan_altitude_uses_mis_takeoff_alt_and_nan_elsewhere_is_refused(specs):
    """MAVSDK's action.takeoff() sends NAV_TAKEOFF with param7 NaN ("use MIS_TAKEOFF_ALT"): it crashed
    the bridge (ValueError: cannot convert float NaN to integer) before."""
    platform, world, mission = specs
    backend = build_sitl_backend(platform, world, mission, 3, "px4")
    v, clock, sim = backend.vehicle, backend.clock, backend.sim
    try:
        v.connect()
        with pytest.raises(VehicleError, match="invalid parameter"):
            v.command(mavlink.MAV_CMD_DO_SET_MODE, float("nan"), float("nan"), where="test")
        v.arm()
        z0 = sim.drone_state().p_world[2]
        nan = float("nan")
        v.command(mavlink.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, nan, where="test")
        _fly(clock, v, 8.0)
        assert abs(sim.drone_state().p_world[2] - (z0 + backend.bridge.params.mis_takeoff_alt)) < 0.15
    finally:
        backend.close()
        sim.close()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_the_fake_answers_command_int_and_sends_the_global_position_a_stock_client_needs(specs, autopilot):
    """MAVSDK waits for GLOBAL_POSITION_INT and HOME_POSITION and sends goto as COMMAND_INT: the fake had
    neither (its AUTOPILOT_VERSION claimed COMMAND_INT)."""
    from dronevla_cli.sim.mavlink_bridge import HOME_LAT_DEG

    platform, world, mission = specs
    backend = build_sitl_backend(platform, world, mission, 3, autopilot)
    v, clock, sim = backend.vehicle, backend.clock, backend.sim
    try:
        v.connect()
        got = {}
        v.link.mav.set_callback(lambda m, *_: got.__setitem__(m.get_type(), m))
        v.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e5,
                  where="t")  # fmt: skip
        v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION, where="t")
        _fly(clock, v, 1.2)
        assert "HOME_POSITION" in got and got["HOME_POSITION"].latitude == int(HOME_LAT_DEG * 1e7)
        g = got["GLOBAL_POSITION_INT"]
        p = sim.drone_state().p_world
        north_m = (g.lat * 1e-7 - HOME_LAT_DEG) * math.pi / 180 * 6_378_137.0
        assert north_m == pytest.approx(p[1], abs=0.02)
        assert g.relative_alt == pytest.approx(p[2] * 1000, abs=20)
        v._acks.pop(mavlink.MAV_CMD_DO_SET_MODE, None)
        custom = (4, 0, 0) if autopilot == "ardupilot" else (6, 0, 0)  # GUIDED / OFFBOARD main mode
        v.link.mav.command_int_send(v.state.system, v.state.component, mavlink.MAV_FRAME_GLOBAL,
                                    mavlink.MAV_CMD_DO_SET_MODE, 0, 0, 1, *custom, 0, 0, 0, 0)  # fmt: skip
        _fly(clock, v, 0.3)
        assert mavlink.MAV_CMD_DO_SET_MODE in v._acks  # answered, not ignored
    finally:
        backend.close()
        sim.close()
