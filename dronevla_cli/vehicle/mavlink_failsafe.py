"""The autopilot's own link-loss failsafe: read, judged, set from the mission's `safety.failsafe` and
confirmed by its PARAM_VALUE echo, before anything arms (ArduCopter's GCS failsafe, PX4's data-link loss).

    reading = read_link_failsafe(vehicle)              # PARAM_REQUEST_READ only: what `vehicle check` judges
    value, ok, why = reading.verdict()
    used, was_set = ensure_link_failsafe(vehicle, mission.safety, reading)   # kept or set; FailsafeError

Stock firmware ships it off: ArduCopter FS_GCS_ENABLE 0 (ArduCopter/Parameters.cpp: "0:Disabled/NoAction"),
PX4 NAV_DLL_ACT 0 (commander params: "0 Disabled"). With it off, a copter whose link to us drops (or whose
companion program dies) holds in GUIDED / Hold, armed, until its battery runs out. The rules:
- Off (the stock 0): the program sets it from the mission (land or return) and the timeout after our own
  link guard, and waits for each echo (3 PARAM_SETs, 1 s each); not confirmed: refused (exit 3).
- Set by the vehicle's owner to a failsafe action: kept as it is, and said so (as the ArduPilot backend
  uses a user's own value); never overwritten.
- Set to something that is no failsafe (PX4 1 Hold, ArduCopter 2, an unknown number), or PX4 told to ignore
  the link loss in Offboard (COM_DLL_EXCEPT bit 2): refused; the owner's choice is not ours to change.
- Not answered at all: refused. We never fly without a failsafe we have seen.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dronevla_cli.sim.autopilot_params import INT8, INT32, REAL32, decode, encode

# ArduCopter/Parameters.cpp, FS_GCS_ENABLE: "0:Disabled/NoAction,1:RTL,2:RTL or Continue with Mission in Auto
# Mode (Removed in 4.0+-see FS_OPTIONS),3:SmartRTL or RTL,4:SmartRTL or Land,5:Land,6:Auto DO_LAND_START/
# DO_RETURN_PATH_START or RTL,7:Brake or Land"; an AP_Int8, stock 0 (FS_GCS_DISABLED).
FS_GCS_ACTIONS = {1: "RTL", 3: "SmartRTL or RTL", 4: "SmartRTL or Land", 5: "Land",
                  6: "DO_LAND_START or RTL", 7: "Brake or Land"}  # fmt: skip
FS_GCS_FOR_FAILSAFE = {"land": 5, "return": 1}  # the mission's safety.failsafe -> FS_GCS_ENABLE
# ParametersG2 FS_GCS_TIMEOUT: an AP_Float, "@Range: 2 120", stock 5 s. Firmware older than it had a fixed
# 5 s ("lost for at least 5 seconds"): a vehicle that does not know the name is judged on that.
FS_GCS_TIMEOUT_RANGE_S = (2.0, 120.0)
# PX4 commander params, NAV_DLL_ACT (INT32, stock 0): "0 Disabled, 1 Hold mode, 2 Return mode, 3 Land mode,
# 5 Terminate, 6 Disarm" (6 was "Lockdown" before 1.14; 4 was the Outback Challenge rules, long removed).
# Hold keeps the vehicle in the air, armed, for as long as the link is gone: no failsafe for us.
NAV_DLL_ACTIONS = {2: "Return mode", 3: "Land mode", 5: "Terminate", 6: "Disarm"}
NAV_DLL_FOR_FAILSAFE = {"land": 3, "return": 2}
# COM_DL_LOSS_T: INT32 seconds, "@min 5 @max 300", stock 10 s.
COM_DL_LOSS_T_RANGE_S = (5.0, 300.0)
# COM_DLL_EXCEPT (PX4 1.14+): modes where the GCS link loss is ignored; "@bit 2 Offboard", the mode we fly.
COM_DLL_EXCEPT_OFFBOARD = 1 << 2
# COM_OBL_RC_ACT (INT32, stock 0) after COM_OF_LOSS_T (FLOAT, stock 1 s): what PX4 does first when our
# setpoints stop. Read and reported, never set: the data-link-loss action above follows it once our heartbeat
# is gone too (the driver sends both only while the mission loop is alive).
COM_OBL_RC_ACTIONS = {0: "Position mode", 1: "Altitude mode", 2: "Stabilized", 3: "Return mode",
                      4: "Land mode", 5: "Hold mode", 6: "Terminate", 7: "Disarm"}  # fmt: skip

# The firmware's failsafe comes after our own link guard (safety.link_timeout_s, 3 s by default), never
# before it: a dropout our guard rides out must not hand the flight to the autopilot.
FS_GCS_AFTER_OURS_S = 2.0
PARAM_ECHO_TIMEOUT_S = 1.0  # per PARAM_SET, on the driver's clock
PARAM_SET_TRIES = 3
PARAM_READ_TIMEOUT_S = 3.0  # for the parameters judged
PARAM_OPTIONAL_S = 0.5  # then for those an older firmware (or our fake) may not have


@dataclass(frozen=True)
class _Rules:
    """One firmware's link-loss parameters: names, MAV_PARAM_TYPE_*, actions, ranges."""

    label: str  # how the progress line names the failsafe
    action_name: str
    action_kind: int
    timeout_name: str
    timeout_kind: int
    actions: dict[int, str]
    for_failsafe: dict[str, int]
    timeout_range_s: tuple[float, float]
    optional: tuple[str, ...]  # read if the firmware has them


