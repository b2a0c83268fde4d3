"""Arm, take off, fly 1 m east and 0.5 m north, land: a scripted flight over MAVLink, in real time.

    dronevla sim serve --autopilot px4 --mavlink udpout:127.0.0.1:14550 &     # or a real vehicle
    python examples/mavlink_goto.py --connect udpin:127.0.0.1:14550 --alt 1.2

It flies through MavlinkVehicle exactly as a mission does (PX4: the setpoint stream, then OFFBOARD;
ArduPilot: GUIDED and NAV_TAKEOFF), and prints the vehicle's own report at each step.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from dronevla_cli.vehicle.base import VehicleError
from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="udpin:127.0.0.1:14550")
    ap.add_argument("--autopilot", default="auto", choices=["auto", "px4", "ardupilot"])
    ap.add_argument("--alt", type=float, default=1.2, help="take-off altitude (m)")
    ap.add_argument("--east", type=float, default=1.0)
    ap.add_argument("--north", type=float, default=0.5)
    args = ap.parse_args()
    t0 = time.monotonic()

    def say(what: str, v: MavlinkVehicle) -> None:
        tel = v.telemetry()
        p = np.round(tel.p_world, 2)
        print(
            f"{time.monotonic() - t0:6.2f} s  {what:<10} mode={tel.mode:<9} armed={tel.armed!s:<5} "
            f"landed={tel.landed!s:<5} p_world={p} link_age={tel.link_age_s:.2f} s",
            flush=True,
        )

    def wait(v: MavlinkVehicle, cond, limit_s: float) -> bool:
        t_end = time.monotonic() + limit_s
        while time.monotonic() < t_end:
            if cond(v.telemetry()):  # telemetry() also tells the driver the loop is alive
                return True
            time.sleep(0.02)
        return False

    try:
        with MavlinkVehicle(args.connect, autopilot=args.autopilot) as v:
            say("connected", v)
            v.arm()
            say("armed", v)
            v.takeoff(args.alt)
            ok = wait(v, lambda t: t.p_world[2] > args.alt - 0.05, 20.0)
            say("up" if ok else "NOT UP", v)
            goal = v.telemetry().p_world + np.array([args.east, args.north, 0.0])
            t_end = time.monotonic() + 15.0
            while time.monotonic() < t_end and np.linalg.norm(v.telemetry().p_world - goal) > 0.05:
                v.set_position_target(goal, 0.0)
                time.sleep(0.05)
            err = float(np.linalg.norm(v.telemetry().p_world - goal))
            say(f"goto {err:.3f}m", v)
            v.land()
            ok = wait(v, lambda t: t.landed and not t.armed, 30.0)
            say("landed" if ok else "NOT LANDED", v)
            return 0 if ok and err <= 0.05 else 1
    except VehicleError as exc:
        print(f"failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
