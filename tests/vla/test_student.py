"""Runtime openvino-student: the student's frame graph flies for its teacher only, with its own weights
and threshold, and computes what the student computes."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dronevla_cli.vla.checkpoint import save_checkpoint
from dronevla_cli.vla.configuration_tinyvla import TinyVLAConfig
from dronevla_cli.vla.int8 import Int8ModelError, checkpoint_digest
from dronevla_cli.vla.student import SHIPPED_STUDENT, build_student_frame, check_student
from dronevla_cli.vla.tinyvla import TinyVLA
from tests.vla.approach_cases import APPROACH_CASES

SMALL = {"vision_dim": 64, "vision_heads": 2, "vision_layers": 1, "text_dim": 64, "text_heads": 2,
         "text_layers": 1, "head_hidden": 64}  # fmt: skip


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """(teacher checkpoint, its student with a frame graph beside it), small random models."""
    tmp = tmp_path_factory.mktemp("student")
    torch.manual_seed(0)
    teacher = tmp / "teacher.safetensors"
    save_checkpoint(TinyVLA(TinyVLAConfig(**SMALL)), teacher, {"threshold": 0.5})
    record = {"threshold": 0.37, "config": {"teacher": "teacher.safetensors",
                                            "teacher_sha256": checkpoint_digest(teacher)}}  # fmt: skip
    student = tmp / "student.safetensors"
    save_checkpoint(TinyVLA(TinyVLAConfig(**SMALL, input_pool=2)), student, record)
    build_student_frame(student)
    return teacher, student


def test_the_student_flies_with_its_own_weights_threshold_and_frame_graph(pair):
    from dronevla_cli.vla.policy import TinyVLAGraspPolicy

    teacher, student = pair
    policy = TinyVLAGraspPolicy(teacher, runtime="openvino-student", student_path=student)
    assert policy.threshold == pytest.approx(0.37) and policy.model.cfg.input_pool == 2
    assert policy._frame.precision == "f32"
    reference = TinyVLAGraspPolicy(student, runtime="torch")  # the student's own weights in torch
    rng = np.random.default_rng(1)
    for _ in range(3):
        image = rng.integers(0, 256, (224, 224, 3), dtype=np.uint8)
        assert policy.p_close(image, "bring me the red cup") == pytest.approx(
            reference.p_close(image, "bring me the red cup"), abs=1e-5
        )
    # Its graph reads the 112 x 112 block means, made from the uint8 frames it is handed, batch or one.
    assert policy._frame._pooled and policy._frame._view_px == 112
    images = rng.integers(0, 256, (3, 224, 224, 3), dtype=np.uint8)
    latent = rng.standard_normal((3, 64)).astype(np.float32)
    logits = policy._frame(images, latent)
    for i in range(3):
        p = policy._frame.p_close(images[i], latent[i])
        assert p == pytest.approx(1.0 / (1.0 + np.exp(logits[i, 0] - logits[i, 1])), abs=1e-6)


def test_a_student_is_refused_for_another_checkpoint_and_without_its_graph(pair, tmp_path):
    teacher, student = pair
    other = save_checkpoint(TinyVLA(TinyVLAConfig(**SMALL)), tmp_path / "other.safetensors")
    with pytest.raises(Int8ModelError, match="distilled from another checkpoint than other.safetensors"):
        check_student(student, other)
    with pytest.raises(Int8ModelError, match="not a distilled student"):
        check_student(other, teacher)
    lone = tmp_path / "lone.safetensors"
    lone.write_bytes(student.read_bytes())  # the same student, its frame graph not beside it
    with pytest.raises(Int8ModelError, match="no float32 frame graph"):
        check_student(lone, teacher)
    assert check_student(student, teacher) == student


def test_the_shipped_student_stands_in_for_the_shipped_checkpoint(approach_scene, shipped_policy):
    from dronevla_cli.vla.policy import TinyVLAGraspPolicy
    from dronevla_cli.vla.runtime import bf16_units, resolve_runtime

    assert SHIPPED_STUDENT.is_file()  # it ships in the package (its graph beside it: check_student)
    policy = TinyVLAGraspPolicy(runtime="openvino-student")
    assert policy.model.cfg.input_pool == 2 and policy.threshold == pytest.approx(0.701, abs=1e-3)
    # auto picks it without bfloat16 units (README: 4.2-8.8 ms p50 on the AMD EPYC); with them the teacher.
    runtime, why = resolve_runtime("auto")
    assert runtime == ("openvino-bf16" if bf16_units() else "openvino-student")
    assert bf16_units() or "the student distilled from this checkpoint" in why
    # On real approach frames it decides as the teacher does.
    for target, along, prompt, expected in APPROACH_CASES:
        frame, _ = approach_scene.frame_at(target, along)
        assert policy.act(frame, prompt).command == shipped_policy.act(frame, prompt).command == expected


def test_auto_is_the_student_without_bfloat16_units_and_never_for_another_teacher(pair, monkeypatch):
    from dronevla_cli.vla import runtime as rt

    teacher, _ = pair
    monkeypatch.setattr(rt, "cpu_flags", lambda: {"avx2", "fma"})  # the AMD EPYC: no bfloat16 units
    runtime, why = rt.resolve_runtime("auto")
    assert runtime == "openvino-student" and "has no bfloat16 units" in why
    monkeypatch.setattr(rt, "cpu_flags", lambda: {"avx512f", "amx_bf16", "amx_tile"})
    assert rt.resolve_runtime("auto")[0] == "openvino-bf16"  # the teacher itself, in bfloat16
    monkeypatch.setattr(rt, "cpu_flags", lambda: {"avx2", "fma"})
    runtime, why = rt.resolve_runtime("auto", teacher)  # the shipped student is not this teacher's
    assert runtime == "torch" and "no student: " in why and "distilled from another checkpoint" in why
