"""The int8 grasp frame: decides as float32 on real approach frames, is tied to its checkpoint, is what
`auto` picks, and is never calibrated on a held-out seed."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from dronevla_cli.vla.int8 import SHIPPED_INT8, Int8ModelError, check_int8_model, float_nodes
from tests.vla.approach_cases import APPROACH_CASES

CASES = APPROACH_CASES


@pytest.fixture(scope="module")
def int8_policy():
    from dronevla_cli.vla.policy import TinyVLAGraspPolicy

    return TinyVLAGraspPolicy(runtime="onnx-int8")


def test_int8_decides_as_float32_on_approach_frames(approach_scene, shipped_policy, int8_policy):
    for target, along, prompt, expected in CASES:
        frame, _ = approach_scene.frame_at(target, along)
        a, b = shipped_policy.act(frame, prompt), int8_policy.act(frame, prompt)
        assert b.command == a.command == expected, (target, along, prompt)
        # On 2,560 held-out frames (seeds 1, 2) the largest P(close) gap measured 0.13.
        assert abs(a.details["vla_p_close"] - b.details["vla_p_close"]) < 0.15


def test_auto_is_the_int8_frame_without_bfloat16_units_or_a_student_and_torch_for_another_checkpoint(
    tmp_path, shipped_policy, monkeypatch
):
    from dronevla_cli.vla import runtime as rt
    from dronevla_cli.vla.checkpoint import save_checkpoint

    monkeypatch.setattr(rt, "cpu_flags", lambda: {"avx2", "avx512f", "avx512_vnni"})  # no bf16 units
    monkeypatch.setattr(rt, "student_unusable", lambda checkpoint: "openvino is not installed")
    runtime, why = rt.resolve_runtime("auto")
    assert runtime == "onnx-int8" and "has no bfloat16 units; no student: openvino is not installed" in why
    assert rt.resolve_runtime("torch") == ("torch", "named in the config")
    other = save_checkpoint(shipped_policy.model, tmp_path / "other.safetensors")  # another file
    runtime, why = rt.resolve_runtime("auto", other)
    assert runtime == "torch" and "was not quantised from" in why
    with pytest.raises(Int8ModelError, match="vla quantize"):
        check_int8_model(SHIPPED_INT8, other)
    with pytest.raises(Int8ModelError, match="no int8 frame model"):
        check_int8_model(tmp_path / "missing.onnx", other)


def test_attention_products_and_the_head_stay_float(tmp_path, shipped_policy):
    from dronevla_cli.vla.int8 import export_frame_onnx

    names = float_nodes(export_frame_onnx(shipped_policy.model, tmp_path / "frame.onnx"))
    assert sum("self_attn/MatMul" in n for n in names) == 2 * 6  # Q K^T and A V in each of 6 layers
    assert any(n.startswith("/head/") for n in names)
    assert not any("linear1" in n or "patch" in n for n in names)


def test_quantize_refuses_held_out_seeds_and_writes_a_stamped_model(tmp_path, tiny_dataset):
    from dronevla_cli.cli import app

    runner = CliRunner()
    held = tmp_path / "held"
    held.mkdir()
    (held / "meta").mkdir()
    info = json.loads((tiny_dataset / "meta" / "info.json").read_text())
    info["dronevla"]["seed"] = 2
    (held / "meta" / "info.json").write_text(json.dumps(info))
    r = runner.invoke(app, ["vla", "quantize", "--data", str(held), "--out", str(tmp_path / "x.onnx")])
    assert r.exit_code == 2 and "held-out seed" in r.stderr
    out = tmp_path / "q.onnx"
    args = ["vla", "quantize", "--data", str(tiny_dataset), "--out", str(out), "--frames", "16"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.stderr
    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT
    from dronevla_cli.vla.int8 import OnnxFrame

    check_int8_model(out, SHIPPED_CHECKPOINT)
    logits = OnnxFrame(out)(np.zeros((1, 3, 224, 224), np.float32), np.zeros((1, 256), np.float32))
    assert logits.shape == (1, 2) and np.isfinite(logits).all()