RULES = {
    "ardupilot": _Rules("ArduPilot GCS failsafe", "FS_GCS_ENABLE", INT8, "FS_GCS_TIMEOUT", REAL32,
                        FS_GCS_ACTIONS, FS_GCS_FOR_FAILSAFE, FS_GCS_TIMEOUT_RANGE_S, ("FS_GCS_TIMEOUT",)),
    "px4": _Rules("PX4 data-link-loss failsafe", "NAV_DLL_ACT", INT32, "COM_DL_LOSS_T", INT32,
                  NAV_DLL_ACTIONS, NAV_DLL_FOR_FAILSAFE, COM_DL_LOSS_T_RANGE_S,
                  ("COM_DLL_EXCEPT", "COM_OBL_RC_ACT", "COM_OF_LOSS_T")),
}  # fmt: skip
PARAM_KINDS = {"COM_DLL_EXCEPT": INT32, "COM_OBL_RC_ACT": INT32, "COM_OF_LOSS_T": REAL32,
               **{r.action_name: r.action_kind for r in RULES.values()},
               **{r.timeout_name: r.timeout_kind for r in RULES.values()}}  # fmt: skip
AP_FIXED_TIMEOUT_S = 5.0


class FailsafeError(RuntimeError):
    """No link-loss failsafe could be confirmed: `exit_code` 2 for a value the user asked for that is no
    failsafe, 3 for a vehicle that does not have, take or confirm one."""

    def __init__(self, message: str, exit_code: int = 3) -> None:
        super().__init__(message)
        self.exit_code = exit_code


@dataclass(frozen=True)
class GcsFailsafe:
    """The autopilot's link-loss failsafe: `enable` the action's number (ArduCopter FS_GCS_ENABLE, PX4
    NAV_DLL_ACT), after `timeout_s` (FS_GCS_TIMEOUT / COM_DL_LOSS_T) without our heartbeat; and whence."""

    enable: int
    timeout_s: float
    source: str  # "the mission's failsafe: land", the backend params, or the vehicle's own parameters
    autopilot: str = "ardupilot"

    @property
    def rules(self) -> _Rules:
        return RULES[self.autopilot]

    def params(self) -> dict[str, tuple[float, int]]:
        """name -> (value, MAV_PARAM_TYPE_*), as the firmware declares them."""
        r = self.rules
        return {
            r.action_name: (float(self.enable), r.action_kind),
            r.timeout_name: (self.timeout_s, r.timeout_kind),
        }

    def describe(self) -> str:
        r = self.rules
        return (f"{r.action_name} {self.enable} ({r.actions[self.enable]}), "
                f"{r.timeout_name} {self.timeout_s:g} s, from {self.source}")  # fmt: skip

    def event(self) -> dict[str, Any]:
        """The `autopilot_params` event's fields."""
        r = self.rules
        return {r.action_name: self.enable, r.timeout_name: self.timeout_s, "action": r.actions[self.enable],
                "source": self.source}  # fmt: skip


