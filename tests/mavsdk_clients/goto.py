"""MAVSDK goto_location: take off, go 2 m north and 1 m east of home by latitude/longitude, land,
wait landed + disarmed. Prints how far from the goal it got."""

from __future__ import annotations

import asyncio
import math

from common import connect, run, wait_landed_disarmed

NORTH_M, EAST_M, REL_ALT_M = 2.0, 1.0, 1.5
EARTH_RADIUS_M = 6_378_137.0


async def main(args, result: dict) -> None:
    result["step"] = "connect"
    drone = await connect(args)
    home = await anext(drone.telemetry.home())
    lat = home.latitude_deg + math.degrees(NORTH_M / EARTH_RADIUS_M)
    east_deg = math.degrees(EAST_M / (EARTH_RADIUS_M * math.cos(math.radians(home.latitude_deg))))
    lon = home.longitude_deg + east_deg
    result["step"] = "arm"
    await drone.action.set_takeoff_altitude(REL_ALT_M)
    await drone.action.arm()
    await drone.action.takeoff()
    async for pos in drone.telemetry.position():
        if pos.relative_altitude_m > REL_ALT_M - 0.3:
            break
    result["step"] = "goto"
    await drone.action.goto_location(lat, lon, home.absolute_altitude_m + REL_ALT_M, 0.0)
    miss_m = math.inf
    async for pos in drone.telemetry.position_velocity_ned():
        p = pos.position
        miss_m = math.dist((p.north_m, p.east_m), (NORTH_M, EAST_M))
        if miss_m < 0.2:
            break
    await asyncio.sleep(0.5)
    p = (await anext(drone.telemetry.position_velocity_ned())).position
    miss_m = math.dist((p.north_m, p.east_m, p.down_m), (NORTH_M, EAST_M, -REL_ALT_M))
    result["goal_miss_m"] = round(miss_m, 3)
    result["step"] = "land"
    await drone.action.land()
    await wait_landed_disarmed(drone)
    result["landed_disarmed"] = True


if __name__ == "__main__":
    run(main)
