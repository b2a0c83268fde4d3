"""MAVLink plumbing shared by the driver and the SITL bridge: connection strings, signing keys, pymavlink.

    from dronevla_cli.vehicle.mavlink_io import open_link, parse_connection, load_signing_key
    endpoint = parse_connection("udpin:0.0.0.0:14550")      # ConnectionStringError if malformed
    link = open_link(endpoint, source_system=255, source_component=190)
    key = load_signing_key(key_file=None)                    # or $DRONEVLA_MAVLINK_KEY, or None

Connection strings: `udp:HOST:PORT` / `udpin:HOST:PORT` (listen), `udpout:HOST:PORT` (send to),
`tcp:HOST:PORT` (connect), `tcpin:HOST:PORT` (listen), `serial:DEVICE[:BAUD]` (default 57600).
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2 (needed for signing) before pymavlink picks a dialect

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

SIGNING_KEY_ENV = "DRONEVLA_MAVLINK_KEY"
CONNECTION_HELP = (
    "use udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or "
    "serial:DEVICE[:BAUD], e.g. udpin:0.0.0.0:14550 or serial:/dev/ttyACM0:921600"
)
_HOST = re.compile(r"^[A-Za-z0-9.\-]+$")


class ConnectionStringError(ValueError):
    """A connection string that cannot be opened as written; the message says how to fix it."""


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string: `kind` (udpin, udpout, tcp, tcpin, serial), and where."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


def parse_connection(text: str) -> Endpoint:
    """Check and split a connection string; ConnectionStringError says what is wrong."""
    s = (text or "").strip()
    scheme, sep, rest = s.partition(":")
    if not sep or not rest:
        raise ConnectionStringError(f"connection string {text!r} has no scheme or address; {CONNECTION_HELP}")
    scheme = scheme.lower()
    if scheme == "serial":
        device, _, baud = rest.partition(":")
        if not device:
            raise ConnectionStringError(
                f"connection string {text!r} names no serial device; {CONNECTION_HELP}"
            )
        if baud and not baud.isdigit():
            raise ConnectionStringError(f"connection string {text!r}: baud rate {baud!r} is not a number")
        return Endpoint("serial", device=device, baud=int(baud) if baud else 57600)
    if scheme not in ("udp", "udpin", "udpout", "tcp", "tcpin"):
        raise ConnectionStringError(
            f"connection string {text!r}: unknown scheme {scheme!r}; {CONNECTION_HELP}"
        )
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not _HOST.match(host):
        raise ConnectionStringError(
            f"connection string {text!r} needs HOST:PORT after {scheme}:; {CONNECTION_HELP}"
        )
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConnectionStringError(f"connection string {text!r}: port {port!r} is not a number in 0-65535")
    return Endpoint("udpin" if scheme == "udp" else scheme, host=host, port=int(port))


def open_link(endpoint: Endpoint | str, source_system: int, source_component: int):
    """Open a pymavlink connection (a `mavfile`); ConnectionStringError when the OS refuses it."""
    ep = parse_connection(endpoint) if isinstance(endpoint, str) else endpoint
    try:
        if ep.kind == "serial":
            return mavutil.mavlink_connection(
                ep.device,
                baud=ep.baud,
                source_system=source_system,
                source_component=source_component,
                autoreconnect=False,
            )
        return mavutil.mavlink_connection(
            f"{ep.kind}:{ep.host}:{ep.port}",
            source_system=source_system,
            source_component=source_component,
            retries=0,
        )
    except (OSError, ValueError) as exc:
        raise ConnectionStringError(f"cannot open {ep}: {exc}") from None


def bound_port(link) -> int:
    """The local UDP/TCP port a link's socket is bound to (after binding port 0, the one the OS chose)."""
    sock = getattr(link, "port", None)
    return int(sock.getsockname()[1])


def signing_key_from_text(text: str) -> bytes:
    """A 32-byte MAVLink 2 signing key: 64 hex digits as they are, anything else as a passphrase
    hashed with SHA-256 (MAVProxy's `signing setup PASSPHRASE` makes the same key)."""
    t = text.strip()
    if re.fullmatch(r"[0-9a-fA-F]{64}", t):
        return bytes.fromhex(t)
    if not t:
        raise ValueError("the signing key is empty")
    return hashlib.sha256(t.encode()).digest()


def load_signing_key(key_file: Path | str | None = None, env: dict | None = None) -> bytes | None:
    """The signing key from `key_file`, else from $DRONEVLA_MAVLINK_KEY, else None (no signing)."""
    if key_file is not None:
        path = Path(key_file)
        try:
            return signing_key_from_text(path.read_text())
        except OSError as exc:
            raise ValueError(f"cannot read the signing key file {path}: {exc.strerror}") from None
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
    text = (os.environ if env is None else env).get(SIGNING_KEY_ENV)
    if text:
        return signing_key_from_text(text)
    return None


class _RejectUnsigned:
    """pymavlink's allow-unsigned hook: accept nothing unsigned (counts land in `signing.reject_count`)."""

    def __call__(self, mav, msg_id: int) -> bool:  # noqa: ARG002
        return False


def enable_signing(link, key: bytes, link_id: int = 0) -> None:
    """Sign everything `link` sends and drop anything it receives without a valid signature."""
    link.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=_RejectUnsigned(), link_id=link_id)


def _ardupilot_table(mav_type: int | None) -> dict[int, str]:
    """ArduPilot's mode numbers differ by vehicle (Copter GUIDED 4, Plane GUIDED 15, Rover GUIDED 15):
    pymavlink's table for the HEARTBEAT's MAV_TYPE; a multicopter's where the type is unknown."""
    table = mavutil.mode_mapping_bynumber(mav_type) if mav_type is not None else None
    return table or mavutil.mode_mapping_acm


def mode_name(autopilot: int, base_mode: int, custom_mode: int, mav_type: int | None = None) -> str:
    """The flight mode's name as pymavlink spells it (PX4: OFFBOARD, LOITER, LAND; ArduCopter: GUIDED...)."""
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return mavutil.interpret_px4_mode(base_mode, custom_mode)
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return _ardupilot_table(mav_type).get(custom_mode, f"MODE({custom_mode})")
    return f"MODE({custom_mode})"


def px4_mode(name: str) -> tuple[int, int, int]:
    """(base_mode flags, main mode, sub mode) of a PX4 mode name, from pymavlink's table."""
    return mavutil.px4_map[name]


def ardupilot_mode(name: str, mav_type: int | None = None) -> int:
    """ArduPilot's custom_mode number of a mode name for the vehicle type (Copter GUIDED 4, RTL 6, LAND 9)."""
    for number, n in _ardupilot_table(mav_type).items():
        if n == name:
            return number
    raise KeyError(name)


def px4_custom_mode(name: str) -> int:
    """The HEARTBEAT custom_mode of a PX4 mode: main mode in bits 16-23, sub mode in bits 24-31."""
    _, main, sub = px4_mode(name)
    return (main << 16) | (sub << 24)


def result_name(result: int) -> str:
    """MAV_RESULT_ACCEPTED -> 'accepted', for messages and VehicleError.result."""
    enum = mavlink.enums["MAV_RESULT"]
    name = enum[result].name if result in enum else f"RESULT_{result}"
    return name.removeprefix("MAV_RESULT_").lower()