def gcs_failsafe_for(
    safety: Any, params: dict[str, float] | None = None, autopilot: str = "ardupilot"
) -> GcsFailsafe:
    """The link-loss failsafe for a mission (`safety`: its SafetySpec): its `failsafe` (ArduCopter land -> 5,
    return -> 1; PX4 land -> 3, return -> 2) after its link timeout, unless the user's `params` name the two
    parameters themselves (then theirs, said so). FailsafeError (exit 2) for a user's value that is no
    failsafe (0) or out of the firmware's range."""
    r = RULES[autopilot]
    params = params or {}
    low_s, high_s = r.timeout_range_s
    timeout_s = float(min(high_s, max(5.0, math.ceil(safety.link_timeout_s + FS_GCS_AFTER_OURS_S))))
    enable = r.for_failsafe[safety.failsafe]
    source = f"the mission's failsafe: {safety.failsafe}"
    users = f"the backend params, in place of the mission's ({safety.failsafe}: {enable}, {timeout_s:g} s)"
    if r.action_name in params:
        asked = params[r.action_name]
        if not math.isfinite(asked) or asked != int(asked) or int(asked) not in r.actions:
            raise FailsafeError(
                f"{r.action_name} {asked:g} in the firmware params is no GCS failsafe: with the link to us "
                f"lost the copter would fly on unattended; leave it out (the mission's failsafe sets "
                f"{enable}) or use one of {', '.join(f'{k} {v}' for k, v in r.actions.items())}",
                exit_code=2,
            )
        enable, source = int(asked), users
    if r.timeout_name in params:
        asked_s = float(params[r.timeout_name])
        if not low_s <= asked_s <= high_s:
            raise FailsafeError(
                f"{r.timeout_name} {asked_s:g} s in the firmware params: "
                f"{'ArduCopter' if autopilot == 'ardupilot' else 'PX4'} takes {low_s:g}-{high_s:g} s",
                exit_code=2,
            )
        timeout_s, source = asked_s, users
    return GcsFailsafe(enable, timeout_s, source, autopilot)


def set_params_confirmed(
    vehicle: Any,
    wanted: dict[str, tuple[float, int]],
    echo_timeout_s: float = PARAM_ECHO_TIMEOUT_S,
    tries: int = PARAM_SET_TRIES,
    why: str = "",
) -> None:
    """PARAM_SET each `name -> (value, MAV_PARAM_TYPE_*)` on a connected MavlinkVehicle and wait for the
    firmware's PARAM_VALUE echo with that value (`tries` times, `echo_timeout_s` each; integers packed as
    the vehicle's firmware packs them); FailsafeError (exit 3) naming the parameter, what came back and
    `why` it matters, where one is not confirmed."""
    autopilot = vehicle.state.autopilot or "ardupilot"
    st = vehicle.state
    for name, (value, kind) in wanted.items():
        seen = None
        for _ in range(tries):
            with vehicle._lock:  # the driver's I/O thread (a real-time link) sends on the same socket
                vehicle.params.pop(name, None)
                vehicle.link.mav.param_set_send(st.system, st.component, name.encode(),
                                                encode(autopilot, kind, value), kind)  # fmt: skip
            vehicle._wait(lambda n=name: n in vehicle.params, echo_timeout_s)
            raw = vehicle.params.get(name)
            seen = decode(autopilot, kind, raw) if raw is not None else seen
            if raw is not None and seen is not None and abs(seen - value) < 1e-3:
                break
        else:
            said = "no PARAM_VALUE came back" if seen is None else f"it reports {seen:g}"
            raise FailsafeError(
                f"the autopilot did not confirm {name} {value:g}: {said} after {tries} PARAM_SETs "
                f"({echo_timeout_s:g} s each); not arming{why}"
            )


