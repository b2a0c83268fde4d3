"""The PARAM protocol for the parameters the fake autopilot models (PARAM_REQUEST_LIST / _READ / PARAM_SET
-> PARAM_VALUE), with each firmware's names, types and value encoding.

PX4 packs integers bytewise into PARAM_VALUE's float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE);
ArduPilot casts them (PARAM_ENCODE_C_CAST). MAVSDK reads each firmware the way it writes.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from dronevla_cli.vehicle.mavlink_io import mavlink

M = mavlink

REAL32, INT32, INT16, INT8 = (M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_INT16,
                              M.MAV_PARAM_TYPE_INT8)  # fmt: skip
# Failsafe actions as each firmware numbers them (PX4 NAV_DLL_ACT, ArduCopter FS_GCS_ENABLE). ArduCopter's
# 3 is "SmartRTL or RTL" (what the bridge's SMART_RTL flies); 4 "SmartRTL or Land", 6 and 7 are not modelled:
# set, they are refused (the old value echoed back).
PX4_DLL_ACT = {0: "NONE", 2: "RTL", 3: "LAND"}
# PX4 COM_OBL_RC_ACT (the offboard-loss action, commander params): 0 Position, 1 Altitude, 2 Stabilized,
# 3 Return, 4 Land, 5 Hold; 6 Terminate and 7 Disarm are not modelled (set, they are refused).
PX4_OBL_ACT = {0: "POSITION", 1: "ALTITUDE", 2: "STABILIZED", 3: "RTL", 4: "LAND", 5: "HOLD"}
AP_FS_GCS = {0: "NONE", 1: "RTL", 3: "SMART_RTL", 5: "LAND"}


@dataclass(frozen=True)
class Param:
    name: str  # the firmware's name
    attr: str  # the BridgeParams field it sets, or "stream:<MAV_DATA_STREAM>" (an ArduPilot SR0_* rate)
    kind: int  # MAV_PARAM_TYPE_*
    choices: dict[int, str] | None = None  # an enum parameter: number -> the BridgeParams value


TABLES = {
    "px4": (
        Param("MIS_TAKEOFF_ALT", "mis_takeoff_alt", REAL32),
        Param("COM_OF_LOSS_T", "com_of_loss_t", REAL32),
        Param("COM_DL_LOSS_T", "com_dl_loss_t", INT32),
        Param("NAV_DLL_ACT", "nav_dll_act", INT32, PX4_DLL_ACT),
        Param("COM_OBL_RC_ACT", "com_obl_rc_act", INT32, PX4_OBL_ACT),
        Param("COM_DLL_EXCEPT", "com_dll_except", INT32),
    ),
    "ardupilot": (
        Param("FS_GCS_ENABLE", "fs_gcs_enable", INT8, AP_FS_GCS),
        Param("FS_GCS_TIMEOUT", "fs_gcs_timeout", REAL32),
        Param("GUID_TIMEOUT", "guid_timeout", REAL32),
        # SERIAL0's stream rates (Hz; 0 as the firmware ships): how a stock ArduPilot is asked to stream
        Param("SR0_EXT_STAT", f"stream:{M.MAV_DATA_STREAM_EXTENDED_STATUS}", INT16),
        Param("SR0_POSITION", f"stream:{M.MAV_DATA_STREAM_POSITION}", INT16),
        Param("SR0_EXTRA1", f"stream:{M.MAV_DATA_STREAM_EXTRA1}", INT16),
        Param("SR0_EXTRA3", f"stream:{M.MAV_DATA_STREAM_EXTRA3}", INT16),
    ),
}


def encode(autopilot: str, kind: int, number: float) -> float:
    """The float PARAM_VALUE carries for `number` of type `kind`."""
    if kind == REAL32:
        return float(number)
    if autopilot == "px4":
        return struct.unpack("<f", struct.pack("<i", int(number)))[0]
    return float(int(number))


def decode(autopilot: str, kind: int, value: float) -> float:
    """The number a PARAM_SET's float means (the inverse of `encode`)."""
    if kind == REAL32:
        return float(value)
    if autopilot == "px4":
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return float(int(value))


class ParamServer:
    """Answers the PARAM messages for one autopilot personality from and into a BridgeParams."""

    def __init__(self, autopilot: str, params, on_stream_rate=None):
        """`on_stream_rate(stream_id, rate_hz)` applies an SR0_* parameter's rate."""
        self.autopilot, self.params = autopilot, params
        self.table = TABLES[autopilot]
        self.on_stream_rate = on_stream_rate
        self.stream_rates_hz: dict[int, int] = {}

    def _number(self, p: Param) -> float:
        if p.attr.startswith("stream:"):
            return float(self.stream_rates_hz.get(int(p.attr[7:]), 0))
        value = getattr(self.params, p.attr)
        if p.choices is not None:
            return float({v: k for k, v in p.choices.items()}[value])
        return float(value)

    def _find(self, name: str, index: int = -1) -> tuple[int, Param] | None:
        if 0 <= index < len(self.table):
            return index, self.table[index]
        for i, p in enumerate(self.table):
            if p.name == name:
                return i, p
        return None  # the firmware stays silent about a name it does not have

    def _send(self, mav, i: int, p: Param) -> None:
        value = encode(self.autopilot, p.kind, self._number(p))
        mav.param_value_send(p.name.encode(), value, p.kind, len(self.table), i)

    def handle(self, mav, msg) -> None:
        """Answer one PARAM_REQUEST_LIST, PARAM_REQUEST_READ or PARAM_SET."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for i, p in enumerate(self.table):
                self._send(mav, i, p)
            return
        found = self._find(_name(msg.param_id), getattr(msg, "param_index", -1))
        if found is None:
            return
        i, p = found
        if kind == "PARAM_SET":
            self._set(p, decode(self.autopilot, p.kind, msg.param_value))
        self._send(mav, i, p)  # the new value, or the old one where the firmware refused it

    def _set(self, p: Param, number: float) -> None:
        if not math.isfinite(number):
            return
        if p.attr.startswith("stream:"):
            stream_id, rate_hz = int(p.attr[7:]), max(0, int(number))
            self.stream_rates_hz[stream_id] = rate_hz
            if self.on_stream_rate is not None:
                self.on_stream_rate(stream_id, rate_hz)
            return
        if p.choices is not None:
            if int(number) in p.choices:
                setattr(self.params, p.attr, p.choices[int(number)])
            return
        if number >= 0:  # every modelled parameter is a height or a time
            setattr(self.params, p.attr, number)


def _name(param_id) -> str:
    raw = param_id.decode(errors="replace") if isinstance(param_id, bytes) else str(param_id)
    return raw.split("\0", 1)[0]
