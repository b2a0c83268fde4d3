"""The pre-flight report of `dronevla vehicle check`: what the vehicle says about itself, and what fails.

report = run_check("udpin:0.0.0.0:14550", listen_s=3.0)
report.passed, report.items          # [CheckItem(name, value, ok, why), ...]

It only reads: the autopilot's link-loss failsafe (FS_GCS_ENABLE / NAV_DLL_ACT, vehicle.mavlink_failsafe)
fails while it is off; `dronevla run --backend mavlink` then sets it from the mission before arming.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from dronevla_cli.vehicle.base import VehicleError

RATE_MESSAGES = (
    "HEARTBEAT",
    "LOCAL_POSITION_NED",
    "ATTITUDE_QUATERNION",
    "EXTENDED_SYS_STATE",
    "SYS_STATUS",
    "BATTERY_STATUS",
)
LINK_FAILSAFE = "link-loss failsafe"  # the item that judges the autopilot's own failsafe


@dataclass
class CheckItem:
    """One line of the report; `ok` None is information, not a check."""

    name: str
    value: str
    ok: bool | None = None
    why: str = ""


@dataclass
class CheckReport:
    connect: str
    items: list[CheckItem] = field(default_factory=list)
    rates_hz: dict[str, float] = field(default_factory=dict)
    statustext: list[str] = field(default_factory=list)
    link_failsafe: Any = field(default=None, repr=False)  # the LinkFailsafeReading judged

    @property
    def passed(self) -> bool:
        return all(i.ok is not False for i in self.items)

    def add(self, name: str, value: str, ok: bool | None = None, why: str = "") -> None:
        """One line; `why` (what failed) is kept only when the check fails."""
        self.items.append(CheckItem(name, value, ok, why if ok is False else ""))

    def as_dict(self) -> dict:
        return {
            "connect": self.connect,
            "passed": self.passed,
            "items": [asdict(i) for i in self.items],
            "rates_hz": self.rates_hz,
            "statustext": self.statustext,
        }

    def print(self, console) -> None:
        from rich.markup import escape
        from rich.table import Table

        t = Table(title=f"pre-flight check: {self.connect}", header_style="bold")
        for col in ("check", "value", "result"):
            t.add_column(col)
        for i in self.items:
            mark = "" if i.ok is None else ("[green]pass[/]" if i.ok else f"[red]FAIL[/] {escape(i.why)}")
            t.add_row(i.name, escape(i.value), mark)
        console.print(t)
        for line in self.statustext[-5:]:
            console.print(f"  STATUSTEXT: {escape(line)}", highlight=False)
        console.print(
            "[bold green]all checks passed[/]" if self.passed else "[bold red]some checks failed[/]"
        )


def _firmware(msg) -> str:
    if msg is None:
        return "unknown (no AUTOPILOT_VERSION)"
    v = msg.flight_sw_version
    kinds = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "release"}
    custom = bytes(msg.flight_custom_version).rstrip(b"\0").decode(errors="replace")
    text = f"{v >> 24}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF} {kinds.get(v & 0xFF, 'custom')}"
    return text + (f" ({custom})" if custom else "")


def run_check(
    connect: str,
    *,
    autopilot: str = "auto",
    heartbeat_timeout_s: float = 10.0,
    listen_s: float = 3.0,
    min_battery: float = 0.3,
    min_rate_hz: float = 10.0,
    signing_key: bytes | None = None,
    require_signing: bool = False,
    position_source: str = "gps",
) -> CheckReport:
    """Connect (without waiting for a position), listen `listen_s`, and judge what came in."""
    from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

    report = CheckReport(connect)
    vehicle = MavlinkVehicle(
        connect, autopilot=autopilot, heartbeat_timeout_s=heartbeat_timeout_s, signing_key=signing_key
    )
    try:
        try:
            vehicle.connect(wait_for_position=False)
        except VehicleError as exc:
            report.add("heartbeat", "none", False, exc.detail or str(exc))
            return report
        return check_vehicle(vehicle, report, listen_s=listen_s, min_battery=min_battery,
                             min_rate_hz=min_rate_hz, require_signing=require_signing,
                             position_source=position_source)  # fmt: skip
    finally:
        vehicle.close()


def _judge_signing(vehicle, st, signing_key, report: CheckReport, require_signing: bool) -> None:
    """MAVLink 2 signing: a vehicle that signs needs our key; with a key, its messages must verify.
    `st`: the vehicle's state as check_vehicle read it."""
    if signing_key is None and st.signed_unverified > 0:
        report.add(
            "signing",
            f"the vehicle signs ({st.signed_unverified} signed messages in); no key here",
            False,
            "it ignores unsigned commands: give its key (--signing-key-file)",
        )
    elif signing_key is None:
        report.add("signing", "off (no key)", not require_signing, "--require-signing and no key")
    else:
        signed = vehicle.link_signed
        rejected = int(vehicle.link.mav.signing.reject_count)
        report.add(
            "signing",
            f"on: {st.signed_rx} signed messages in, {rejected} unsigned rejected",
            signed,
            "the vehicle's messages are not signed with this key",
        )


