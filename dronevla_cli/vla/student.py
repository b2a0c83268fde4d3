"""The distilled student in flight: runtime `openvino-student`, the grasp frame where no bfloat16 units are.

    path = check_student(SHIPPED_STUDENT, teacher_checkpoint)       # or Int8ModelError, saying why not
    frame = build_student_frame(path, "tinyvla-student-frame.onnx")  # once per student (float32 ONNX)

The student (`distill.py`, `TinyVLAConfig(input_pool=2)`) reads a 112 x 112 view of the same 224 x 224
frame: its encoder's 49 patches cost about a quarter of the teacher's 196. Its frame graph is
`openvino_frame.fast_frame_module` of the student and runs on OpenVINO in float32; it reads the exact
2 x 2 block means of the uint8 frame (`preprocess.block_mean`, made by `OpenVinoFrame` from the same
frame the teacher would get: cheaper there than pooling inside the graph). It stands in for one teacher:
its header records the teacher's sha256, and a policy asked for another checkpoint refuses it. Its
own threshold (calibrated on its validation split) and its text encoder (the teacher's, kept frozen
while it trained) come with it.
"""

from __future__ import annotations

from pathlib import Path

from dronevla_cli.vla.int8 import Int8ModelError, checkpoint_digest

WEIGHTS = Path(__file__).resolve().parent / "weights"
SHIPPED_STUDENT = WEIGHTS / "tinyvla-student.safetensors"
SHIPPED_STUDENT_FRAME = WEIGHTS / "tinyvla-student-frame.onnx"


def teacher_digest(student: Path | str) -> str | None:
    """The sha256 of the checkpoint `student` was distilled from (None: not a distilled checkpoint)."""
    import json

    from safetensors import safe_open

    with safe_open(str(student), framework="np") as f:
        train = json.loads((f.metadata() or {}).get("train", "{}"))
    return train.get("config", {}).get("teacher_sha256")


def check_student(student: Path | str, teacher: Path | str) -> Path:
    """`student` if it was distilled from `teacher` and its frame graph is built; else Int8ModelError."""
    from dronevla_cli.vla.openvino_frame import check_float_frame

    student = Path(student)
    if not student.is_file():
        raise Int8ModelError(f"{student}: no student checkpoint (README, distilled student)")
    digest = teacher_digest(student)
    if digest is None:
        raise Int8ModelError(f"{student}: not a distilled student (its header names no teacher)")
    if digest != checkpoint_digest(teacher):
        raise Int8ModelError(f"{student}: distilled from another checkpoint than {Path(teacher).name}")
    check_float_frame(frame_path(student), student)
    return student


def frame_path(student: Path | str) -> Path:
    """Where a student's frame graph lies: beside it, `<name>-frame.onnx`."""
    student = Path(student)
    return student.with_name(f"{student.stem}-frame.onnx")


def build_student_frame(student: Path | str, out: Path | str | None = None) -> Path:
    """Export the student's float32 frame graph (default: `frame_path(student)`), stamped with its sha256."""
    from dronevla_cli.vla.checkpoint import load_checkpoint
    from dronevla_cli.vla.openvino_frame import build_float_frame

    model, _ = load_checkpoint(student)
    return build_float_frame(model, out or frame_path(student), checkpoint_digest(student))
