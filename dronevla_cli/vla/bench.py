"""TinyVLA latency and throughput on this machine, torch against onnxruntime, in one run.

    dronevla vla bench [--json] [--no-bf16]   # or: python benchmarks/bench_vla.py

Batch-1 latency p50 / p99 (the grasp phase asks one frame at a time, at 15-20 Hz) of the whole
model, and of one grasp frame as the policy runs it in torch (the prompt's text latent computed once
per grasp, so a frame costs the vision encoder and the head): in float32 (runtime `torch`, the
baseline) and in bfloat16 compiled by TorchInductor (runtime `torch-bf16`, `compiled.py`; its
compile time is reported too); throughput at batch 1, 8 and 32 (re-running a log, evaluating a
dataset), and the parameter counts of each part.

`runtime_frames` then times one grasp frame as the flight policy computes it (`p_close` on a 224 x 224
image: normalisation, the cached prompt latent, the model) for every runtime (`openvino-bf16` where
openvino is installed, `openvino-student` where the distilled student of the checkpoint ships),
with the CPU's choice (`auto`, `runtime.py`) named as `default_runtime`, its
p50 as `default_frame_p50_ms` and the CPU with its bfloat16 units beside; with held-out data
(`--data`) each runtime's accuracy on it stands beside its latency.
"""

from __future__ import annotations

import platform
import tempfile
import time
from pathlib import Path

import numpy as np

BATCHES = (1, 8, 32)
PAPER_GPU_MS = 5.0  # the paper: sub-5 ms on a desktop RTX GPU
GOAL_CPU_P50_MS = 10.0  # issue 5's goal on these 2 cores
GOAL_DEFAULT_FRAME_P50_MS = 5.0  # issue 22's goal: the paper's GPU figure on this CPU


def time_calls(fn, iters: int, warmup: int = 3, cpu: np.ndarray | None = None) -> np.ndarray:
    """Wall time of each of `iters` calls of `fn` (ms), after `warmup` untimed ones; `cpu`, if given
    (length `iters`), receives each call's process CPU time (ms), which other processes on a shared
    machine inflate far less than wall time."""
    for _ in range(warmup):
        fn()
    out = np.empty(iters)
    for i in range(iters):
        t, c = time.perf_counter(), time.process_time()
        fn()
        out[i] = (time.perf_counter() - t) * 1e3
        if cpu is not None:
            cpu[i] = (time.process_time() - c) * 1e3
    return out


def _device() -> str:
    import torch

    if torch.cuda.is_available():
        return torch.cuda.get_device_name(0)
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"cpu: {cpu}"


def bf16_frame(model, images, text_latent, n: int, frame=None) -> dict:
    """Compile time, p50 / p99 of one grasp frame in bfloat16, and its largest logit gap to float32
    on `images` (random pixels: a check that it runs the same model, not an accuracy figure).
    `frame`: a `CompiledFrame` of `model` already built (its compile time is then not measured)."""
    import torch

    from dronevla_cli.vla.compiled import CompiledFrame

    t0 = time.perf_counter()
    frame = frame or CompiledFrame(model)
    compile_s = time.perf_counter() - t0
    t = time_calls(lambda: frame(images, text_latent), n)
    with torch.inference_mode():
        logits32 = model.head(model.vision(images), text_latent)
    gap = float((frame(images, text_latent) - logits32).abs().max())
    return {"torch_bf16_frame_p50_ms": float(np.percentile(t, 50)),
            "torch_bf16_frame_p99_ms": float(np.percentile(t, 99)),
            "torch_bf16_compile_s": compile_s, "torch_bf16_logit_gap": gap}  # fmt: skip


