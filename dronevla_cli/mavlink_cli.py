"""`dronevla sim serve` and `dronevla vehicle check`: the MAVLink side of the command line.

dronevla sim serve --autopilot px4 --seed 3 --mavlink udpout:127.0.0.1:14550
dronevla vehicle check --connect udpin:0.0.0.0:14550
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

sim_app = typer.Typer(
    rich_markup_mode="rich", no_args_is_help=True, help="The simulator as a MAVLink vehicle."
)
vehicle_app = typer.Typer(
    rich_markup_mode="rich", no_args_is_help=True, help="Talk to a vehicle over MAVLink."
)
err = Console(stderr=True, soft_wrap=True)
EXIT_USAGE, EXIT_FAILED = 2, 3


def _fail_usage(message: str) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(EXIT_USAGE)


def require_pymavlink() -> None:
    """A clear usage error when the MAVLink extra is not installed."""
    import importlib.util

    if importlib.util.find_spec("pymavlink") is None:
        _fail_usage("MAVLink needs pymavlink, which is not installed: pip install 'dronevla[mavlink]'")


def signing_key_or_exit(key_file: Path | None) -> bytes | None:
    """The signing key from the file or $DRONEVLA_MAVLINK_KEY; a clear usage error if unreadable."""
    require_pymavlink()
    from dronevla_cli.vehicle.mavlink_io import load_signing_key

    try:
        return load_signing_key(key_file)
    except ValueError as exc:
        _fail_usage(str(exc))
    return None


LINK_FAILSAFE_OFF_HELP = ("Boot with the link-loss failsafe off, as the firmware ships it (FS_GCS_ENABLE / "
                          "NAV_DLL_ACT 0), not the default mission's.")  # fmt: skip
KeyFile = Annotated[
    Path | None, typer.Option(help="MAVLink 2 signing key file (default: $DRONEVLA_MAVLINK_KEY).")
]


@sim_app.command("serve")
def serve(
    autopilot: Annotated[str, typer.Option(help="Which autopilot to imitate: px4 or ardupilot.")] = "px4",
    seed: Annotated[
        int, typer.Option(min=0, max=2**32 - 1, help="Fixes the world, as for `dronevla run`.")
    ] = 0,
    mavlink: Annotated[
        str,
        typer.Option(help="Where the vehicle talks: udpout:HOST:PORT (to a GCS), udpin:HOST:PORT, tcpin:..."),
    ] = "udpout:127.0.0.1:14550",
    mavlink_out: Annotated[
        str | None, typer.Option(help="Also copy the stream here (a GCS that watches).")
    ] = None,
    duration: Annotated[
        float | None, typer.Option(min=0, help="Stop after this many seconds (default: Ctrl-C).")
    ] = None,
    ekf_ready_s: Annotated[
        float, typer.Option(min=0, help="Seconds before the estimator has a position.")
    ] = 1.0,
    link_failsafe_off: Annotated[bool, typer.Option(help=LINK_FAILSAFE_OFF_HELP)] = False,
    signing_key_file: KeyFile = None,
    config: Annotated[
        Path | None, typer.Option(help="Platform config; default: config/default.yaml.")
    ] = None,
    world: Annotated[Path | None, typer.Option(help="World file; default: the config's world.")] = None,
) -> None:
    """Run the MuJoCo sim vehicle in real time behind a MAVLink endpoint that behaves like PX4 or
    ArduPilot (modes, arming rules, ACKs, rates, offboard-loss and GCS failsafes, signing)."""
    if autopilot not in ("px4", "ardupilot"):
        _fail_usage(f"--autopilot must be px4 or ardupilot, not {autopilot!r}")
    key = signing_key_or_exit(signing_key_file)  # also: is pymavlink there
    from dronevla_cli.config import ConfigError, default_mission_path, load_mission, load_platform, load_world
    from dronevla_cli.vehicle.mavlink_io import ConnectionStringError, parse_connection

    try:
        parse_connection(mavlink)
        if mavlink_out:
            parse_connection(mavlink_out)
        platform, platform_file = load_platform(config)
        world_spec = load_world(platform, platform_file, world)
        mission = load_mission(default_mission_path())
    except ConnectionStringError as exc:
        _fail_usage(str(exc))
        return
    except ConfigError as exc:
        _fail_usage("\n".join(exc.problems))
        return
    from dronevla_cli.backends.sim import sim_parts
    from dronevla_cli.backends.sitl import bridge_params_for
    from dronevla_cli.sim.mavlink_bridge import MavlinkBridge
    from dronevla_cli.vehicle.sim_vehicle import SimVehicle

    backend = sim_parts(platform, world_spec, mission, seed)  # the sim's parts: no mission flies here
    assert isinstance(backend.vehicle, SimVehicle)
    params = bridge_params_for(mission, autopilot)
    if link_failsafe_off:  # what `vehicle check` and `run --backend mavlink` meet on a stock vehicle
        params.nav_dll_act = params.fs_gcs_enable = "NONE"
    try:
        bridge = MavlinkBridge(backend.sim, backend.vehicle, autopilot, mavlink, params=params,
                               ekf_ready_s=ekf_ready_s, signing_key=key, mirror=mavlink_out)  # fmt: skip
    except ConnectionStringError as exc:
        backend.sim.close()
        _fail_usage(str(exc))
        return
    err.print(
        f"{autopilot} SITL (seed {seed}) on {mavlink}" + (" (signed)" if key else "") + "; Ctrl-C stops",
        highlight=False,
    )
    try:
        bridge.serve(
            duration_s=duration,
            on_event=lambda t, text: err.print(f"{t:8.2f}  {escape(text)}", highlight=False),
        )
    except KeyboardInterrupt:
        pass
    finally:
        bridge.close()
        backend.sim.close()


@vehicle_app.command("check")
def check(
    connect: Annotated[
        str, typer.Option(help="The vehicle's link, e.g. udpin:0.0.0.0:14550 or serial:/dev/ttyACM0:921600.")
    ],
    autopilot: Annotated[str, typer.Option(help="auto (from the heartbeat), px4 or ardupilot.")] = "auto",
    timeout: Annotated[float, typer.Option(min=0.1, help="Seconds to wait for the first heartbeat.")] = 10.0,
    listen: Annotated[float, typer.Option(min=0.5, help="Seconds to measure message rates over.")] = 3.0,
    min_battery: Annotated[
        float, typer.Option(min=0, max=1, help="Lowest battery charge that passes.")
    ] = 0.3,
    min_rate_hz: Annotated[
        float, typer.Option(min=0, help="Lowest position / attitude rate that passes.")
    ] = 10.0,
    signing_key_file: KeyFile = None,
    require_signing: Annotated[
        bool, typer.Option(help="Fail unless the vehicle's messages are signed.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    position_source: Annotated[
        str, typer.Option(help="gps, or mocap: also check the external-navigation parameters (read only).")
    ] = "gps",
) -> None:
    """A pre-flight report: autopilot, firmware, mode, armed, estimator, battery, message rates, signing,
    the autopilot's link-loss failsafe (read only: off fails; `dronevla run` sets it from the mission).

    Exit codes: [bold]0[/] every check passed; [bold]2[/] usage errors; [bold]3[/] a check failed or the
    vehicle did not answer.
    """
    if position_source not in ("gps", "mocap"):
        _fail_usage(f"--position-source {position_source!r}: use gps or mocap")
    key = signing_key_or_exit(signing_key_file)  # also: is pymavlink there
    from dronevla_cli.vehicle.check import run_check
    from dronevla_cli.vehicle.mavlink_io import ConnectionStringError

    try:
        report = run_check(
            connect,
            autopilot=autopilot,
            heartbeat_timeout_s=timeout,
            listen_s=listen,
            min_battery=min_battery,
            min_rate_hz=min_rate_hz,
            signing_key=key,
            require_signing=require_signing,
            position_source=position_source,
        )
    except (ConnectionStringError, ValueError) as exc:
        _fail_usage(str(exc))
        return
    if as_json:
        sys.stdout.write(json.dumps(report.as_dict()) + "\n")
    else:
        report.print(Console())
    if not report.passed:
        raise typer.Exit(EXIT_FAILED)


@vehicle_app.command("gripper")
def gripper(
    action: Annotated[str, typer.Argument(help="open or close.")],
    connect: Annotated[
        str | None, typer.Option(help="Through the autopilot: MAV_CMD_DO_GRIPPER on this link.")
    ] = None,
    dynamixel: Annotated[
        str | None,
        typer.Option(help="From this computer: a Dynamixel servo on this port, e.g. /dev/ttyUSB0."),
    ] = None,
    servo_id: Annotated[int, typer.Option(help="The Dynamixel servo's id.")] = 1,
    timeout: Annotated[float, typer.Option(min=0.1, help="Seconds to wait for the first heartbeat.")] = 10.0,
) -> None:
    """Open or close the gripper once, through the autopilot or a Dynamixel servo (a bench test)."""
    if action not in ("open", "close"):
        _fail_usage(f"the action is open or close, not {action!r}")
    if (connect is None) == (dynamixel is None):
        _fail_usage("give exactly one of --connect (through the autopilot) or --dynamixel (a servo port)")
    from dronevla_cli.types import GripperCommand
    from dronevla_cli.vehicle.base import VehicleError

    command = GripperCommand(action)
    try:
        if dynamixel is not None:
            from dronevla_cli.vehicle.dynamixel_gripper import DynamixelGripper

            servo = DynamixelGripper(dynamixel, servo_id=servo_id)
            try:
                servo.set_closed(command == GripperCommand.CLOSE)
            finally:
                servo.close()
        else:
            require_pymavlink()
            from dronevla_cli.vehicle.mavlink_io import ConnectionStringError
            from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

            assert connect is not None  # exactly one of the two, checked above
            try:
                vehicle = MavlinkVehicle(connect, heartbeat_timeout_s=timeout)
            except ConnectionStringError as exc:
                _fail_usage(str(exc))
                return
            try:
                vehicle.connect(wait_for_position=False)
                vehicle.gripper(command)
            finally:
                vehicle.close()
    except VehicleError as exc:
        err.print(f"[bold red]failed:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(EXIT_FAILED) from None
    typer.echo(f"gripper {action}: done")
