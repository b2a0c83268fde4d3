"""TinyVLA speed on this machine: the model alone (torch against onnxruntime) and the whole grasp decision.

    .venv/bin/python benchmarks/bench_vla.py [--iters 200]      # from the repository root; ~2 min on 2 cores

Prints a markdown table. The model rows are `dronevla vla bench` (batch-1 p50 / p99; torch is the
baseline, onnxruntime's and the compiled bfloat16 frame's ratios to it are quoted). The decision
rows time `GraspPolicy.act` on a real 320 x 240 sim frame, crop and resize included, for TinyVLA
(torch, torch-bf16, onnxruntime, with the geometric cross-check) against the geometric policy
alone, the cheapest policy the mission can run.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path as FsPath

import numpy as np

sys.path.insert(0, str(FsPath(__file__).resolve().parents[1]))


def _p(times_ms: np.ndarray, q: float) -> float:
    return float(np.percentile(times_ms, q))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()

    from dronevla_cli.geometry import camera_mount_transform
    from dronevla_cli.vla.bench import run_bench, time_calls
    from dronevla_cli.vla.checkpoint import load_checkpoint
    from dronevla_cli.vla.geometric import GeometricGraspPolicy
    from dronevla_cli.vla.policy import CheckedGraspPolicy, TinyVLAGraspPolicy

    model, _ = load_checkpoint()
    r = run_bench(model, iters=args.iters, threads=args.threads)
    print(f"device: {r['device']}, {r['threads']} threads, {r['iters']} calls per row\n")
    print("| what | p50 ms | p99 ms | p50 vs torch model |")
    print("|---|---|---|---|")
    print(f"| model, torch (baseline) | {r['torch_p50_ms']:.2f} | {r['torch_p99_ms']:.2f} | 1.00x |")
    print(
        f"| model, onnxruntime | {r['onnx_p50_ms']:.2f} | {r['onnx_p99_ms']:.2f} | "
        f"{r['torch_p50_ms'] / r['onnx_p50_ms']:.2f}x faster |"
    )
    print(f"| one grasp frame, torch float32 (prompt latent cached) | {r['torch_frame_p50_ms']:.2f} | "
          f"{r['torch_frame_p99_ms']:.2f} | {r['torch_p50_ms'] / r['torch_frame_p50_ms']:.2f}x faster |")
    print(f"| one grasp frame, torch-bf16 (compiled in {r['torch_bf16_compile_s']:.0f} s) | "
          f"{r['torch_bf16_frame_p50_ms']:.2f} | {r['torch_bf16_frame_p99_ms']:.2f} | "
          f"{r['torch_p50_ms'] / r['torch_bf16_frame_p50_ms']:.2f}x faster "
          f"({r['bf16_vs_torch_frame_p50']:.2f}x the float32 frame) |")  # fmt: skip

    sys.path.insert(0, str(FsPath(__file__).resolve().parents[1] / "tests" / "vla"))
    from conftest import ApproachScene  # the tests' real-sim frame maker

    scene = ApproachScene()
    try:
        frame, _ = scene.frame_at("red_cup", 0.0)
        det = scene.detection(frame, "red_cup")
    finally:
        scene.close()
    mount = scene.platform.camera.mount
    T_body_cam = camera_mount_transform(mount.offset_m, math.radians(mount.pitch_down_deg))  # noqa: N806
    geo = GeometricGraspPolicy(scene.platform.gripper, T_body_cam)
    policies = {
        "decision, geometric alone": geo,
        "decision, TinyVLA torch + veto": CheckedGraspPolicy(TinyVLAGraspPolicy(threads=args.threads), geo),
        "decision, TinyVLA torch-bf16 + veto": CheckedGraspPolicy(
            TinyVLAGraspPolicy(runtime="torch-bf16", threads=args.threads), geo),
        "decision, TinyVLA onnxruntime + veto": CheckedGraspPolicy(
            TinyVLAGraspPolicy(runtime="onnx", threads=args.threads), geo),
    }  # fmt: skip
    for name, pol in policies.items():
        ts = time_calls(lambda pol=pol: pol.act(frame, "red cup", detection=det), args.iters, warmup=5)
        print(f"| {name} | {_p(ts, 50):.2f} | {_p(ts, 99):.2f} | {r['torch_p50_ms'] / _p(ts, 50):.2f}x |")
    print("\n| batch | torch frames/s | onnxruntime frames/s | ratio |")
    print("|---|---|---|---|")
    for b, v in r["throughput"].items():
        print(f"| {b} | {v['torch_fps']:.1f} | {v['onnx_fps']:.1f} | {v['onnx_fps'] / v['torch_fps']:.2f}x |")
    print(f"\nparams: {r['params']}; goal: p50 <= {r['goal_cpu_p50_ms']:.0f} ms on these CPUs")


if __name__ == "__main__":
    main()