def set_gcs_failsafe(
    vehicle: Any, failsafe: GcsFailsafe, progress: Callable[[str], None] | None = None,
    only: tuple[str, ...] | None = None,
) -> None:  # fmt: skip
    """Set the link-loss failsafe on a connected, disarmed `vehicle` and confirm it; exit 3 if not.
    `only`: the parameter names to set (a firmware without FS_GCS_TIMEOUT gets FS_GCS_ENABLE alone)."""
    why = (f": without its GCS failsafe ({failsafe.describe()}) a copter that loses the link to us would "
           "fly on unattended")  # fmt: skip
    wanted = {k: v for k, v in failsafe.params().items() if only is None or k in only}
    set_params_confirmed(vehicle, wanted, why=why)
    if progress is not None:
        progress(f"{failsafe.rules.label} set and confirmed: {failsafe.describe()}")


# --- reading and judging what a vehicle has (`dronevla vehicle check`, `--backend mavlink`) ----------------


@dataclass(frozen=True)
class LinkFailsafeReading:
    """What the vehicle reports about its link-loss failsafe (PARAM_REQUEST_READ; nothing written):
    each parameter's number, None where it did not answer."""

    autopilot: str
    values: dict[str, float | None]

    @property
    def rules(self) -> _Rules:
        return RULES[self.autopilot]

    @property
    def action(self) -> int | None:
        v = self.values.get(self.rules.action_name)
        return None if v is None or not math.isfinite(v) else int(v)

    @property
    def disabled(self) -> bool:
        """Off, as the firmware ships: ours to set from the mission."""
        return self.action == 0

    @property
    def timeout_s(self) -> float | None:
        v = self.values.get(self.rules.timeout_name)
        if v is None and self.autopilot == "ardupilot" and self.action is not None:
            return AP_FIXED_TIMEOUT_S  # a firmware from before FS_GCS_TIMEOUT
        return v

    def offboard_excepted(self) -> bool:
        v = self.values.get("COM_DLL_EXCEPT")
        return v is not None and int(v) & COM_DLL_EXCEPT_OFFBOARD != 0

    def verdict(self) -> tuple[str, bool, str]:
        """(what the vehicle has, whether it is a failsafe we fly with, what to do if not)."""
        r, action = self.rules, self.action
        if action is None:
            return ("not answered", False, f"the vehicle did not report {r.action_name}: its link-loss "
                    "failsafe cannot be confirmed")  # fmt: skip
        timeout = f" after {r.timeout_name} {self.timeout_s:g} s" if self.timeout_s is not None else ""
        if action in r.actions:
            if self.offboard_excepted():
                return (f"{r.action_name} {action} ({r.actions[action]}), but COM_DLL_EXCEPT "
                        f"{int(self.values['COM_DLL_EXCEPT'] or 0)} ignores the link loss in Offboard", False,
                        "clear COM_DLL_EXCEPT bit 2 (Offboard): we fly in Offboard")  # fmt: skip
            return f"{r.action_name} {action} ({r.actions[action]}){timeout}", True, ""
        choices = ", ".join(f"{k} {v}" for k, v in r.actions.items())
        if action == 0:
            return (f"{r.action_name} 0 (disabled)", False, "the copter would fly on, armed, if the link "
                    f"to us is lost: `dronevla run` sets it from the mission's failsafe, or set one of "
                    f"{choices}")  # fmt: skip
        named = "Hold mode: it would hover, armed, for as long as the link is gone" if (
            self.autopilot == "px4" and action == 1) else "no failsafe action dronevla knows"  # fmt: skip
        return f"{r.action_name} {action}", False, f"{named}; set one of {choices}"

    def offboard_loss(self) -> str | None:
        """PX4: what it does first when our setpoints stop (COM_OBL_RC_ACT after COM_OF_LOSS_T), if told."""
        act, after = self.values.get("COM_OBL_RC_ACT"), self.values.get("COM_OF_LOSS_T")
        if self.autopilot != "px4" or act is None:
            return None
        name = COM_OBL_RC_ACTIONS.get(int(act), "unknown")
        return f"COM_OBL_RC_ACT {int(act)} ({name})" + (
            f" after COM_OF_LOSS_T {after:g} s" if after is not None else ""
        )

    def in_use(self, safety: Any | None = None) -> GcsFailsafe:
        """The vehicle's own failsafe (a passing verdict), as it will be used."""
        r = self.rules
        source = "the vehicle's own parameters"
        if safety is not None:
            mission = gcs_failsafe_for(safety, autopilot=self.autopilot)
            source += (
                f", in place of the mission's ({safety.failsafe}: {mission.enable}, {mission.timeout_s:g} s)"
            )
        timeout_s = self.timeout_s if self.timeout_s is not None else float("nan")
        assert self.action in r.actions, "in_use() is for a vehicle whose verdict passed"
        return GcsFailsafe(int(self.action), float(timeout_s), source, self.autopilot)


