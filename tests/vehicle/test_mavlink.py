"""MavlinkVehicle against the SITL bridge over real UDP sockets on 127.0.0.1, and against a real
ArduCopter SITL's recorded telemetry (fixtures/arducopter-sitl-guided-flight.tlog)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from dronevla_cli.backends.sim import build_sim_backend
from dronevla_cli.backends.sitl import build_sitl_backend
from dronevla_cli.config import PROJECT_ROOT
from dronevla_cli.sim.mavlink_bridge import LockstepClock, MavlinkBridge
from dronevla_cli.types import GripperCommand
from dronevla_cli.vehicle.base import VehicleError
from dronevla_cli.vehicle.mavlink_io import (
    ConnectionStringError,
    load_signing_key,
    mavlink,
    mavutil,
    open_link,
    parse_connection,
    px4_custom_mode,
    signing_key_from_text,
)
from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

TLOG = PROJECT_ROOT / "tests" / "fixtures" / "arducopter-sitl-guided-flight.tlog"  # see its README.md
pytestmark = pytest.mark.timeout(60)


def _sitl(specs, autopilot: str, **kw):
    platform, world, mission = specs
    return build_sitl_backend(platform, world, mission, 3, autopilot, **kw)


def _until(clock, cond, limit_s: float) -> bool:
    t_end = clock.now() + limit_s
    while clock.now() < t_end:
        if cond():
            return True
        clock.sleep_until(clock.now() + 0.02)
    return cond()


# --- connection strings and waiting --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "kind", "where"),
    [
        ("udpin:0.0.0.0:14550", "udpin", ("0.0.0.0", 14550)),
        ("udp:127.0.0.1:14540", "udpin", ("127.0.0.1", 14540)),
        ("udpout:10.0.0.2:14550", "udpout", ("10.0.0.2", 14550)),
        ("tcp:localhost:5760", "tcp", ("localhost", 5760)),
    ],
)
def test_connection_strings_parse(text, kind, where):
    ep = parse_connection(text)
    assert (ep.kind, ep.host, ep.port) == (kind, *where)


def test_serial_connection_string_has_a_default_baud():
    assert parse_connection("serial:/dev/ttyACM0:921600").baud == 921600
    assert parse_connection("serial:/dev/ttyUSB0").baud == 57600


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("14550", "no scheme"),
        ("udpin:", "no scheme"),
        ("bluetooth:00:11", "unknown scheme 'bluetooth'"),
        ("udpin:0.0.0.0", "HOST:PORT"),
        ("udpin:0.0.0.0:port", "not a number"),
        ("udpout:127.0.0.1:70000", "0-65535"),
        ("serial:/dev/ttyACM0:fast", "baud rate"),
    ],
)
def test_malformed_connection_string_is_a_clear_error(text, says):
    with pytest.raises(ConnectionStringError, match=says):
        MavlinkVehicle(text)


def test_no_heartbeat_is_a_clear_error_within_the_timeout():
    vehicle = MavlinkVehicle("udpin:127.0.0.1:0", heartbeat_timeout_s=0.5)
    t0 = time.monotonic()
    with pytest.raises(VehicleError, match="no HEARTBEAT") as info:
        vehicle.connect()
    assert info.value.result == "timeout"
    assert 0.45 <= time.monotonic() - t0 < 2.0
    assert not vehicle.is_connected and vehicle.link is None


def test_signing_keys_from_hex_passphrase_file_and_env(tmp_path):
    hex_key = "ab" * 32
    assert signing_key_from_text(hex_key) == bytes.fromhex(hex_key)
    assert len(signing_key_from_text("correct horse")) == 32
    f = tmp_path / "key"
    f.write_text("correct horse\n")
    assert load_signing_key(f) == signing_key_from_text("correct horse")
    assert load_signing_key(None, env={"DRONEVLA_MAVLINK_KEY": hex_key}) == bytes.fromhex(hex_key)
    assert load_signing_key(None, env={}) is None
    with pytest.raises(ValueError, match="cannot read"):
        load_signing_key(tmp_path / "missing")


# --- a real autopilot's telemetry ----------------------------------------------------------------------


def test_reads_a_real_arducopter_sitl_stream():
    log = mavutil.mavlink_connection(str(TLOG))
    first = log.recv_match()
    t0 = first._timestamp

    class LogClock:
        t = 0.0

        def now(self):
            return self.t

        def sleep_until(self, t):
            self.t = t

    clock = LogClock()
    vehicle = MavlinkVehicle("udpin:127.0.0.1:0", clock=clock)
    modes, armed_at, acks, target_t, p_after_target = [], None, [], None, None
    msg = first
    while msg is not None:
        clock.t = msg._timestamp - t0
        vehicle.ingest(msg)
        kind = msg.get_type()
        if vehicle.state.mode not in modes and vehicle.autopilot:
            modes.append(vehicle.state.mode)
        if vehicle.state.armed and armed_at is None:
            armed_at = clock.t
        if kind == "COMMAND_ACK":
            acks.append((msg.command, msg.result))
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            target_t, target_ned = clock.t, np.array([msg.x, msg.y, msg.z])
        if target_t is not None and p_after_target is None and clock.t > target_t + 4.0:
            p_after_target = vehicle.telemetry().p_world
        msg = log.recv_match()
    st = vehicle.state
    assert (vehicle.autopilot, st.system, st.component) == ("ardupilot", 1, 1)
    assert modes[:2] == ["STABILIZE", "GUIDED"] and "LAND" in modes
    assert armed_at is not None and 42.0 < armed_at < 58.0
    arm_results = [r for c, r in acks if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert arm_results.count(mavlink.MAV_RESULT_FAILED) >= 10
    assert arm_results[-1] == mavlink.MAV_RESULT_ACCEPTED
    assert all(r == mavlink.MAV_RESULT_ACCEPTED for c, r in acks if c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
    texts = " | ".join(t for _, _, t in vehicle.statustext)
    assert "ArduPilot Ready" in texts and "Need Position Estimate" in texts
    # 2 m north at 1.5 m up (NED x=2, z=-1.5) is ENU y=2, z=1.5.
    assert p_after_target is not None
    np.testing.assert_allclose(p_after_target, [target_ned[1], target_ned[0], -target_ned[2]], atol=0.2)
    tel = vehicle.telemetry()
    assert tel.landed and not tel.armed and tel.mode == "LAND"
    assert 0.0 < tel.battery_frac <= 1.0
    assert abs(np.linalg.norm(tel.q_world_body) - 1.0) < 1e-6


# --- flights through the bridge (lockstep) -------------------------------------------------------------


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_scripted_arm_takeoff_goto_land(specs, autopilot):
    backend = _sitl(specs, autopilot)
    v, clock, sim, bridge = backend.vehicle, backend.clock, backend.sim, backend.bridge
    try:
        v.connect()
        assert v.autopilot == autopilot
        v.arm()
        assert v.telemetry().armed and sim.motors_enabled
        v.takeoff(1.2)
        assert _until(clock, lambda: v.telemetry().p_world[2] > 1.15, 8.0)
        goal = v.telemetry().p_world + np.array([0.8, 0.4, 0.0])
        for _ in range(200):
            sent = v.set_position_target(goal, 0.5)
            clock.sleep_until(clock.now() + 0.02)
        assert sent.accepted
        tel = v.telemetry()
        assert tel.mode == ("OFFBOARD" if autopilot == "px4" else "GUIDED")
        np.testing.assert_allclose(tel.p_world, goal, atol=0.05)
        # What the driver reports (after NED -> ENU) is where the sim's drone is.
        np.testing.assert_allclose(tel.p_world, sim.drone_state().p_world, atol=0.02)
        assert abs(tel.yaw_rad - 0.5) < 0.05 and tel.link_age_s < 0.05
        v.land()
        assert _until(clock, lambda: v.telemetry().landed and not v.telemetry().armed, 12.0)
        assert not sim.motors_enabled
        # On disarming PX4 goes back to the last armable mode asked for (UserModeIntention::onDisarm), so
        # the next arm works; ArduCopter stays in LAND.
        after = "OFFBOARD" if autopilot == "px4" else "LAND"
        assert _until(clock, lambda: v.telemetry().mode == after, 2.5)
        events = [text for _, text in bridge.events]
        assert any("-> LAND" in e for e in events)
    finally:
        backend.close()
        sim.close()


def test_offboard_needs_a_stream_and_the_driver_starts_it_first(specs):
    backend = _sitl(specs, "px4")
    v, sim, bridge = backend.vehicle, backend.sim, backend.bridge
    try:
        v.connect()
        # Asked for OFFBOARD with no setpoints streaming: refused (retried, then given up), and why.
        with pytest.raises(VehicleError, match="temporarily_rejected") as info:
            v.set_mode("OFFBOARD")
        assert "Offboard is currently not available" in info.value.detail
        assert bridge.mode == "LOITER" and bridge.rx_counts.get("SET_POSITION_TARGET_LOCAL_NED", 0) == 0
        # The driver streams from arming on, so its switch is accepted: PX4 needs one setpoint younger than
        # COM_OF_LOSS_T (offboardCheck.cpp), not a long stream.
        v.arm()
        assert v.stream_started_t is not None
        v.takeoff(1.0)
        switched = [t for t, e in bridge.events if e.endswith("-> OFFBOARD")]
        assert v.telemetry().mode == "OFFBOARD" and len(switched) == 1
        assert 0.0 <= switched[0] - v.stream_started_t < 0.5
        assert bridge.rx_counts["SET_POSITION_TARGET_LOCAL_NED"] >= 1
    finally:
        backend.close()
        sim.close()


def test_signing_drops_an_unsigned_set_mode_and_require_signing_refuses_to_arm(specs):
    key = signing_key_from_text("dronevla test key")
    backend = _sitl(specs, "px4", signing_key=key, require_signing=True)
    v, clock, sim, bridge = backend.vehicle, backend.clock, backend.sim, backend.bridge
    intruder = open_link(parse_connection(f"udpout:127.0.0.1:{bridge.port}"), 42, 190)
    try:
        v.connect()
        assert v.link_signed
        v.arm()
        v.takeoff(1.0)
        assert _until(clock, lambda: v.telemetry().p_world[2] > 0.95, 6.0)
        mode_before = bridge.mode
        rejected_before = bridge.rejected_unsigned
        # Another socket, no key: an unsigned SET_MODE to LAND, and a COMMAND_LONG to land.
        intruder.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, px4_custom_mode("LAND"))
        intruder.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
        for _ in range(50):
            v.set_position_target(v.telemetry().p_world, 0.0)
            clock.sleep_until(clock.now() + 0.02)
        assert bridge.mode == mode_before == "OFFBOARD"
        assert bridge.rejected_unsigned >= rejected_before + 2
        assert sim.motors_enabled and sim.drone_state().p_world[2] > 0.9
        # The signed driver is still obeyed.
        v.land()
        assert bridge.mode == "LAND"
    finally:
        intruder.close()
        backend.close()
        sim.close()
    unsigned = _sitl(specs, "ardupilot", require_signing=True)
    try:
        unsigned.vehicle.connect()
        with pytest.raises(VehicleError, match="not signed"):
            unsigned.vehicle.arm()
        assert not unsigned.sim.motors_enabled
    finally:
        unsigned.close()
        unsigned.sim.close()


def test_a_port_that_cannot_be_opened_is_a_vehicle_error():
    with pytest.raises(VehicleError, match="cannot open") as info:
        MavlinkVehicle("serial:/dev/ttyDRONEVLA-none:57600").connect()
    assert info.value.where == "connect()"


def test_mavlink_out_copies_the_stream_to_a_watching_gcs(specs):
    gcs = open_link(parse_connection("udpin:127.0.0.1:0"), 254, 190)
    backend = _sitl(specs, "ardupilot", mavlink_out=f"udpout:127.0.0.1:{gcs.port.getsockname()[1]}")
    try:
        backend.vehicle.connect()
        backend.clock.sleep_until(backend.clock.now() + 1.1)
        seen = set()
        while (m := gcs.recv_match(blocking=False)) is not None:
            seen.add(m.get_type())
        assert {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "COMMAND_ACK"} <= seen
    finally:
        gcs.close()
        backend.close()
        backend.sim.close()


def test_commands_are_resent_until_acknowledged_then_time_out(specs):
    backend = _sitl(specs, "px4")
    v, clock, sim, bridge = backend.vehicle, backend.clock, backend.sim, backend.bridge
    try:
        v.connect()
        t0 = clock.now()
        bridge.inject_link_loss(t0, 1.5)  # the first two tries (1 s apart) are lost, the third gets through
        v.gripper(GripperCommand.CLOSE)
        assert 2.0 <= clock.now() - t0 < 2.5 and bridge.rx_counts["COMMAND_LONG"] >= 1
        clock.sleep_until(clock.now() + 0.6)
        assert sim.gripper_closed and v.telemetry().gripper_closed
        t1 = clock.now()
        bridge.inject_link_loss(t1, 10.0)
        with pytest.raises(VehicleError, match="no COMMAND_ACK for MAV_CMD_DO_GRIPPER after 4 tries"):
            v.gripper(GripperCommand.OPEN)
        assert 3.9 < clock.now() - t1 < 4.5 and sim.gripper_closed
    finally:
        backend.close()
        sim.close()


def test_a_signing_vehicle_without_our_key_is_diagnosed(specs):
    platform, world, mission = specs
    base = build_sim_backend(platform, world, mission, 3)
    clock = LockstepClock(base.sim)
    vehicle = MavlinkVehicle("udpin:127.0.0.1:0", clock=clock)  # no key
    port = vehicle.open()
    bridge = MavlinkBridge(
        base.sim, base.vehicle, "px4", f"udpout:127.0.0.1:{port}", signing_key=signing_key_from_text("theirs")
    )
    clock.bridge = bridge
    clock.services.append(vehicle.service)
    try:
        vehicle.connect(wait_for_position=False)  # its heartbeats are read (unverified)
        assert vehicle.state.signed_unverified > 0 and not vehicle.link_signed
        with pytest.raises(VehicleError, match="ignores unsigned commands"):
            vehicle.arm()
        assert bridge.rejected_unsigned > 0 and not base.sim.motors_enabled
    finally:
        vehicle.close()
        bridge.close()
        base.sim.close()


def test_velocity_targets_and_the_gripper_go_through_the_autopilot(specs):
    backend = _sitl(specs, "px4")
    v, clock, sim, bridge = backend.vehicle, backend.clock, backend.sim, backend.bridge
    try:
        v.connect()
        v.arm()
        v.takeoff(1.0)
        assert _until(clock, lambda: v.telemetry().p_world[2] > 0.95, 6.0)
        p0, yaw0 = v.telemetry().p_world, v.telemetry().yaw_rad
        for _ in range(100):  # 2 s at 0.3 m/s north-east, turning at 0.2 rad/s
            sent = v.set_velocity_target(np.array([0.3, 0.3, 0.0]), 0.2)
            clock.sleep_until(clock.now() + 0.02)
        assert sent.accepted
        tel = v.telemetry()
        moved = tel.p_world - p0
        assert 0.4 < moved[0] < 0.7 and 0.4 < moved[1] < 0.7
        assert abs(moved[2]) < 0.1  # still settling after the climb
        np.testing.assert_allclose(tel.v_world[:2], [0.3, 0.3], atol=0.05)
        assert 0.3 < tel.yaw_rad - yaw0 < 0.45
        v.gripper(GripperCommand.CLOSE)
        clock.sleep_until(clock.now() + 0.5)
        assert sim.gripper_closed and v.telemetry().gripper_closed
        v.gripper(GripperCommand.OPEN)
        clock.sleep_until(clock.now() + 0.5)
        assert not sim.gripper_closed and bridge.rx_counts["COMMAND_LONG"] >= 2
    finally:
        backend.close()
        sim.close()
