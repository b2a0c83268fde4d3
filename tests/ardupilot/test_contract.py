"""One contract for ArduCopter, run against our fake (`--backend sitl --autopilot ardupilot`, the
MAVLink bridge) and against the real firmware (`--backend ardupilot`): arm refused before the estimator
is ready, GUIDED, take-off, target following, land and disarm, link loss -> GCS failsafe, signing, and
the GCS failsafe set from the mission (PARAM_SET, confirmed) before anything can arm. Both boot with
FS_GCS_ENABLE 0 (stock ArduCopter); `ready()` sets it on both with the backend's own `set_gcs_failsafe`.
Where they differ, the fake is wrong (and was fixed: SYS_STATUS's pre-arm bit, FS_GCS_ENABLE 1 = RTL)."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.backends.ardupilot import (
    PREARM_OK,
    ArdupilotBackendError,
    build_ardupilot_backend,
    gcs_failsafe_for,
    set_gcs_failsafe,
    warm_up,
)
from dronevla_cli.backends.sim import build_sim_backend
from dronevla_cli.backends.sitl import build_sitl_backend
from dronevla_cli.mocap.param_check import read_params
from dronevla_cli.sim.mavlink_bridge import LockstepClock, MavlinkBridge
from dronevla_cli.vehicle.base import VehicleError
from dronevla_cli.vehicle.mavlink_io import signing_key_from_text
from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

pytestmark = [pytest.mark.timeout(120), pytest.mark.ardupilot]
EKF_READY_S = 41.0  # the fake's estimator as slow as the real one's (measured: ~41 s of sim time)


class Harness:
    """One autopilot, fake or real, with our driver on it: `vehicle`, `clock`, `sim`; `ready()` waits
    until its pre-arm checks pass; `fly(dt)` runs a live mission loop, `stall(dt)` a hung one."""

    def __init__(self, kind: str, airframe, sitl_binary, *, fs_gcs: bool = False, key: bytes | None = None,
                 failsafe: str | None = None):  # fmt: skip
        platform, world, mission = airframe
        if failsafe is not None:  # the mission's safety.failsafe
            safety = mission.safety.model_copy(update={"failsafe": failsafe})
            mission = mission.model_copy(update={"safety": safety})
        self.kind = kind
        params = {"FS_GCS_ENABLE": 1} if fs_gcs else {}  # the user's own value, as `sitl_params`
        self.gcs_failsafe = gcs_failsafe_for(mission.safety, params)
        if kind == "real":
            self.backend = build_ardupilot_backend(
                platform, world, mission, seed=0, sitl_path=str(sitl_binary), params=params, signing_key=key,
                warm=False,
            )
            self._closers = [self.backend.close]
        elif key is not None:  # an unsigned fake with a signing driver
            base = build_sim_backend(platform, world, mission, 0)
            clock = LockstepClock(base.sim)
            vehicle = MavlinkVehicle("udpin:127.0.0.1:0", clock=clock, signing_key=key,
                                     heartbeat_timeout_s=3.0)  # fmt: skip
            bridge = MavlinkBridge(base.sim, base.vehicle, "ardupilot", f"udpout:127.0.0.1:{vehicle.open()}",
                                   ekf_ready_s=EKF_READY_S)  # fmt: skip
            clock.bridge = bridge
            clock.services.append(vehicle.service)
            base.vehicle, base.clock = vehicle, clock
            self.backend = base
            self._closers = [vehicle.close, bridge.close, base.sim.close]
        else:
            self.backend = build_sitl_backend(platform, world, mission, 0, "ardupilot",
                                              ekf_ready_s=EKF_READY_S)  # fmt: skip
            self.backend.bridge.params.fs_gcs_enable = "NONE"  # as the real firmware boots
            self._closers = [self.backend.close, self.backend.sim.close]
        self.vehicle, self.clock, self.sim = self.backend.vehicle, self.backend.clock, self.backend.sim

    def connect(self) -> None:
        self.vehicle.connect(wait_for_position=False)

    def ready(self) -> None:
        if self.kind == "real":
            warm_up(self.backend)
            return
        self.vehicle.connect(wait_for_position=True)
        set_gcs_failsafe(self.vehicle, self.gcs_failsafe)  # what warm_up does on the real firmware
        assert self.until(lambda: self.vehicle.state.sensors_health & PREARM_OK, 60.0)
        self.vehicle.anchor_world(self.sim.drone_state().p_world)

    def never_echo_params(self) -> None:
        """The vehicle answers no PARAM message (the fake's server mute; the real one's answers dropped)."""
        if self.kind == "real":
            handle = self.vehicle._handle
            self.vehicle._handle = lambda msg: None if msg.get_type() == "PARAM_VALUE" else handle(msg)
        else:
            self.backend.bridge.param_server.handle = lambda mav, msg: None

    def until(self, cond, limit_s: float) -> bool:
        t_end = self.clock.now() + limit_s
        while self.clock.now() < t_end and not cond():
            self.vehicle.telemetry()  # a live mission loop: it keeps our heartbeat going
            self.clock.sleep_until(self.clock.now() + 0.02)
        return bool(cond())

    def fly(self, dt_s: float) -> None:
        t_end = self.clock.now() + dt_s
        self.until(lambda: self.clock.now() >= t_end, dt_s + 1.0)

    def stall(self, dt_s: float) -> None:
        self.clock.sleep_until(self.clock.now() + dt_s)  # time runs, our loop does not

    def truth(self) -> np.ndarray:
        return self.sim.drone_state().p_world

    def close(self) -> None:
        for fn in self._closers:
            fn()


@pytest.fixture(params=["fake", "real"])
def autopilot(request, airframe, sitl_binary):
    made = []

    def make(**kw) -> Harness:
        h = Harness(request.param, airframe, sitl_binary, **kw)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


def test_arming_is_refused_until_the_estimator_is_ready_then_guided(autopilot):
    h = autopilot()
    h.connect()
    h.vehicle.arm_timeout_s = 0.5
    with pytest.raises(VehicleError) as info:
        h.vehicle.arm()
    assert "no STATUSTEXT since the command" not in str(info.value)  # it says why
    assert "Arm" in str(info.value) or "arm" in str(info.value)
    assert not h.vehicle.telemetry().armed
    assert not h.vehicle.state.sensors_health & PREARM_OK
    h.ready()
    h.vehicle.arm_timeout_s = 15.0
    h.vehicle.arm()
    assert h.until(lambda: h.vehicle.telemetry().armed, 2.0)
    assert h.vehicle.telemetry().mode == "GUIDED" and h.vehicle.state.sensors_health & PREARM_OK


def test_take_off_follow_a_target_land_and_disarm(autopilot):
    h = autopilot()
    h.ready()
    v = h.vehicle
    p0 = v.telemetry().p_world.copy()
    v.arm()
    v.takeoff(1.2)
    assert h.until(lambda: abs(v.telemetry().p_world[2] - 1.2) < 0.1 and abs(v.telemetry().v_world[2]) < 0.1,
                   12.0)  # fmt: skip
    goal = v.telemetry().p_world + np.array([0.6, -0.3, 0.0])
    sent = v.set_position_target(goal, 0.3)
    assert sent.accepted
    assert h.until(lambda: np.linalg.norm(v.telemetry().p_world - goal) < 0.08, 10.0)
    np.testing.assert_allclose(v.telemetry().p_world, h.truth(), atol=0.1)  # the estimate, in the world
    h.fly(1.0)
    assert abs(v.telemetry().yaw_rad - 0.3) < 0.1
    v.land()
    assert h.until(lambda: v.telemetry().landed and not v.telemetry().armed, 15.0)
    assert v.telemetry().mode == "LAND" and v.takeover_mode is None
    assert np.linalg.norm(h.truth()[:2] - goal[:2]) < 0.3 and h.truth()[2] - p0[2] < 0.05


def test_link_loss_sets_off_the_gcs_failsafe_rtl(autopilot):
    h = autopilot(fs_gcs=True)
    h.ready()
    v = h.vehicle
    v.arm()
    v.takeoff(1.2)
    assert h.until(lambda: v.telemetry().p_world[2] > 1.1, 12.0)
    v.set_position_target(v.telemetry().p_world + np.array([0.8, 0.0, 0.0]), 0.0)
    h.fly(3.0)
    t_stall = h.clock.now()
    h.stall(7.0)  # FS_GCS_TIMEOUT is 5 s; our last heartbeat went out up to 1 s before the stall
    v.telemetry()
    assert v.telemetry().mode == "RTL" and v.takeover_mode == "RTL"
    assert 4.0 <= v.takeover_t - t_stall <= 7.0
    v.yield_control()
    assert h.until(lambda: v.telemetry().landed and not v.telemetry().armed, 40.0)


@pytest.mark.parametrize(("failsafe", "expect"), [(None, 5), ("return", 1)])
def test_the_gcs_failsafe_is_set_from_the_mission_before_arming(autopilot, failsafe, expect):
    """Stock FS_GCS_ENABLE is 0 (no failsafe at all); after the connect and pre-flight it reads back, with
    PARAM_REQUEST_READ, as the mission says: land (the default) -> 5, return -> 1; FS_GCS_TIMEOUT 5 s."""
    h = autopilot(failsafe=failsafe)
    h.connect()
    assert read_params(h.vehicle, ["FS_GCS_ENABLE"])["FS_GCS_ENABLE"] == 0  # as the firmware boots
    h.ready()
    got = read_params(h.vehicle, ["FS_GCS_ENABLE", "FS_GCS_TIMEOUT"])
    assert got == {"FS_GCS_ENABLE": expect, "FS_GCS_TIMEOUT": 5.0}
    h.vehicle.arm()
    assert h.until(lambda: h.vehicle.telemetry().armed, 2.0)


def test_a_vehicle_that_never_echoes_the_parameter_is_refused_before_arming(autopilot):
    h = autopilot()
    h.connect()
    h.never_echo_params()
    said = r"did not confirm FS_GCS_ENABLE 5: no PARAM_VALUE came back after 3 PARAM_SETs .*not arming"
    with pytest.raises(ArdupilotBackendError, match=said) as info:
        h.ready()
    assert info.value.exit_code == 3
    assert not h.vehicle.telemetry().armed


def test_signing_an_unsigned_vehicle_is_told_apart_from_a_missing_one(autopilot):
    h = autopilot(key=signing_key_from_text("ours"))
    with pytest.raises(VehicleError, match=r"is there, but its messages were dropped: [1-9]\d* unsigned"):
        h.connect()
    assert h.vehicle.signing_counts()["good"] == 0


def test_the_fakes_fs_gcs_enable_numbers_are_arducopters(airframe):
    """ArduCopter/Parameters.cpp: 1 RTL, 3 SmartRTL or RTL, 5 Land; one it does not model (4, SmartRTL or
    Land) is refused: its old value comes back, and the confirmation says what the vehicle reports."""
    from dronevla_cli.backends.ardupilot import set_params_confirmed
    from dronevla_cli.sim.autopilot_params import INT8

    h = Harness("fake", airframe, None)
    try:
        h.connect()
        for number, action in ((3, "SMART_RTL"), (1, "RTL"), (5, "LAND")):
            set_params_confirmed(h.vehicle, {"FS_GCS_ENABLE": (number, INT8)})
            assert h.backend.bridge.params.fs_gcs_enable == action
        with pytest.raises(ArdupilotBackendError, match=r"FS_GCS_ENABLE 4: it reports 5 after 3 PARAM_SETs"):
            set_params_confirmed(h.vehicle, {"FS_GCS_ENABLE": (4, INT8)})
    finally:
        h.close()
