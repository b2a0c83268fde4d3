"""MAVSDK offboard: arm, one setpoint, offboard.start (PX4 needs no more), fly a 1 m square by
set_position_ned, land, wait landed + disarmed. Prints the largest corner miss."""

from __future__ import annotations

import asyncio
import math

from common import connect, run, wait_landed_disarmed
from mavsdk.offboard import PositionNedYaw

ALT_M, SIDE_M, HOLD_S = 1.2, 1.0, 1.5
CORNERS_NE = [(0.0, 0.0), (SIDE_M, 0.0), (SIDE_M, SIDE_M), (0.0, SIDE_M), (0.0, 0.0)]


async def main(args, result: dict) -> None:
    result["step"] = "connect"
    drone = await connect(args)
    start = await anext(drone.telemetry.position_velocity_ned())
    n0, e0 = start.position.north_m, start.position.east_m
    result["step"] = "arm"
    await drone.action.arm()
    result["step"] = "offboard start"
    await drone.offboard.set_position_ned(PositionNedYaw(n0, e0, -ALT_M, 0.0))
    await drone.offboard.start()
    misses = []
    for n, e in CORNERS_NE:
        result["step"] = f"corner {n:.0f},{e:.0f}"
        await drone.offboard.set_position_ned(PositionNedYaw(n0 + n, e0 + e, -ALT_M, 0.0))
        await asyncio.sleep(HOLD_S)
        pos = (await anext(drone.telemetry.position_velocity_ned())).position
        misses.append(math.dist((pos.north_m, pos.east_m, pos.down_m), (n0 + n, e0 + e, -ALT_M)))
    result["corner_miss_m"] = [round(m, 3) for m in misses]
    result["step"] = "land"
    await drone.offboard.stop()
    await drone.action.land()
    await wait_landed_disarmed(drone)
    result["landed_disarmed"] = True


if __name__ == "__main__":
    run(main)
