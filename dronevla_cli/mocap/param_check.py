"""Is the autopilot set up to fly on motion capture? Its external-navigation parameters, read and judged.

    items = check_extnav(vehicle)     # [(name, value, ok, why), ...]: reads with PARAM_REQUEST_READ only

What each firmware needs (ArduPilot: "Non-GPS Position Estimation" and the EK3_SRC options; PX4: "Using
Vision or Motion Capture Systems"):
- ArduPilot: EK3_SRC1_POSXY 6 (ExternalNav); EK3_SRC1_VELXY 6 or 0; EK3_SRC1_POSZ 6 or 1 (baro);
  EK3_SRC1_YAW 6 (or 1, compass, which indoors is unreliable); VISO_TYPE not 0 (1 MAVLink, 3 VOXL);
  GPS1_TYPE 0 (GPS off indoors: a GPS with no fix blocks arming).
- PX4: EKF2_EV_CTRL with horizontal position (bit 0) and yaw (bit 3) on; EKF2_HGT_REF 3 (vision);
  EKF2_GPS_CTRL 0 (GPS off).
"""

from __future__ import annotations

from dronevla_cli.sim.autopilot_params import INT32
from dronevla_cli.vehicle.mavlink_failsafe import PARAM_KINDS
from dronevla_cli.vehicle.mavlink_failsafe import read_params as read_decoded

# name -> (allowed values, what is wrong otherwise); a callable judges bit fields.
ARDUPILOT_EXTNAV = {
    "EK3_SRC1_POSXY": ({6}, "horizontal position must come from ExternalNav (6)"),
    "EK3_SRC1_VELXY": ({6, 0}, "horizontal velocity: ExternalNav (6) or none (0)"),
    "EK3_SRC1_POSZ": ({6, 1}, "height: ExternalNav (6) or baro (1)"),
    "EK3_SRC1_YAW": ({6, 1}, "yaw: ExternalNav (6), or compass (1)"),
    "VISO_TYPE": (lambda v: v != 0, "0 ignores the mocap's messages: set 1 (MAVLink)"),
    "GPS1_TYPE": ({0}, "GPS on: indoors it has no fix; set 0"),
}
PX4_EXTNAV = {
    "EKF2_EV_CTRL": (lambda v: int(v) & 0b1001 == 0b1001, "needs horizontal position (bit 0), yaw (bit 3)"),
    "EKF2_HGT_REF": ({3}, "height reference must be vision (3)"),
    "EKF2_GPS_CTRL": ({0}, "GPS fusion on: set 0 indoors"),
}


def judge(autopilot: str, values: dict[str, float | None]) -> list[tuple[str, str, bool, str]]:
    """One (name, value, ok, why) per parameter; a parameter the vehicle did not answer fails."""
    rules = ARDUPILOT_EXTNAV if autopilot == "ardupilot" else PX4_EXTNAV
    items = []
    for name, (allowed, why) in rules.items():
        v = values.get(name)
        if v is None:
            items.append((name, "not answered", False, "the vehicle did not report it"))
            continue
        ok = allowed(v) if callable(allowed) else round(v) in allowed
        items.append((name, f"{v:g}", bool(ok), "" if ok else why))
    return items


# PX4 sends an integer parameter's bytes inside PARAM_VALUE's float (MAV_PARAM_TYPE_INT32, bytewise): read
# as a float, EKF2_HGT_REF 3 is 4.2e-45 and rounds to 0. ArduPilot casts, so its are plain floats.
EXTNAV_KINDS = {"EKF2_EV_CTRL": INT32, "EKF2_HGT_REF": INT32, "EKF2_GPS_CTRL": INT32}


def read_params(vehicle, names, timeout_s: float = 3.0) -> dict[str, float | None]:
    """PARAM_REQUEST_READ for each name (read-only: nothing is ever set), decoded as the firmware packs
    it; None where none came back."""
    return read_decoded(vehicle, list(names), timeout_s, kinds={**PARAM_KINDS, **EXTNAV_KINDS})


def check_extnav(vehicle, timeout_s: float = 3.0) -> list[tuple[str, str, bool, str]]:
    autopilot = vehicle.state.autopilot or "px4"
    names = list(ARDUPILOT_EXTNAV if autopilot == "ardupilot" else PX4_EXTNAV)
    return judge(autopilot, read_params(vehicle, names, timeout_s))
