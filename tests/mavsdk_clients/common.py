"""What every MAVSDK client script shares: connect, wait for health, print one JSON result line.

Run with the MAVSDK venv's python (tests/mavsdk/conftest.py makes it), never imported by pytest.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time

from mavsdk import System


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, required=True, help="UDP port `sim serve` sends to")
    parser.add_argument("--grpc-port", type=int, required=True, help="mavsdk_server's gRPC port")
    parser.add_argument("--timeout-s", type=float, default=40.0)
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    return parser.parse_args()


async def connect(args) -> System:
    """Connect to the vehicle on udpin://0.0.0.0:PORT and wait until MAVSDK says it is ready to arm."""
    drone = System(port=args.grpc_port)
    await drone.connect(system_address=f"udpin://0.0.0.0:{args.port}")
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    if args.autopilot == "ardupilot":  # stock ArduPilot streams nothing unasked: ask, as a client must
        await ask_for_telemetry(drone)
    async for health in drone.telemetry.health():
        if health.is_global_position_ok and health.is_home_position_ok and health.is_armable:
            break
    return drone


async def ask_for_telemetry(drone: System, rate_hz: float = 10.0) -> None:
    """SET_MESSAGE_INTERVAL for what these scripts read (MAVSDK's set_rate_* calls), and SYS_STATUS (which
    no set_rate_* asks for; MAVSDK's health reads it) through the firmware's SR0_EXT_STAT parameter."""
    await drone.param.set_param_int("SR0_EXT_STAT", int(rate_hz))
    t = drone.telemetry
    rates = (t.set_rate_position, t.set_rate_position_velocity_ned, t.set_rate_landed_state,
             t.set_rate_in_air, t.set_rate_gps_info, t.set_rate_battery, t.set_rate_home)  # fmt: skip
    for set_rate in rates:
        await set_rate(rate_hz)


async def wait_landed_disarmed(drone: System) -> None:
    async for armed in drone.telemetry.armed():
        if not armed:
            break


def run(main) -> None:
    """Run `main(args, result)` under the timeout; print `result` as one JSON line; exit 0 if it finished."""
    args = parse_args()
    result: dict = {"done": False}
    t0 = time.monotonic()

    async def guarded():
        await asyncio.wait_for(main(args, result), args.timeout_s)
        result["done"] = True

    try:
        asyncio.run(guarded())
    except TimeoutError:
        result["error"] = f"timed out after {args.timeout_s} s at step {result.get('step')!r}"
    except Exception as exc:  # noqa: BLE001 - the test reads the reason from the JSON line
        result["error"] = f"{type(exc).__name__}: {exc}"
    result["wall_s"] = round(time.monotonic() - t0, 2)
    print(json.dumps(result), flush=True)
    sys.exit(0 if result["done"] else 1)
