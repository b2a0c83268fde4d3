"""`--backend mavlink`'s pre-flight on the autopilot's own GCS failsafe, one contract run against our fake
ArduCopter (the MAVLink bridge behind `--backend sitl`) and against the real ArduCopter SITL firmware: both
boot with FS_GCS_ENABLE 0 (stock), and `backends.mavlink.preflight` (what `build_mavlink_backend` runs on a
real copter) must judge, set, keep or refuse it the same way on both.

    DRONEVLA_ARDUPILOT_SITL=../shared/sitl/arducopter \
        python -m pytest tests/ardupilot/test_mavlink_link_failsafe_contract.py
"""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.backends.ardupilot import build_ardupilot_backend, warm_up
from dronevla_cli.backends.mavlink import MavlinkBackendError, preflight
from dronevla_cli.backends.sitl import build_sitl_backend
from dronevla_cli.sim.autopilot_params import INT8
from dronevla_cli.vehicle.check import LINK_FAILSAFE, CheckReport, check_vehicle
from dronevla_cli.vehicle.mavlink_failsafe import read_params, set_params_confirmed

pytestmark = [pytest.mark.timeout(120), pytest.mark.ardupilot]
LISTEN_S = 2.0  # sim seconds: long enough to see a 1 Hz heartbeat twice


class Copter:
    """A stock ArduCopter, fake or real, ready on the pad (estimator warm), our driver connected to it,
    FS_GCS_ENABLE 0: `vehicle`, `clock`, `sim`."""

    def __init__(self, kind: str, airframe, sitl_binary, failsafe: str = "land"):
        platform, world, mission = airframe
        safety = mission.safety.model_copy(update={"failsafe": failsafe})
        self.mission = mission.model_copy(update={"safety": safety})
        self.kind = kind
        if kind == "real":
            self.backend = build_ardupilot_backend(platform, world, self.mission, seed=0,
                                                   sitl_path=str(sitl_binary), warm=False)  # fmt: skip
            self.backend.gcs_failsafe = None  # the warm-up leaves FS_GCS_* as the firmware boots (0)
            warm_up(self.backend)
        else:
            self.backend = build_sitl_backend(platform, world, self.mission, 0, "ardupilot")
            self.backend.bridge.params.fs_gcs_enable = "NONE"  # as the real firmware boots
            self.backend.vehicle.connect(wait_for_position=True)
        self.vehicle, self.clock, self.sim = self.backend.vehicle, self.backend.clock, self.backend.sim

    def fs_gcs(self) -> dict[str, float | None]:
        return read_params(self.vehicle, ["FS_GCS_ENABLE", "FS_GCS_TIMEOUT"], 3.0)

    def preflight(self):
        return preflight(self.vehicle, "contract", self.mission.safety, listen_s=LISTEN_S)

    def drop_param_sets(self) -> None:
        """Our PARAM_SETs never reach the autopilot (a radio that loses them): nothing is echoed."""
        self.vehicle.link.mav.param_set_send = lambda *a, **k: None

    def drop_param_values(self) -> None:
        """The autopilot's PARAM_VALUE answers never reach us (a firmware that does not answer)."""
        if self.kind == "real":
            handle = self.vehicle._handle
            self.vehicle._handle = lambda msg: None if msg.get_type() == "PARAM_VALUE" else handle(msg)
        else:
            self.backend.bridge.param_server.handle = lambda mav, msg: None

    def until(self, cond, limit_s: float) -> bool:
        t_end = self.clock.now() + limit_s
        while self.clock.now() < t_end and not cond():
            self.vehicle.telemetry()  # a live mission loop: our heartbeat goes on
            self.clock.sleep_until(self.clock.now() + 0.02)
        return bool(cond())

    def close(self) -> None:
        self.backend.close()
        if self.kind == "fake":
            self.sim.close()


@pytest.fixture(params=["fake", "real"])
def copter(request, airframe, sitl_binary):
    made = []

    def make(**kw) -> Copter:
        c = Copter(request.param, airframe, sitl_binary, **kw)
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()


