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


class _AnsweringVehicle:
    """A connected MavlinkVehicle's parameter side: each PARAM_REQUEST_READ answered at once with the float
    PARAM_VALUE carries, packed as the firmware packs it (PX4: an integer's bytes in the float)."""

    def __init__(self, autopilot, values):
        import threading
        from types import SimpleNamespace

        from dronevla_cli.mocap.param_check import EXTNAV_KINDS
        from dronevla_cli.sim.autopilot_params import REAL32, encode

        self.state = SimpleNamespace(autopilot=autopilot, system=1, component=1)
        self.params, self._lock = {}, threading.Lock()
        wire = {n: encode(autopilot, EXTNAV_KINDS.get(n, REAL32), v) for n, v in values.items()}
        answer = lambda _s, _c, name, _i: self.params.__setitem__(name.decode(), wire[name.decode()])  # noqa: E731
        self.link = SimpleNamespace(mav=SimpleNamespace(param_request_read_send=answer))

    def _wait(self, done, timeout_s):
        return done()


def test_px4s_integer_parameters_are_read_from_their_bytes():
    from dronevla_cli.mocap.param_check import check_extnav
    from dronevla_cli.sim.autopilot_params import INT32, REAL32, encode

    assert encode("px4", INT32, 3) < 1e-40  # EKF2_HGT_REF 3 on the wire: a denormal float, 0 if read as one
    assert encode("px4", REAL32, 3) == 3.0
    failing = lambda items: {n for n, _, ok, _ in items if not ok}  # noqa: E731
    assert failing(check_extnav(_AnsweringVehicle("px4", PX4_GOOD))) == set()
    wrong = _AnsweringVehicle("px4", {**PX4_GOOD, "EKF2_HGT_REF": 1})
    assert failing(check_extnav(wrong)) == {"EKF2_HGT_REF"}
    assert failing(check_extnav(_AnsweringVehicle("ardupilot", AP_GOOD))) == set()