def _judge_link_failsafe(vehicle, report: CheckReport) -> None:
    """The autopilot's own link-loss failsafe, read (never written): off, Hold, or not answered fails."""
    from dronevla_cli.vehicle.mavlink_failsafe import read_link_failsafe

    reading = read_link_failsafe(vehicle)
    report.link_failsafe = reading
    report.add(LINK_FAILSAFE, *reading.verdict())
    offboard = reading.offboard_loss()  # PX4: what it does first when our setpoints stop
    if offboard is not None:
        report.add("offboard-loss action", offboard)


def check_vehicle(
    vehicle,
    report: CheckReport,
    *,
    listen_s: float = 3.0,
    min_battery: float = 0.3,
    min_rate_hz: float = 10.0,
    require_signing: bool = False,
    position_source: str = "gps",
) -> CheckReport:
    """Judge a connected MavlinkVehicle into `report` after listening `listen_s`; the link stays open
    (`dronevla run --backend mavlink` flies on it when every check passes)."""
    from dronevla_cli.vehicle.mavlink_io import mavlink

    signing_key = vehicle.signing_key
    st = vehicle.state
    report.add("heartbeat", f"system {st.system} component {st.component}", True)
    counts0 = dict(vehicle.rx_counts)
    t0 = vehicle.clock.now()
    vehicle.pause(listen_s)
    span = max(vehicle.clock.now() - t0, 1e-6)
    rates = {k: (vehicle.rx_counts.get(k, 0) - counts0.get(k, 0)) / span for k in RATE_MESSAGES}
    report.rates_hz = {k: round(v, 1) for k, v in rates.items()}
    report.add("autopilot", st.autopilot or "?", True)
    report.add("firmware", _firmware(st.version))
    report.add("mode", st.mode)
    report.add("armed", "yes" if st.armed else "no", not st.armed, "the vehicle is already armed")
    ahrs_ok = bool(st.sensors_health & mavlink.MAV_SYS_STATUS_AHRS)
    pos_rate = rates["LOCAL_POSITION_NED"]
    est_ok = ahrs_ok and pos_rate > 0
    report.add(
        "estimator",
        f"AHRS {'healthy' if ahrs_ok else 'not healthy'}, local position "
        f"{'valid' if pos_rate > 0 else 'missing'}",
        est_ok,
        "no position estimate yet" if pos_rate <= 0 else "AHRS unhealthy",
    )
    if st.battery_frac is None:
        report.add("battery", "unknown", False, "no SYS_STATUS / BATTERY_STATUS")
    else:
        volts = f", {st.voltage_v:.2f} V" if st.voltage_v is not None else ""
        report.add(
            "battery",
            f"{st.battery_frac:.0%}{volts}",
            st.battery_frac >= min_battery,
            f"below {min_battery:.0%}",
        )
    report.add("rate HEARTBEAT", f"{rates['HEARTBEAT']:.1f} Hz", rates["HEARTBEAT"] >= 0.5, "below 0.5 Hz")
    for name in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"):
        report.add(
            f"rate {name}",
            f"{rates[name]:.1f} Hz",
            rates[name] >= min_rate_hz,
            f"below {min_rate_hz:g} Hz",
        )
    for name in ("EXTENDED_SYS_STATE", "SYS_STATUS", "BATTERY_STATUS"):
        report.add(f"rate {name}", f"{rates[name]:.1f} Hz")
    _judge_signing(vehicle, st, signing_key, report, require_signing)
    if position_source == "mocap":  # the external-navigation parameters, read (never written)
        from dronevla_cli.mocap.param_check import check_extnav

        for name, value, ok, why in check_extnav(vehicle):
            report.add(f"param {name}", value, ok, why)
    _judge_link_failsafe(vehicle, report)
    report.statustext = [text for _, _, text in vehicle.statustext]
    return report
