"""Speed of the simulator: physics + controller per step, camera passes per frame, real-time factor.

    python benchmarks/bench_sim.py              # the default platform and config/worlds/lab.yaml
    python benchmarks/bench_sim.py --seconds 20 # a shorter hover for the real-time factors

Prints one table. The real-time factors come from the same run: a hover without rendering (the
baseline) and the same hover with a frame (RGB + depth + segmentation) at perception_hz.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from dronevla_cli.config import PlatformConfig, WorldSpec, load_yaml_model
from dronevla_cli.resources import CONFIG_DIR
from dronevla_cli.sim.simulation import Simulation
from dronevla_cli.types import Setpoint


def _per_call_ms(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e3


def _hover_sim(platform: PlatformConfig, world: WorldSpec) -> Simulation:
    sim = Simulation(platform, world, seed=0)
    sim.teleport_drone(np.array([0.0, -1.6, 1.4]), math.pi / 2)  # facing the table: a busy view
    sim.advance_to(0.5)
    return sim


def _hover(platform: PlatformConfig, world: WorldSpec, seconds: float, render_hz: float | None) -> float:
    """Real-time factor of `seconds` of hover (sim seconds per wall second)."""
    sim = _hover_sim(platform, world)
    t_end = sim.t + seconds
    period = 1.0 / render_hz if render_hz else None
    wall0 = time.perf_counter()
    while sim.t < t_end - 1e-9:
        sim.advance_to(sim.t + (period or 1.0))
        if period:
            sim.render()
    wall = time.perf_counter() - wall0
    sim.close()
    return seconds / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default=str(CONFIG_DIR / "worlds" / "lab.yaml"))
    parser.add_argument("--seconds", type=float, default=60.0, help="sim seconds of hover per RTF run")
    args = parser.parse_args()
    platform = PlatformConfig()
    world = load_yaml_model(args.world, WorldSpec)

    sim = _hover_sim(platform, world)
    steps = 5000
    t0 = time.perf_counter()
    sim.advance_to(sim.t + steps * sim.physics_dt)
    step_us = (time.perf_counter() - t0) / steps * 1e6
    ctl = sim.controller
    s = sim.drone_state()
    p, v, q, w = s.p_world.tolist(), s.v_world.tolist(), s.q_world_body.tolist(), s.w_body.tolist()
    ctl.set_position_setpoint(Setpoint(p_world=s.p_world + [0.05, 0.0, 0.0], yaw_rad=s.yaw_rad))
    ctl_us = _per_call_ms(lambda: ctl.update(p, v, q, w), 20000) * 1e3
    ctl.set_position_setpoint(Setpoint(p_world=s.p_world, yaw_rad=s.yaw_rad))

    sim.render()  # create the GL context
    for _ in range(10):  # warm up
        sim.render()
    cam = sim.camera
    cam.update_scene()
    n = 50
    rows = [
        ("physics + controller, per physics step", f"{step_us:.1f} us"),
        ("  of which the controller update", f"{ctl_us:.1f} us"),
        (
            f"render rgb ({cam.intrinsics.width}x{cam.intrinsics.height})",
            f"{_per_call_ms(cam.render_rgb, n):.2f} ms",
        ),
        ("render depth (with noise)", f"{_per_call_ms(cam.render_depth, n):.2f} ms"),
        ("render rgb + depth (one pass)", f"{_per_call_ms(cam.render_color_depth, n):.2f} ms"),
        ("render segmentation + person mask", f"{_per_call_ms(cam.render_segmentation, n):.2f} ms"),
        ("full Frame (rgb, depth, seg)", f"{_per_call_ms(sim.render, n):.2f} ms"),
    ]
    sim.close()
    hz = platform.rates.perception_hz
    rtf_bare = _hover(platform, world, args.seconds, None)
    rtf_render = _hover(platform, world, args.seconds, hz)
    rows += [
        (f"real-time factor, {args.seconds:g} s hover, no rendering", f"{rtf_bare:.1f}x"),
        (f"real-time factor, {args.seconds:g} s hover, frames at {hz:g} Hz", f"{rtf_render:.1f}x"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}}  cost")
    print(f"{'-' * width}  {'-' * 10}")
    for what, cost in rows:
        print(f"{what:<{width}}  {cost}")


if __name__ == "__main__":
    main()