def read_params(vehicle: Any, names: list[str], timeout_s: float, optional: tuple[str, ...] = (),
                optional_s: float = PARAM_OPTIONAL_S,
                kinds: dict[str, int] | None = None) -> dict[str, float | None]:  # fmt: skip
    """PARAM_REQUEST_READ for `names` and `optional` (nothing is ever set); each decoded as the vehicle's
    firmware packs it (`kinds`: name -> INT8 / INT32 / REAL32, default the failsafe's, else REAL32); None
    where none came back (`optional` ones get `optional_s` more after the others)."""
    kinds = PARAM_KINDS if kinds is None else kinds
    autopilot = vehicle.state.autopilot or "ardupilot"
    st = vehicle.state
    every = [*names, *optional]
    with vehicle._lock:
        for name in every:
            vehicle.params.pop(name, None)
            vehicle.link.mav.param_request_read_send(st.system, st.component, name.encode(), -1)
    if vehicle._wait(lambda: all(n in vehicle.params for n in names), timeout_s) and optional:
        vehicle._wait(lambda: all(n in vehicle.params for n in optional), optional_s)
    raw = {n: vehicle.params.get(n) for n in every}
    return {
        n: None if v is None else decode(autopilot, kinds.get(n, REAL32), v) for n, v in raw.items()
    }


def read_link_failsafe(vehicle: Any, timeout_s: float = PARAM_READ_TIMEOUT_S) -> LinkFailsafeReading:
    """The connected vehicle's link-loss failsafe parameters, read (never written)."""
    autopilot = vehicle.state.autopilot or "ardupilot"
    r = RULES[autopilot]
    names = [r.action_name] + ([] if r.timeout_name in r.optional else [r.timeout_name])
    return LinkFailsafeReading(autopilot, read_params(vehicle, names, timeout_s, r.optional))


def ensure_link_failsafe(
    vehicle: Any,
    safety: Any,
    reading: LinkFailsafeReading | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[GcsFailsafe, bool]:
    """Before arming: the vehicle's own failsafe where it has one, else the mission's set and confirmed;
    (the failsafe in use, whether we set it). FailsafeError (exit 3) where none can be confirmed."""
    reading = reading if reading is not None else read_link_failsafe(vehicle)
    value, ok, why = reading.verdict()
    if ok:
        return reading.in_use(safety), False
    if not reading.disabled or reading.offboard_excepted():
        raise FailsafeError(f"the autopilot's link-loss failsafe is {value}: {why}; not arming")
    if vehicle.state.armed:
        raise FailsafeError(
            "the vehicle is already armed: its parameters are not changed in flight; not arming"
        )
    wanted = gcs_failsafe_for(safety, autopilot=reading.autopilot)
    have = tuple(n for n, v in reading.values.items() if v is not None)
    if reading.rules.timeout_name not in have:  # an ArduCopter from before FS_GCS_TIMEOUT: a fixed 5 s
        wanted = GcsFailsafe(wanted.enable, AP_FIXED_TIMEOUT_S,
                             f"{wanted.source} (the firmware's fixed timeout)", wanted.autopilot)  # fmt: skip
    set_gcs_failsafe(vehicle, wanted, progress, only=have)
    return wanted, True
