"""Which TinyVLA runtime `auto` means on this machine, and why.

    runtime, why = resolve_runtime("auto")      # e.g. ("onnx-int8", "int8 frame model shipped; ...")

`auto` is the int8 frame model on onnxruntime (`int8.py`) wherever it is available for the
checkpoint: it starts in a fraction of a second and measured fastest of the runtimes that do. The
bfloat16 runtime is faster still on a CPU with AMX or AVX-512 BF16, but compiles for 20-30 s when a
mission starts (a whole dry-run takes less), so `auto` never picks it; name `torch-bf16` for a long
real flight on such a CPU (`bf16_units()` says whether this one has them). Without onnxruntime, or
for a checkpoint no int8 model was built from, `auto` is float32 torch.
"""

from __future__ import annotations

from pathlib import Path


def cpu_flags() -> set[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def bf16_units(flags: set[str] | None = None) -> bool:
    """True where bfloat16 matrix products pay: AMX (amx_bf16) or AVX-512 BF16."""
    flags = cpu_flags() if flags is None else flags
    return bool({"amx_bf16", "avx512_bf16"} & flags)


def resolve_runtime(runtime: str, checkpoint: Path | str | None = None,
                    int8_path: Path | str | None = None) -> tuple[str, str]:  # fmt: skip
    """(the concrete runtime, why) for a configured one; only `auto` is resolved, the rest pass through."""
    if runtime != "auto":
        return runtime, "named in the config"
    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT
    from dronevla_cli.vla.int8 import SHIPPED_INT8, Int8ModelError, check_int8_model

    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return "torch", "auto: onnxruntime is not installed"
    try:
        check_int8_model(int8_path or SHIPPED_INT8, checkpoint or SHIPPED_CHECKPOINT)
    except Int8ModelError as exc:
        return "torch", f"auto: {exc}"
    units = "has" if bf16_units() else "has no"
    return "onnx-int8", f"auto: the int8 frame model of this checkpoint (this CPU {units} bfloat16 units)"
