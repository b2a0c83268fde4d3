"""`dronevla vla ...` and the mission-facing parts: exit codes, JSON keys, the first-close metric."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.record.metrics import TRUTH_GRASP, MissionMetrics

runner = CliRunner()


def test_eval_json_reports_the_required_keys(tiny_dataset):
    r = runner.invoke(app, ["vla", "eval", "--data", str(tiny_dataset), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    for key in ("accuracy", "precision_close", "recall_close", "frames", "episodes", "confusion"):
        assert key in out
    assert out["frames"] == 64 and out["episodes"] == 4
    c = out["confusion"]
    assert sum(c["true_close"].values()) + sum(c["true_open"].values()) == 64
    assert out["scene_seeds_shared_with_training"] == 0
    # Every frame falls in exactly one band of distance from the zone's edge (and the 2 cm band sums some).
    bands = {k: v for k, v in out["by_margin"].items() if k != "within 2 cm of the edge"}
    assert sum(v["frames"] for v in bands.values()) == 64
    assert out["always_open_accuracy"] == pytest.approx(1 - out["close_frames"] / 64)
    assert out["split"] == "not frozen"
    assert all(0.0 <= v["accuracy"] <= 1.0 for v in out["by_margin"].values())
    # The same frames one at a time through the flight policy on onnxruntime: the same decisions.
    r = runner.invoke(app, ["vla", "eval", "--data", str(tiny_dataset), "--json", "--runtime", "onnx"])
    assert r.exit_code == 0, r.output
    onnx = json.loads(r.stdout)
    assert onnx["runtime"] == "onnx" and onnx["confusion"] == c and onnx["accuracy"] == out["accuracy"]
    r = runner.invoke(app, ["vla", "eval", "--data", str(tiny_dataset), "--runtime", "tensorrt"])
    assert r.exit_code == 2 and "unknown runtime" in r.stderr


def test_bench_json_has_latencies_device_and_params(shipped_onnx, tiny_dataset):
    r = runner.invoke(
        app, ["vla", "bench", "--json", "--iters", "10", "--batch-sizes", "1", "--onnx", str(shipped_onnx),
              "--no-bf16", "--data", str(tiny_dataset)]  # bf16: test_policy's test compiles the model once
    )
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    for key in ("torch_p50_ms", "torch_p99_ms", "onnx_p50_ms", "onnx_p99_ms", "device"):
        assert out[key]
    assert set(out["params"]) == {"vision", "text", "head", "total"}
    assert out["torch_p50_ms"] <= out["torch_p99_ms"]
    assert 0 < out["torch_frame_p50_ms"] <= out["torch_frame_p99_ms"]
    assert "torch_bf16_frame_p50_ms" not in out
    # Every runtime through the flight policy, with its accuracy; the CPU's default named.
    from dronevla_cli.vla.runtime import resolve_runtime
    from dronevla_cli.vla.student import SHIPPED_STUDENT

    student = {"openvino-student"} if SHIPPED_STUDENT.is_file() else set()
    assert set(out["runtimes"]) == {"torch", "onnx", "onnx-int8", "openvino-bf16"} | student
    assert out["skipped_runtimes"] == {"torch-bf16": "--no-bf16"}
    assert out["default_runtime"] == resolve_runtime("auto")[0] and out["default_frame_p50_ms"] > 0
    assert out["cpu"] and out["bf16_units"] == bool(out["bf16_flags"])
    for row in out["runtimes"].values():
        assert 0 < row["frame_p50_ms"] <= row["frame_p99_ms"] and row["frames"] == 64
        assert 0 < row["frame_cpu_p50_ms"] < 4 * row["frame_p50_ms"]  # one thread: CPU time ~ wall time
        assert 0.9 <= row["accuracy"] <= 1.0
    assert abs(out["runtimes"]["onnx"]["accuracy"] - out["runtimes"]["torch"]["accuracy"]) < 1e-9


def test_bad_input_is_one_message_and_exit_2(tmp_path):
    r = runner.invoke(app, ["vla", "eval", "--data", str(tmp_path)])
    assert r.exit_code == 2 and "not a dataset folder" in r.stderr
    bogus = tmp_path / "x.safetensors"
    bogus.write_bytes(b"not a checkpoint")
    r = runner.invoke(app, ["vla", "export", "--onnx", str(tmp_path / "m.onnx"), "--checkpoint", str(bogus)])
    assert r.exit_code == 2 and "safetensors" in r.stderr
    r = runner.invoke(app, ["run", "bring me the red cup", "--policy", "magic"])
    assert r.exit_code == 2 and "unknown grasp policy" in r.stderr
    r = runner.invoke(app, ["vla", "dataset", "--out", str(tmp_path / "d"), "--edge-share", "1.5"])
    assert r.exit_code == 2 and "edge-share" in r.stderr and not (tmp_path / "d").exists()
    r = runner.invoke(app, ["vla", "dataset", "--out", str(tmp_path / "d"), "--kinds", "offset=1,nearmiss=2"])
    assert r.exit_code == 2 and "nearmiss" in r.stderr and not (tmp_path / "d").exists()


def test_first_close_metric_counts_the_first_close_only():
    m = MissionMetrics()
    m.on_message(TRUTH_GRASP, {"command": "open", "vla_command": "close", "veto": True, "in_zone": False})
    m.on_message(TRUTH_GRASP, {"command": "close", "vla_command": "close", "veto": False, "in_zone": True})
    m.on_message(TRUTH_GRASP, {"command": "close", "vla_command": "close", "veto": False, "in_zone": False})
    d = m.as_dict()
    assert d["first_close_in_zone"] is True and d["first_vla_close_in_zone"] is False
    assert d["grasp_vetoes"] == 1
    assert MissionMetrics().as_dict()["first_close_in_zone"] is None


def test_an_unknown_policy_or_world_for_eval_is_one_usage_error(tmp_path):
    r = runner.invoke(app, ["eval", "--trials", "1", "--policy", "vla_only"])
    assert r.exit_code == 2 and "vla, vla-only, geometric" in r.stderr
    r = runner.invoke(app, ["eval", "--trials", "1", "--world", str(tmp_path / "none.yaml")])
    assert r.exit_code == 2 and "none.yaml" in r.stderr and "Traceback" not in r.output