def run_bench(model, iters: int = 200, threads: int = 2, batches: tuple[int, ...] = BATCHES,
              onnx_path: Path | None = None, bf16: bool = True) -> dict:  # fmt: skip
    """The bench report (the `--json` object); `onnx_path`: an export of `model` (default: export now);
    `bf16`: also time the compiled bfloat16 grasp frame (compiling takes about 20 s)."""
    import torch

    from dronevla_cli.vla.onnx_export import OnnxTinyVLA, export_onnx
    from dronevla_cli.vla.tokenizer import ByteTokenizer

    torch.set_num_threads(threads)
    model = model.float().eval()
    size = model.cfg.image_size
    rng = np.random.default_rng(0)
    tok = ByteTokenizer(model.cfg.max_prompt_tokens)

    def inputs(b: int):
        ids, mask = tok.encode(["bring me the red cup"] * b)
        return rng.random((b, 3, size, size), dtype=np.float32), ids, mask

    report: dict = {"device": _device(), "threads": threads, "params": model.param_counts(), "iters": iters,
                    "torch_version": torch.__version__}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        path = onnx_path if onnx_path is not None else export_onnx(model, Path(tmp) / "tinyvla.onnx")
        session = OnnxTinyVLA(path, threads=threads)
        throughput = {}
        for b in batches:
            x, ids, mask = inputs(b)
            tx, ti, tm = torch.from_numpy(x), torch.from_numpy(ids), torch.from_numpy(mask)

            def run_torch(tx=tx, ti=ti, tm=tm):
                with torch.inference_mode():
                    model(tx, ti, tm)

            def run_onnx(x=x, ids=ids, mask=mask):
                session(x, ids, mask)

            n = iters if b == 1 else max(5, iters // (4 * b))
            t_torch, t_onnx = time_calls(run_torch, n), time_calls(run_onnx, n)
            if b == 1:
                with torch.inference_mode():
                    text_latent = model.text(ti, tm)

                def run_frame(tx=tx, text_latent=text_latent):
                    with torch.inference_mode():
                        model.head(model.vision(tx), text_latent)

                t_frame = time_calls(run_frame, n)
                report.update(torch_frame_p50_ms=float(np.percentile(t_frame, 50)),
                              torch_frame_p99_ms=float(np.percentile(t_frame, 99)))  # fmt: skip
                if bf16:
                    report.update(bf16_frame(model, tx, text_latent, n))
                report.update(torch_p50_ms=float(np.percentile(t_torch, 50)),
                              torch_p99_ms=float(np.percentile(t_torch, 99)),
                              onnx_p50_ms=float(np.percentile(t_onnx, 50)),
                              onnx_p99_ms=float(np.percentile(t_onnx, 99)))  # fmt: skip
            throughput[str(b)] = {"torch_fps": b * 1e3 / float(np.median(t_torch)),
                                  "onnx_fps": b * 1e3 / float(np.median(t_onnx))}  # fmt: skip
    report["throughput"] = throughput
    if bf16:
        report["bf16_vs_torch_frame_p50"] = report["torch_frame_p50_ms"] / report["torch_bf16_frame_p50_ms"]
    report["onnx_vs_torch_p50"] = report["torch_p50_ms"] / report["onnx_p50_ms"]
    report["goal_cpu_p50_ms"] = GOAL_CPU_P50_MS
    report["paper_gpu_ms"] = PAPER_GPU_MS
    return report


def runtime_frames(iters: int = 200, threads: int = 1, bf16: bool = True, data: dict | None = None,
                   checkpoint=None, onnx_path=None) -> dict:  # fmt: skip
    """Per runtime: p50 / p99 of one flight-policy grasp frame, its start-up time, and (with `data`, a
    held-out set from `dataset.load`) its accuracy there; plus what `auto` picks on this machine."""
    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT
    from dronevla_cli.vla.openvino_frame import openvino_available
    from dronevla_cli.vla.policy import RUNTIMES, TinyVLAGraspPolicy
    from dronevla_cli.vla.runtime import bf16_flags, bf16_units, cpu_name, student_unusable

    image = np.random.default_rng(0).integers(0, 256, (224, 224, 3), dtype=np.uint8)
    rows: dict[str, dict] = {}
    skipped: dict[str, str] = {}
    default_runtime, reason = None, ""
    for runtime in RUNTIMES:
        if runtime == "torch-bf16" and not bf16:
            skipped[runtime] = "--no-bf16"
            continue
        if runtime == "openvino-bf16" and not openvino_available():
            skipped[runtime] = "openvino is not installed"
            continue
        if runtime == "openvino-student" and (why := student_unusable(checkpoint or SHIPPED_CHECKPOINT)):
            skipped[runtime] = why
            continue
        t0 = time.perf_counter()
        policy = TinyVLAGraspPolicy(checkpoint, runtime=runtime, threads=threads, onnx_path=onnx_path)
        start_s = time.perf_counter() - t0
        if runtime == "auto":
            default_runtime, reason = policy.runtime, policy.runtime_reason
            continue
        cpu = np.empty(iters)
        t = time_calls(lambda policy=policy: policy.p_close(image, "bring me the red cup"), iters, cpu=cpu)
        row = {"frame_p50_ms": float(np.percentile(t, 50)), "frame_p99_ms": float(np.percentile(t, 99)),
               "frame_cpu_p50_ms": float(np.percentile(cpu, 50)), "start_s": round(start_s, 2)}  # fmt: skip
        if data is not None:
            pairs = zip(data["images"], data["prompts"], strict=True)
            p = np.array([policy.p_close(img, prompt) for img, prompt in pairs])
            row["accuracy"] = float(np.mean((p >= policy.threshold) == (data["labels"] == 1)))
            row["frames"] = len(p)
        rows[runtime] = row
    out = {"runtimes": rows, "skipped_runtimes": skipped, "default_runtime": default_runtime,
           "default_runtime_reason": reason, "default_frame_p50_ms": rows[default_runtime]["frame_p50_ms"],
           "default_frame_cpu_p50_ms": rows[default_runtime]["frame_cpu_p50_ms"],
           "cpu": cpu_name(), "bf16_units": bf16_units(), "bf16_flags": sorted(bf16_flags()),
           "policy_threads": threads, "goal_default_frame_p50_ms": GOAL_DEFAULT_FRAME_P50_MS}  # fmt: skip
    base = rows["torch"]["frame_p50_ms"]
    out["default_vs_torch_frame_p50"] = base / out["default_frame_p50_ms"]
    if data is not None:
        out["default_accuracy_minus_float32"] = rows[default_runtime]["accuracy"] - rows["torch"]["accuracy"]
    return out
