"""The external-navigation parameter rules, each fault injected (PX4 has no firmware here to ask)."""

from __future__ import annotations

from dronevla_cli.mocap.param_check import judge

PX4_GOOD = {"EKF2_EV_CTRL": 15, "EKF2_HGT_REF": 3, "EKF2_GPS_CTRL": 0}
AP_GOOD = {"EK3_SRC1_POSXY": 6, "EK3_SRC1_VELXY": 6, "EK3_SRC1_POSZ": 6, "EK3_SRC1_YAW": 6, "VISO_TYPE": 1,
           "GPS1_TYPE": 0}  # fmt: skip


def _failing(autopilot, values):
    return {name for name, _, ok, _ in judge(autopilot, values) if not ok}


def test_good_setups_pass_and_each_wrong_parameter_is_named():
    assert _failing("px4", PX4_GOOD) == set() and _failing("ardupilot", AP_GOOD) == set()
    assert _failing("px4", {**PX4_GOOD, "EKF2_EV_CTRL": 7}) == {"EKF2_EV_CTRL"}  # yaw bit 3 off
    assert _failing("px4", {**PX4_GOOD, "EKF2_EV_CTRL": 8}) == {"EKF2_EV_CTRL"}  # horizontal position off
    assert _failing("px4", {**PX4_GOOD, "EKF2_HGT_REF": 1}) == {"EKF2_HGT_REF"}
    assert _failing("px4", {**PX4_GOOD, "EKF2_GPS_CTRL": 7}) == {"EKF2_GPS_CTRL"}
    assert _failing("ardupilot", {**AP_GOOD, "VISO_TYPE": 0}) == {"VISO_TYPE"}
    assert _failing("ardupilot", {**AP_GOOD, "EK3_SRC1_POSZ": 1}) == set()  # baro height is allowed
    two_wrong = {**AP_GOOD, "GPS1_TYPE": 1, "EK3_SRC1_YAW": 2}
    assert _failing("ardupilot", two_wrong) == {"GPS1_TYPE", "EK3_SRC1_YAW"}
    missing = dict(AP_GOOD)
    del missing["VISO_TYPE"]
    assert _failing("ardupilot", missing) == {"VISO_TYPE"}  # not answered fails, never passes
