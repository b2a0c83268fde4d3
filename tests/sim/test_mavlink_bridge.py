"""The SITL bridge's failsafes over real UDP on 127.0.0.1: a stalled mission loop (real time, the driver's
I/O thread) and a dropped radio link (lockstep)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from dronevla_cli.backends.sim import build_sim_backend
from dronevla_cli.backends.sitl import build_sitl_backend
from dronevla_cli.clock import WallClock
from dronevla_cli.sim.mavlink_bridge import BridgeParams, MavlinkBridge
from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

pytestmark = pytest.mark.timeout(60)


def _wait(cond, limit_s: float, every=None) -> bool:
    t_end = time.monotonic() + limit_s
    while time.monotonic() < t_end:
        if every is not None:
            every()
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def test_a_stalled_mission_loop_stops_the_stream_and_the_autopilot_lands(specs):
    platform, world, mission = specs
    base = build_sim_backend(platform, world, mission, 5)
    sim = base.sim
    vehicle = MavlinkVehicle(
        "udpin:127.0.0.1:0",
        autopilot="px4",
        clock=WallClock(),
        stream_hz=20.0,
        telemetry_hz=50.0,
        loop_timeout_s=0.5,
    )
    port = vehicle.open()
    # PX4's offboard-loss timeout; a data-link-loss timeout shorter than PX4's 10 s keeps the test short.
    params = BridgeParams(com_of_loss_t=1.0, com_dl_loss_t=3.0, nav_dll_act="LAND")
    bridge = MavlinkBridge(
        sim, base.vehicle, "px4", f"udpout:127.0.0.1:{port}", params=params, ekf_ready_s=0.0
    )
    stop = threading.Event()
    server = threading.Thread(target=bridge.serve, kwargs={"stop": stop}, daemon=True)
    server.start()
    try:
        vehicle.connect()
        vehicle.arm()
        vehicle.takeoff(0.7)
        # The mission loop: telemetry every 20 ms keeps the stream and our heartbeat alive.
        assert _wait(lambda: vehicle.telemetry().p_world[2] > 0.6, 6.0, every=vehicle.telemetry)
        assert bridge.mode == "OFFBOARD"
        # Now the loop hangs: nothing calls the driver any more. Its I/O thread keeps running.
        t_stall = time.monotonic()
        time.sleep(0.8)
        n1 = bridge.rx_counts["SET_POSITION_TARGET_LOCAL_NED"]
        hb1 = bridge.rx_counts["HEARTBEAT"]
        time.sleep(0.8)
        assert bridge.rx_counts["SET_POSITION_TARGET_LOCAL_NED"] == n1  # the stream stopped
        assert bridge.rx_counts["HEARTBEAT"] == hb1
        assert vehicle._thread is not None and vehicle._thread.is_alive()
        assert _wait(lambda: not sim.motors_enabled, 10.0), bridge.events
        texts = [e.lower() for _, e in bridge.events]
        lost = next(i for i, e in enumerate(texts) if "offboard control lost" in e)
        gcs = next(i for i, e in enumerate(texts) if "no connection to ground station" in e)
        assert lost < gcs and "offboard -> loiter" in texts[lost + 1] and "-> land" in texts[gcs + 1]
        assert time.monotonic() - t_stall < 10.0
    finally:
        stop.set()
        server.join(timeout=5.0)
        vehicle.close()
        bridge.close()
        sim.close()
    assert sim.drone_state().p_world[2] < 0.2


def test_ardupilot_gcs_failsafe_after_a_link_drop_returns_and_lands(specs):
    platform, world, mission = specs
    # The shipped missions land on a lost link; this one names `return` (FS_GCS_ENABLE 1, RTL).
    mission = mission.model_copy(update={"safety": mission.safety.model_copy(update={"failsafe": "return"})})
    backend = build_sitl_backend(platform, world, mission, 3, "ardupilot")
    v, clock, sim, bridge = backend.vehicle, backend.clock, backend.sim, backend.bridge
    try:
        v.connect()
        home = sim.drone_state().p_world.copy()
        v.arm()
        v.takeoff(1.0)
        while v.telemetry().p_world[2] < 0.95:
            clock.sleep_until(clock.now() + 0.02)
        goal = home + np.array([1.0, 0.5, 1.0 - home[2]])
        for _ in range(150):
            v.set_position_target(goal, 0.0)
            clock.sleep_until(clock.now() + 0.02)
        t_drop = clock.now()
        bridge.inject_link_loss(t_drop, 9.0)
        ages = []
        while clock.now() < t_drop + 8.0:  # the mission loop keeps going, the radio does not
            tel = v.telemetry()
            ages.append(tel.link_age_s)
            v.set_position_target(goal, 0.0)
            clock.sleep_until(clock.now() + 0.02)
        # Telemetry's link age is what the mission's guards turn into link_degraded / link_lost.
        assert max(ages) > 7.5 and ages[int(len(ages) * 0.1)] > 0.5
        fs = [t for t, e in bridge.events if e == "GCS Failsafe"]
        # FS_GCS_TIMEOUT: 5 s after the last heartbeat, which came up to 1 s before the drop
        assert len(fs) == 1 and 3.95 <= fs[0] - t_drop <= 5.05
        assert bridge.mode == "RTL"  # FS_GCS_ENABLE 1, as the real firmware flies it (tests/ardupilot)
        while (sim.motors_enabled or clock.now() < t_drop + 10.0) and clock.now() < t_drop + 40.0:
            clock.sleep_until(clock.now() + 0.1)  # until it has landed and the link is back
        s = sim.drone_state()
        assert not sim.motors_enabled and s.landed
        assert np.linalg.norm(s.p_world[:2] - home[:2]) < 0.3  # back where it took off
        tel = v.telemetry()
        assert tel.link_age_s < 0.1 and not tel.armed and tel.mode == "RTL"
    finally:
        backend.close()
        sim.close()
