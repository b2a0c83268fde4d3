"""Rich tables for `dronevla vla eval` and `dronevla vla bench`."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table


def print_eval(console: Console, r: dict) -> None:
    runtime = f", runtime {r['runtime']}" if r.get("runtime", "torch") != "torch" else ""
    t = Table(title=f"TinyVLA on {r['data']} ({r['episodes']} episodes, {r['frames']} frames{runtime})")
    t.add_column("metric")
    t.add_column("value", justify="right")

    def pct(x):
        return "-" if x is None else f"{100 * x:.2f}%"

    t.add_row(f"accuracy at threshold {r['threshold']:.3f} (goal >= 99.5%)", pct(r["accuracy"]))
    if r.get("always_open_accuracy") is not None:
        t.add_row("baseline: always Open", pct(r["always_open_accuracy"]))
    t.add_row("accuracy at threshold 0.5", pct(r["accuracy_at_0_5"]))
    t.add_row("precision of Close", pct(r["precision_close"]))
    t.add_row("recall of Close", pct(r["recall_close"]))
    for kind, v in r["per_kind"].items():
        t.add_row(f"accuracy, {kind} episodes ({v['frames']} frames)", pct(v["accuracy"]))
    shared = r["scene_seeds_shared_with_training"]
    t.add_row("scenes shared with training", "unknown" if shared is None else str(shared))
    if "split" in r:
        frozen = {"frozen": "yes", "mixed": "partly"}.get(r["split"], "no")
        t.add_row("frozen test split (vla/splits.py)", frozen)
    console.print(t)
    _print_bands(console, r.get("by_margin", {}), pct)
    c = r["confusion"]
    m = Table(title="confusion matrix (rows: truth, columns: predicted)")
    m.add_column("")
    m.add_column("close", justify="right")
    m.add_column("open", justify="right")
    m.add_row("close", str(c["true_close"]["close"]), str(c["true_close"]["open"]))
    m.add_row("open", str(c["true_open"]["close"]), str(c["true_open"]["open"]))
    console.print(m)


def _print_bands(console: Console, bands: dict, pct) -> None:
    b = Table(title="by the named object's margin to the capture zone's edge (where the label flips)")
    for col in ("target", "frames", "accuracy", "always Open", "precision", "recall"):
        b.add_column(col, justify="left" if col == "target" else "right")
    for band, v in bands.items():
        b.add_row(band, str(v["frames"]), pct(v["accuracy"]), pct(v.get("always_open_accuracy")),
                  pct(v.get("precision_close")), pct(v.get("recall_close")))  # fmt: skip
    console.print(b)


def print_bench(console: Console, r: dict) -> None:
    t = Table(title=f"TinyVLA latency, batch 1, {r['device']}, {r['threads']} threads ({r['iters']} calls)")
    for col in ("runtime", "p50 ms", "p99 ms"):
        t.add_column(col, justify="right" if col != "runtime" else "left")
    t.add_row("torch", f"{r['torch_p50_ms']:.2f}", f"{r['torch_p99_ms']:.2f}")
    t.add_row("onnxruntime", f"{r['onnx_p50_ms']:.2f}", f"{r['onnx_p99_ms']:.2f}")
    if "torch_frame_p50_ms" in r:
        t.add_row("torch, one grasp frame (prompt latent cached, as in flight)",
                  f"{r['torch_frame_p50_ms']:.2f}", f"{r['torch_frame_p99_ms']:.2f}")  # fmt: skip
    if "torch_bf16_frame_p50_ms" in r:
        t.add_row(f"torch-bf16, one grasp frame (bfloat16, compiled in {r['torch_bf16_compile_s']:.0f} s)",
                  f"{r['torch_bf16_frame_p50_ms']:.2f}", f"{r['torch_bf16_frame_p99_ms']:.2f}")  # fmt: skip
    t.add_row("goal (CPU p50) / paper (GPU)", f"{r['goal_cpu_p50_ms']:.0f} / {r['paper_gpu_ms']:.0f}", "")
    console.print(t)
    console.print(f"onnxruntime vs torch, p50: {r['onnx_vs_torch_p50']:.2f}x faster")
    if "bf16_vs_torch_frame_p50" in r:
        ratio, gap = r["bf16_vs_torch_frame_p50"], r["torch_bf16_logit_gap"]
        console.print(f"torch-bf16 vs torch, one grasp frame, p50: {ratio:.2f}x faster "
                      f"(logits within {gap:.2f} of float32 on a random image)")  # fmt: skip
    th = Table(title="throughput (frames/s)")
    for col in ("batch", "torch", "onnxruntime"):
        th.add_column(col, justify="right")
    for b, v in r["throughput"].items():
        th.add_row(b, f"{v['torch_fps']:.1f}", f"{v['onnx_fps']:.1f}")
    console.print(th)
    p = Table(title="parameters (paper: ViT-Tiny 6 x 192 / patch 16; text 4 x 256, 8 heads; 2-layer MLP)")
    for col in ("part", "parameters"):
        p.add_column(col, justify="right" if col == "parameters" else "left")
    for k in ("vision", "text", "head", "total"):
        p.add_row(k, f"{r['params'][k]:,}")
    console.print(p)
    if "runtimes" in r:
        f = Table(title=f"one grasp frame through the flight policy, {r['policy_threads']} thread(s)"
                        + (f", accuracy on {r['data']}" if "data" in r else ""))  # fmt: skip
        for col in ("runtime", "p50 ms", "p99 ms", "start s", "accuracy"):
            f.add_column(col, justify="right" if col != "runtime" else "left")
        for name, v in r["runtimes"].items():
            acc = f"{100 * v['accuracy']:.2f}%" if "accuracy" in v else "-"
            mark = " (default)" if name == r["default_runtime"] else ""
            f.add_row(name + mark, f"{v['frame_p50_ms']:.2f}", f"{v['frame_p99_ms']:.2f}",
                      f"{v['start_s']:.1f}", acc)  # fmt: skip
        console.print(f)
        console.print(
            f"default runtime {r['default_runtime']} ({r['default_runtime_reason']}): "
            f"{r['default_frame_p50_ms']:.2f} ms p50, {r['default_vs_torch_frame_p50']:.2f}x faster than "
            f"float32 torch's frame (goal {r['goal_default_frame_p50_ms']:.0f} ms)", highlight=False,
        )  # fmt: skip
