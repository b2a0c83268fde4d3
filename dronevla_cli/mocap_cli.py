"""`dronevla mocap forward`: a lab's motion capture into the autopilot's EKF (ODOMETRY over MAVLink).

    dronevla mocap forward --system vicon --host 192.168.10.1 --body drone --connect udpout:127.0.0.1:14550

Exit codes: 0 stopped (Ctrl-C or --duration-s); 2 usage (bad system, link or transform); 3 the mocap did
not answer or the body is not tracked.
"""

from __future__ import annotations

import math
import time
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

mocap_app = typer.Typer(
    rich_markup_mode="rich", no_args_is_help=True,
    help="Motion capture as the autopilot's position source (indoor flight).",
)  # fmt: skip
err = Console(stderr=True, soft_wrap=True)
EXIT_USAGE, EXIT_FAILED = 2, 3


def _fail(message: str, code: int) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(code)


def _room(yaw_deg: float, offset: str):
    from dronevla_cli.mocap.frames import RoomTransform

    try:
        t = tuple(float(x) for x in offset.split(","))
    except ValueError:
        t = ()
    if len(t) != 3 or not all(math.isfinite(x) for x in t) or not math.isfinite(yaw_deg):
        _fail(f"--room-offset wants X,Y,Z in metres and --room-yaw-deg a number (got {offset!r})", EXIT_USAGE)
    return RoomTransform(yaw_rad=math.radians(yaw_deg), t_world_room=t)


@mocap_app.command("forward")
def forward(
    system: Annotated[str, typer.Option(help="vicon, optitrack, qualisys, vrpn, motionanalysis, nokov.")],
    host: Annotated[str, typer.Option(help="The mocap server's address.")],
    body: Annotated[str, typer.Option(help="The drone's rigid-body name in the mocap software.")],
    connect: Annotated[str, typer.Option(help="The autopilot's MAVLink link, e.g. udpout:127.0.0.1:14550.")],
    rate_hz: Annotated[float, typer.Option(help="ODOMETRY rate sent to the autopilot.")] = 50.0,
    room_yaw_deg: Annotated[float, typer.Option(help="Yaw of the mocap room's frame in the world.")] = 0.0,
    room_offset: Annotated[str, typer.Option(help="The room origin in the world, X,Y,Z metres.")] = "0,0,0",
    duration_s: Annotated[float, typer.Option(help="Stop after this long (0: until Ctrl-C).")] = 0.0,
) -> None:
    """Read one body's pose and send it as MAVLink ODOMETRY (NED/FRD, covariance, reset counter)."""
    from dronevla_cli.mocap.forward import OdometryForwarder
    from dronevla_cli.mocap.motioncapture_source import SYSTEMS, MocapError, MotionCaptureReader
    from dronevla_cli.vehicle.mavlink_io import ConnectionStringError, open_link

    if system not in SYSTEMS:
        _fail(f"unknown mocap system {system!r}; one of: {', '.join(SYSTEMS)}", EXIT_USAGE)
    if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 500.0):
        _fail(f"--rate-hz must be in 1..500 (the EKF wants >= 4 Hz), got {rate_hz:g}", EXIT_USAGE)
    room = _room(room_yaw_deg, room_offset)
    try:
        link = open_link(connect, 255, 197)  # MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
    except (ConnectionStringError, ValueError) as exc:
        _fail(f"--connect: {exc}", EXIT_USAGE)
    fwd = OdometryForwarder(link.mav, room=room, rate_hz=rate_hz)
    t_end = time.monotonic() + duration_s if duration_s > 0 else math.inf
    try:
        with MotionCaptureReader(system, host, body) as reader:
            err.print(f"forwarding {body!r} from {system} at {host} to {connect} at {rate_hz:g} Hz")
            while time.monotonic() < t_end:
                try:
                    fwd.offer(*reader.next_pose(timeout_s=0.5))
                except MocapError as exc:
                    if "not tracked" not in str(exc) and "no frame" not in str(exc):
                        raise
                    err.print(f"[yellow]mocap:[/] {escape(str(exc))} (nothing sent: the EKF sees a stall)")
                fwd.service(time.time())
    except MocapError as exc:
        _fail(str(exc), EXIT_FAILED)
    except KeyboardInterrupt:
        pass
    finally:
        link.close()
    err.print(f"sent {fwd.stats.sent} ODOMETRY messages, {fwd.stats.resets} resets")
