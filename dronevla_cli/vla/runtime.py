"""Which TinyVLA runtime `auto` means on this machine, and why.

    runtime, why = resolve_runtime("auto")      # e.g. ("openvino-student", "auto: ... no bfloat16 units ...")

`auto` chooses by the CPU it finds. With bfloat16 units (AMX, or AVX-512 BF16) and OpenVINO
installed it is `openvino-bf16` (`openvino_frame.py`): the float32 frame graph of the checkpoint run
in bfloat16, which compiles in about a second and measured the fastest grasp frame there (about 6 ms
of CPU against int8's 10). Without them it is `openvino-student` (`student.py`) where the student
distilled from the checkpoint ships: the same sizes over a 112 x 112 view, in float32 on OpenVINO,
a third of int8's time a frame on an AVX2 CPU (under 5 ms on the AMD EPYC of the README) and within
0.2 points of the teacher's held-out accuracy; bfloat16 without AMX or AVX-512 BF16 is emulated and
slower than float32. Without a student it is the int8 frame model on onnxruntime (`int8.py`),
wherever one was built for the checkpoint (int8 products pay on any x86 CPU with AVX2 / VNNI). The
checkpoint stays the reference: name `torch` for it. The compiled torch-bf16 runtime is never
`auto`'s choice (it compiles for 20-30 s when a mission starts). Without any of these for the
checkpoint, or without onnxruntime, `auto` is float32 torch.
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


BF16_FLAGS = frozenset({"amx_bf16", "avx512_bf16"})


def bf16_flags(flags: set[str] | None = None) -> set[str]:
    """The bfloat16 units among the CPU's flags (AMX's amx_bf16, AVX-512 BF16's avx512_bf16)."""
    return set(BF16_FLAGS & (cpu_flags() if flags is None else flags))


def bf16_units(flags: set[str] | None = None) -> bool:
    """True where bfloat16 matrix products pay: AMX (amx_bf16) or AVX-512 BF16."""
    return bool(bf16_flags(flags))


def cpu_name() -> str:
    """The CPU's model name from /proc/cpuinfo ("unknown CPU" where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def resolve_runtime(runtime: str, checkpoint: Path | str | None = None,
                    int8_path: Path | str | None = None) -> tuple[str, str]:  # fmt: skip
    """(the concrete runtime, why) for a configured one; only `auto` is resolved, the rest pass through."""
    if runtime != "auto":
        return runtime, "named in the config"
    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT
    from dronevla_cli.vla.int8 import SHIPPED_INT8, Int8ModelError, check_int8_model

    checkpoint = checkpoint or SHIPPED_CHECKPOINT
    cpu = cpu_name()
    if bf16_units():
        why = _openvino_unusable(checkpoint)
        if why is None:
            return "openvino-bf16", f"auto: {cpu} has bfloat16 units ({', '.join(sorted(bf16_flags()))})"
        units = f"has bfloat16 units but {why}"
    else:
        why = student_unusable(checkpoint)
        if why is None:
            return "openvino-student", (
                f"auto: the student distilled from this checkpoint ({cpu} has no bfloat16 units: its "
                "112 x 112 frame in float32 costs about a third of the teacher's in int8, and it scores "
                "within 0.2 points of the teacher on the held-out frames, README)"
            )
        units = f"has no bfloat16 units; no student: {why}"
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return "torch", "auto: onnxruntime is not installed"
    try:
        check_int8_model(int8_path or SHIPPED_INT8, checkpoint)
    except Int8ModelError as exc:
        return "torch", f"auto: {exc} ({cpu} {units})"
    return "onnx-int8", f"auto: the int8 frame model of this checkpoint ({cpu} {units})"


def student_unusable(checkpoint: Path | str) -> str | None:
    """Why `openvino-student` cannot stand in for `checkpoint` here, or None if it can."""
    from dronevla_cli.vla.student import SHIPPED_STUDENT, check_student

    return _openvino_refusal(lambda: check_student(SHIPPED_STUDENT, checkpoint))


def _openvino_unusable(checkpoint: Path | str) -> str | None:
    """Why `openvino-bf16` cannot run `checkpoint` here, or None if it can."""
    from dronevla_cli.vla.openvino_frame import SHIPPED_FLOAT_FRAME, check_float_frame

    return _openvino_refusal(lambda: check_float_frame(SHIPPED_FLOAT_FRAME, checkpoint))


def _openvino_refusal(check) -> str | None:
    """Why an OpenVINO runtime cannot run: openvino missing, or what `check` (its graph's check) raised."""
    from dronevla_cli.vla.int8 import Int8ModelError
    from dronevla_cli.vla.openvino_frame import openvino_available

    if not openvino_available():
        return "openvino is not installed"
    try:
        check()
    except Int8ModelError as exc:
        return str(exc)
    return None
