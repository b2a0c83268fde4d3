"""MAVSDK take-off and land: arm, action.takeoff (MIS_TAKEOFF_ALT), hover, land, wait landed + disarmed."""

from __future__ import annotations

import asyncio

from common import connect, run
from mavsdk.telemetry import LandedState

TAKEOFF_ALT_M = 1.5


async def main(args, result: dict) -> None:
    result["step"] = "connect"
    drone = await connect(args)
    await drone.action.set_takeoff_altitude(TAKEOFF_ALT_M)
    battery = await anext(drone.telemetry.battery())  # BATTERY_STATUS
    result["battery_pct"], result["battery_v"] = (
        round(battery.remaining_percent, 1),
        round(battery.voltage_v, 2),
    )
    result["step"] = "arm"
    await drone.action.arm()
    result["step"] = "takeoff"
    await drone.action.takeoff()
    # Sample the climb and a settled second of hover: stopping at the first sample near the target
    # would record that sample, not the height the take-off reached.
    result["max_rel_alt_m"] = 0.0
    loop = asyncio.get_running_loop()
    deadline, near_since = loop.time() + 15.0, None
    async for pos in drone.telemetry.position():
        result["max_rel_alt_m"] = max(result["max_rel_alt_m"], round(pos.relative_altitude_m, 2))
        if near_since is None and pos.relative_altitude_m > TAKEOFF_ALT_M - 0.1:
            near_since = loop.time()
        if (near_since is not None and loop.time() - near_since > 1.0) or loop.time() > deadline:
            break
    async for state in drone.telemetry.landed_state():
        if state == LandedState.IN_AIR:
            break
    await asyncio.sleep(0.5)
    result["step"] = "land"
    await drone.action.land()
    async for state in drone.telemetry.landed_state():
        if state == LandedState.ON_GROUND:
            break
    async for armed in drone.telemetry.armed():
        if not armed:
            break
    result["landed_disarmed"] = True


if __name__ == "__main__":
    run(main)