def test_vehicle_check_fails_a_stock_gcs_failsafe_and_writes_nothing(copter):
    c = copter()
    report = check_vehicle(c.vehicle, CheckReport("contract"), listen_s=LISTEN_S)
    item = next(i for i in report.items if i.name == LINK_FAILSAFE)
    assert (item.value, item.ok) == ("FS_GCS_ENABLE 0 (disabled)", False)
    assert "would fly on, armed" in item.why and "`dronevla run` sets it" in item.why
    others = [i.name for i in report.items if i.ok is False and i.name != LINK_FAILSAFE]
    assert not others, report.items  # a copter ready on the pad: only the failsafe fails
    assert c.fs_gcs()["FS_GCS_ENABLE"] == 0


@pytest.mark.parametrize(("failsafe", "expect"), [("land", 5), ("return", 1)])
def test_preflight_sets_the_missions_gcs_failsafe_and_confirms_it(copter, failsafe, expect):
    c = copter(failsafe=failsafe)
    report, used, was_set = c.preflight()
    assert was_set and report.passed and (used.enable, used.timeout_s) == (expect, 5.0)
    item = next(i for i in report.items if i.name == LINK_FAILSAFE)
    assert item.ok and item.value.startswith(f"set and confirmed: FS_GCS_ENABLE {expect} (")
    assert f"from the mission's failsafe: {failsafe}" in item.value
    assert c.fs_gcs() == {"FS_GCS_ENABLE": expect, "FS_GCS_TIMEOUT": 5.0}  # a fresh read, not our echo
    assert not c.vehicle.telemetry().armed
    # and `vehicle check` now passes it, naming the action
    again = check_vehicle(c.vehicle, CheckReport("contract"), listen_s=LISTEN_S)
    item = next(i for i in again.items if i.name == LINK_FAILSAFE)
    assert item.ok and item.value.startswith(f"FS_GCS_ENABLE {expect} (")
    assert "FS_GCS_TIMEOUT 5 s" in item.value


def test_the_owners_own_gcs_failsafe_is_kept_and_said_so(copter):
    c = copter()
    set_params_confirmed(c.vehicle, {"FS_GCS_ENABLE": (3.0, INT8)})  # the owner chose SmartRTL or RTL
    _, used, was_set = c.preflight()
    assert not was_set and used.enable == 3
    assert used.describe() == ("FS_GCS_ENABLE 3 (SmartRTL or RTL), FS_GCS_TIMEOUT 5 s, from the vehicle's "
                               "own parameters, in place of the mission's (land: 5, 5 s)")  # fmt: skip
    assert c.fs_gcs()["FS_GCS_ENABLE"] == 3


def test_a_copter_that_never_echoes_the_set_is_refused_and_left_disarmed(copter):
    c = copter()
    c.drop_param_sets()
    said = r"did not confirm FS_GCS_ENABLE 5: no PARAM_VALUE came back after 3 PARAM_SETs .*not arming"
    with pytest.raises(MavlinkBackendError, match=said) as info:
        c.preflight()
    assert info.value.exit_code == 3
    assert c.fs_gcs()["FS_GCS_ENABLE"] == 0 and not c.vehicle.telemetry().armed


def test_a_copter_that_never_answers_a_parameter_is_refused(copter):
    c = copter()
    c.drop_param_values()
    said = r"link-loss failsafe not answered \(the vehicle did not report FS_GCS_ENABLE"
    with pytest.raises(MavlinkBackendError, match=said) as info:
        c.preflight()
    assert info.value.exit_code == 3 and not c.vehicle.telemetry().armed


def test_after_preflight_a_lost_link_lands_by_the_autopilots_own_failsafe(copter):
    """What it is for: our loop stops mid-flight (heartbeat, setpoints gone); the copter lands by itself."""
    c = copter()
    c.preflight()
    v = c.vehicle
    v.arm()
    v.takeoff(1.2)
    assert c.until(lambda: v.telemetry().p_world[2] > 1.1, 12.0)
    v.set_position_target(v.telemetry().p_world + np.array([0.5, 0.0, 0.0]), 0.0)
    c.until(lambda: False, 2.0)
    t_stall = c.clock.now()
    c.clock.sleep_until(t_stall + 7.0)  # FS_GCS_TIMEOUT 5 s; our last heartbeat up to 1 s before the stall
    assert v.telemetry().mode == "LAND" and v.takeover_mode == "LAND"
    v.yield_control()
    assert c.until(lambda: v.telemetry().landed and not v.telemetry().armed, 20.0)
