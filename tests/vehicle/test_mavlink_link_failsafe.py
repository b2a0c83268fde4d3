"""The autopilot's own link-loss failsafe on `--backend mavlink` (vehicle.mavlink_failsafe): the rules on
what each firmware reports, and PX4 (NAV_DLL_ACT, COM_DL_LOSS_T; integers packed bytewise) through our
fake PX4 (the MAVLink bridge, lockstep). ArduCopter, fake and real firmware: tests/ardupilot/
test_mavlink_link_failsafe_contract.py."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.backends.mavlink import MavlinkBackend, MavlinkBackendError, preflight
from dronevla_cli.backends.sitl import build_sitl_backend
from dronevla_cli.config import SafetySpec
from dronevla_cli.sim.autopilot_params import INT32
from dronevla_cli.vehicle.check import LINK_FAILSAFE, CheckReport, check_vehicle
from dronevla_cli.vehicle.mavlink_failsafe import (
    FailsafeError,
    GcsFailsafe,
    LinkFailsafeReading,
    gcs_failsafe_for,
    read_params,
    set_params_confirmed,
)

pytestmark = pytest.mark.timeout(60)
LISTEN_S = 2.0


# --- the rules ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("autopilot", "values", "value", "ok"),
    [("ardupilot", {"FS_GCS_ENABLE": 0, "FS_GCS_TIMEOUT": 5}, "FS_GCS_ENABLE 0 (disabled)", False),
     ("ardupilot", {"FS_GCS_ENABLE": 5, "FS_GCS_TIMEOUT": 5}, "FS_GCS_ENABLE 5 (Land) after FS_GCS_TIMEOUT "
      "5 s", True),
     ("ardupilot", {"FS_GCS_ENABLE": 7, "FS_GCS_TIMEOUT": 9}, "FS_GCS_ENABLE 7 (Brake or Land) after "
      "FS_GCS_TIMEOUT 9 s", True),
     # a firmware from before FS_GCS_TIMEOUT: its fixed 5 s
     ("ardupilot", {"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": None}, "FS_GCS_ENABLE 1 (RTL) after FS_GCS_TIMEOUT "
      "5 s", True),
     ("ardupilot", {"FS_GCS_ENABLE": 2, "FS_GCS_TIMEOUT": 5}, "FS_GCS_ENABLE 2", False),  # removed in 4.0
     ("ardupilot", {"FS_GCS_ENABLE": None, "FS_GCS_TIMEOUT": None}, "not answered", False),
     ("px4", {"NAV_DLL_ACT": 0, "COM_DL_LOSS_T": 10}, "NAV_DLL_ACT 0 (disabled)", False),
     ("px4", {"NAV_DLL_ACT": 1, "COM_DL_LOSS_T": 10}, "NAV_DLL_ACT 1", False),  # Hold: hovers, armed
     ("px4", {"NAV_DLL_ACT": 3, "COM_DL_LOSS_T": 10}, "NAV_DLL_ACT 3 (Land mode) after COM_DL_LOSS_T 10 s",
      True),
     ("px4", {"NAV_DLL_ACT": 2, "COM_DL_LOSS_T": 5, "COM_DLL_EXCEPT": 4}, "NAV_DLL_ACT 2 (Return mode), but "
      "COM_DLL_EXCEPT 4 ignores the link loss in Offboard", False),
     ("px4", {"NAV_DLL_ACT": 2, "COM_DL_LOSS_T": 5, "COM_DLL_EXCEPT": 3}, "NAV_DLL_ACT 2 (Return mode) after "
      "COM_DL_LOSS_T 5 s", True),  # Mission and Auto modes excepted: not the mode we fly
     ("px4", {"NAV_DLL_ACT": None, "COM_DL_LOSS_T": None}, "not answered", False)],
)  # fmt: skip
def test_what_passes_as_a_link_loss_failsafe(autopilot, values, value, ok):
    got_value, got_ok, why = LinkFailsafeReading(autopilot, values).verdict()
    assert (got_value, got_ok) == (value, ok)
    assert bool(why) != ok  # a failure says what to do; a pass says nothing more
    if "Hold" in why or value.startswith("NAV_DLL_ACT 1"):
        assert "hover, armed" in why


def test_px4s_offboard_loss_action_is_reported_not_judged():
    reading = LinkFailsafeReading("px4", {"NAV_DLL_ACT": 3, "COM_OBL_RC_ACT": 0, "COM_OF_LOSS_T": 1.0})
    assert reading.offboard_loss() == "COM_OBL_RC_ACT 0 (Position mode) after COM_OF_LOSS_T 1 s"
    assert LinkFailsafeReading("ardupilot", {"FS_GCS_ENABLE": 5}).offboard_loss() is None


@pytest.mark.parametrize(("failsafe", "enable"), [("land", 3), ("return", 2)])
def test_px4_gets_the_missions_failsafe_after_our_link_guard(failsafe, enable):
    fs = gcs_failsafe_for(SafetySpec(failsafe=failsafe), autopilot="px4")
    assert (fs.enable, fs.timeout_s) == (enable, 5.0)  # link_timeout_s 3 + 2; COM_DL_LOSS_T's minimum 5
    assert gcs_failsafe_for(SafetySpec(link_timeout_s=400), autopilot="px4").timeout_s == 300.0  # its max
    assert fs.params() == {"NAV_DLL_ACT": (float(enable), 6), "COM_DL_LOSS_T": (5.0, 6)}  # both INT32


def test_the_owners_hold_is_refused_not_overwritten():
    reading = LinkFailsafeReading("px4", {"NAV_DLL_ACT": 1, "COM_DL_LOSS_T": 10})
    from dronevla_cli.vehicle.mavlink_failsafe import ensure_link_failsafe

    with pytest.raises(FailsafeError, match=r"link-loss failsafe is NAV_DLL_ACT 1: Hold mode") as info:
        ensure_link_failsafe(None, SafetySpec(), reading)  # refused before anything touches a vehicle
    assert info.value.exit_code == 3


def test_the_backend_logs_the_failsafe_it_flies_with_once():
    events = []

    class Log:
        def log_event(self, kind, **details):
            events.append((kind, details))

    class Vehicle:
        def drain_statustext(self):
            return []

    backend = MavlinkBackend(Vehicle(), None, None, None, None)
    backend.link_failsafe = GcsFailsafe(3, 5.0, "the mission's failsafe: land", "px4")
    backend.link_failsafe_set = True
    backend.poll(Log())
    backend.poll(Log())
    assert events == [("autopilot_params", {"NAV_DLL_ACT": 3, "COM_DL_LOSS_T": 5.0, "action": "Land mode",
                                            "source": "the mission's failsafe: land", "set": True,
                                            "confirmed": True})]  # fmt: skip


# --- PX4, through the fake ---------------------------------------------------------------------------------


@pytest.fixture
def px4(specs):
    """A stock PX4 (NAV_DLL_ACT 0) on the pad, the driver connected; (backend, mission)."""
    platform, world, mission = specs
    backend = build_sitl_backend(platform, world, mission, 0, "px4")
    backend.bridge.params.nav_dll_act = "NONE"  # PX4's own default: disabled
    backend.bridge.params.com_dl_loss_t = 10.0
    backend.vehicle.connect(wait_for_position=True)
    yield backend, mission
    backend.close()
    backend.sim.close()


def _dll(backend) -> dict:
    return read_params(backend.vehicle, ["NAV_DLL_ACT", "COM_DL_LOSS_T"], 3.0)


def test_px4_stock_fails_the_check_then_preflight_sets_land_and_confirms_it(px4):
    backend, mission = px4
    report = check_vehicle(backend.vehicle, CheckReport("fake px4"), listen_s=LISTEN_S)
    item = next(i for i in report.items if i.name == LINK_FAILSAFE)
    assert (item.value, item.ok) == ("NAV_DLL_ACT 0 (disabled)", False)
    assert [i for i in report.items if i.ok is False] == [item]
    offboard = next(i for i in report.items if i.name == "offboard-loss action")  # reported, not judged
    assert (offboard.value, offboard.ok) == ("COM_OBL_RC_ACT 0 (Position mode) after COM_OF_LOSS_T 1 s", None)
    report, used, was_set = preflight(backend.vehicle, "fake px4", mission.safety, listen_s=LISTEN_S)
    assert was_set and report.passed
    said = "NAV_DLL_ACT 3 (Land mode), COM_DL_LOSS_T 5 s, from the mission's failsafe: land"
    assert used.describe() == said
    assert _dll(backend) == {"NAV_DLL_ACT": 3.0, "COM_DL_LOSS_T": 5.0}  # decoded from PX4's bytewise integers
    assert backend.bridge.params.nav_dll_act == "LAND" and not backend.vehicle.telemetry().armed


def test_px4_owners_return_is_kept_and_nothing_is_written(px4):
    backend, mission = px4
    backend.bridge.params.nav_dll_act = "RTL"
    report, used, was_set = preflight(backend.vehicle, "fake px4", mission.safety, listen_s=LISTEN_S)
    assert not was_set and used.enable == 2
    item = next(i for i in report.items if i.name == LINK_FAILSAFE)
    said = "kept: NAV_DLL_ACT 2 (Return mode), COM_DL_LOSS_T 10 s, from the vehicle's own parameters, "
    assert item.ok and item.value == said + "in place of the mission's (land: 3, 5 s)"
    assert backend.bridge.rx_counts.get("PARAM_SET", 0) == 0


def test_px4_that_never_echoes_the_set_is_refused_disarmed(px4):
    backend, mission = px4
    backend.vehicle.link.mav.param_set_send = lambda *a, **k: None
    with pytest.raises(MavlinkBackendError, match=r"did not confirm NAV_DLL_ACT 3: no PARAM_VALUE") as info:
        preflight(backend.vehicle, "fake px4", mission.safety, listen_s=LISTEN_S)
    assert info.value.exit_code == 3
    assert backend.bridge.params.nav_dll_act == "NONE" and not backend.vehicle.telemetry().armed


def test_px4_already_armed_is_refused_without_a_write(px4):
    backend, mission = px4
    v = backend.vehicle
    v.arm()
    with pytest.raises(MavlinkBackendError, match=r"armed yes \(the vehicle is already armed\)"):
        preflight(v, "fake px4", mission.safety, listen_s=LISTEN_S)
    assert backend.bridge.rx_counts.get("PARAM_SET", 0) == 0


def test_px4_after_preflight_a_stalled_loop_lands_by_its_own_failsafe(px4):
    backend, mission = px4
    preflight(backend.vehicle, "fake px4", mission.safety, listen_s=LISTEN_S)
    v, clock = backend.vehicle, backend.clock
    _take_off(backend)
    v.set_position_target(v.telemetry().p_world + np.array([0.5, 0.0, 0.0]), 0.0)
    clock.sleep_until(clock.now() + 8.0)  # our loop stalls: no heartbeat for more than COM_DL_LOSS_T 5 s
    assert v.telemetry().mode == "LAND" and v.takeover_mode == "LAND"


def _take_off(backend) -> None:
    """Arm and climb to 1.1 m (12 s at most)."""
    v, clock = backend.vehicle, backend.clock
    v.arm()
    v.takeoff(1.2)
    t_end = clock.now() + 12.0
    while clock.now() < t_end and v.telemetry().p_world[2] < 1.1:
        clock.sleep_until(clock.now() + 0.02)


def _fly_then_stall(backend, stall_s: float):
    """Take off in Offboard, then our loop stalls (no setpoint, no heartbeat) for `stall_s`; the modes."""
    v, clock = backend.vehicle, backend.clock
    _take_off(backend)
    v.set_position_target(v.telemetry().p_world, 0.0)
    assert backend.bridge.mode == "OFFBOARD"
    clock.sleep_until(clock.now() + stall_s)
    return [e for _, e in backend.bridge.events if e.startswith("mode ")]


def test_px4_told_to_ignore_the_link_loss_in_offboard_holds_armed_which_is_why_it_is_refused(px4):
    backend, mission = px4
    backend.bridge.params.nav_dll_act, backend.bridge.params.com_dll_except = "LAND", 4
    with pytest.raises(MavlinkBackendError, match=r"COM_DLL_EXCEPT 4 ignores the link loss in Offboard"):
        preflight(backend.vehicle, "fake px4", mission.safety, listen_s=LISTEN_S)
    # What the refusal spares: the offboard loss holds, and with bit 2 the link loss is never acted on.
    modes = _fly_then_stall(backend, 14.0)  # past COM_OF_LOSS_T 1 s and COM_DL_LOSS_T 10 s
    assert modes[1:] == ["mode OFFBOARD -> LOITER"] and backend.vehicle.telemetry().armed
    assert backend.sim.drone_state().p_world[2] > 1.0


@pytest.mark.parametrize(("obl_act", "modes"), [
    (0, ["mode OFFBOARD -> LOITER", "mode LOITER -> LAND"]),  # stock: hold, then NAV_DLL_ACT 3 at 10 s
    (4, ["mode OFFBOARD -> LAND"]),  # COM_OBL_RC_ACT 4: Land on the offboard loss itself
])  # fmt: skip
def test_px4s_offboard_loss_action_then_its_link_loss_action(px4, obl_act, modes):
    backend, _ = px4
    backend.bridge.params.nav_dll_act = "LAND"
    set_params_confirmed(backend.vehicle, {"COM_OBL_RC_ACT": (obl_act, INT32)})  # packed bytewise, echoed
    after_takeoff = _fly_then_stall(backend, 16.0)[1:]  # after the take-off's LOITER -> OFFBOARD
    assert after_takeoff[: len(modes)] == modes
    assert backend.sim.drone_state().landed and not backend.vehicle.telemetry().armed
