"""The shipped TinyVLA on real sim frames: decisions, unknown words, the geometric veto, ONNX, the worker."""

from __future__ import annotations

import math
import threading
import time

import pytest

from dronevla_cli.types import GripperCommand
from tests.vla.approach_cases import APPROACH_CASES

# (target, along_m, prompt, expected): the gripper on the approach line, the target ahead by along_m.
CASES = APPROACH_CASES


def test_shipped_checkpoint_is_fp16_and_records_its_training(shipped_policy):
    from safetensors import safe_open

    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT

    with safe_open(str(SHIPPED_CHECKPOINT), framework="pt") as f:
        assert f.get_tensor("head.mlp.0.weight").dtype.itemsize == 2
    train = shipped_policy.meta["train"]
    assert train["scene_seeds"] and train["epochs"]


@pytest.mark.parametrize(("target", "along", "prompt", "expected"), CASES)
def test_shipped_checkpoint_classifies_sim_frames(
    approach_scene, shipped_policy, target, along, prompt, expected
):
    frame, margin = approach_scene.frame_at(target, along)
    if target.replace("_", " ") in prompt:  # the ground truth agrees with the expected answer
        assert margin >= 0.01 if expected == GripperCommand.CLOSE else margin < 0
    action = shipped_policy.act(frame, prompt)
    assert action.command == expected, action.reason
    assert 0.9 <= action.confidence <= 1.0  # no doubt either way, on these clear-cut frames


def test_another_objects_name_does_not_close_on_the_object_in_the_zone(approach_scene, shipped_policy):
    from dronevla_cli.vla.preprocess import to_model_image

    frame, margin = approach_scene.frame_at("red_cup", 0.0)
    image = to_model_image(frame.rgb)
    assert margin >= 0.01 and shipped_policy.p_close(image, "the red cup") >= 0.99
    # The screwdriver stands in view far behind: stage 4 gave it P(close) 0.66, just under its
    # threshold; stage 5, trained with prompt swaps (the same frames under another object's name), 0.004.
    for prompt in ("the screwdriver", "the green cup", "the apple", "the banana", "the white mug"):
        assert shipped_policy.p_close(image, prompt) < 0.1, prompt


def test_unknown_words_do_not_crash(approach_scene, shipped_policy):
    frame, _ = approach_scene.frame_at("red_cup", 0.2)
    for prompt in ("bring me the flibbertigibbet", "Хочу красную чашку 🚁", "", "x" * 500):
        action = shipped_policy.act(frame, prompt)
        assert action.command in (GripperCommand.OPEN, GripperCommand.CLOSE)
        assert math.isfinite(action.confidence)


def test_geometry_vetoes_a_close_it_finds_impossible(approach_scene):
    from dronevla_cli.geometry import camera_mount_transform
    from dronevla_cli.vla.geometric import GeometricGraspPolicy
    from dronevla_cli.vla.policy import CheckedGraspPolicy, TinyVLAGraspPolicy

    p = approach_scene.platform
    mount = p.camera.mount
    T_body_cam = camera_mount_transform(mount.offset_m, math.radians(mount.pitch_down_deg))  # noqa: N806
    geo = GeometricGraspPolicy(p.gripper, T_body_cam, margin_m=0.0)
    # The shipped model with a threshold it always passes: a policy that closes on every frame.
    eager = CheckedGraspPolicy(TinyVLAGraspPolicy(threshold=1e-9), geo)
    far, _ = approach_scene.frame_at("red_cup", 0.15)
    vetoed = eager.act(far, "red cup", detection=approach_scene.detection(far, "red_cup"))
    assert vetoed.command == GripperCommand.OPEN and vetoed.details["veto"] is True
    assert vetoed.details["vla_command"] == "close" and vetoed.details["geometric_command"] == "open"
    near, margin = approach_scene.frame_at("red_cup", 0.0)
    assert margin > 0
    kept = eager.act(near, "red cup", detection=approach_scene.detection(near, "red_cup"))
    assert kept.command == GripperCommand.CLOSE and kept.details["veto"] is False


def test_onnx_export_matches_torch(shipped_onnx, approach_scene, shipped_policy):
    from dronevla_cli.vla.onnx_export import ONNX_ATOL, parity
    from dronevla_cli.vla.policy import TinyVLAGraspPolicy

    path = shipped_onnx
    assert parity(shipped_policy.model, path) < ONNX_ATOL
    onnx_policy = TinyVLAGraspPolicy(runtime="onnx", onnx_path=path)
    for along in (0.15, 0.0):
        frame, _ = approach_scene.frame_at("red_cup", along)
        a, b = shipped_policy.act(frame, "red cup"), onnx_policy.act(frame, "red cup")
        assert a.command == b.command
        assert abs(a.details["vla_p_close"] - b.details["vla_p_close"]) < 1e-4


def test_bf16_runtime_decides_as_float32_and_runs_on_the_worker(approach_scene, shipped_policy):
    from dronevla_cli.vla.policy import AsyncGraspPolicy, TinyVLAGraspPolicy

    fast = TinyVLAGraspPolicy(runtime="torch-bf16")  # compiles a bfloat16 copy now
    for target, along, prompt, expected in CASES:
        frame, _ = approach_scene.frame_at(target, along)
        a, b = shipped_policy.act(frame, prompt), fast.act(frame, prompt)
        assert b.command == a.command == expected, (target, along, prompt)
        # On 5,120 held-out frames the largest gap was 0.037 (2 decisions of 5,120 differed).
        assert abs(a.details["vla_p_close"] - b.details["vla_p_close"]) < 0.05
    frame, _ = approach_scene.frame_at("red_cup", 0.0)
    live = AsyncGraspPolicy(fast, max_age_s=1.0)  # compiled code called from the worker thread
    try:
        deadline = time.monotonic() + 10.0
        while "no fresh" in (a := live.act(frame, "red cup")).reason:
            assert time.monotonic() < deadline, "the compiled model on the worker never answered"
            time.sleep(0.01)
        assert a.command == GripperCommand.CLOSE
    finally:
        assert live.close(timeout_s=2.0)
    with pytest.raises(ValueError, match="torch-bf16"):
        TinyVLAGraspPolicy(runtime="tensorrt")
    # The bench's bf16 row, on this compiled frame: timed, and the same model (logits close).
    import torch

    from dronevla_cli.vla.bench import bf16_frame

    model = shipped_policy.model
    x = torch.rand(1, 3, 224, 224)
    with torch.inference_mode():
        latent = model.text(*(torch.from_numpy(a) for a in shipped_policy.tokenizer.encode(["red cup"])))
    row = bf16_frame(model, x, latent, n=10, frame=fast._compiled)
    assert 0 < row["torch_bf16_frame_p50_ms"] <= row["torch_bf16_frame_p99_ms"]
    assert row["torch_bf16_logit_gap"] < 0.25


class _Gate:
    """A grasp policy that decides only when the test lets it: the worker's slow inference, made explicit."""

    def __init__(self):
        self.go = threading.Event()

    def act(self, frame, prompt, detection=None):
        from dronevla_cli.types import GraspAction

        if not self.go.wait(timeout=5.0):
            raise TimeoutError("the test never released the gate")
        return GraspAction(GripperCommand.CLOSE, 0.9, "gate")


def test_async_worker_never_blocks_the_caller_and_stops_on_time(approach_scene, shipped_policy):
    from dronevla_cli.vla.policy import AsyncGraspPolicy

    frame, _ = approach_scene.frame_at("red_cup", 0.0)
    gate = _Gate()
    live = AsyncGraspPolicy(gate, max_age_s=1.0)
    try:
        t0 = time.perf_counter()
        first = live.act(frame, "red cup")
        assert time.perf_counter() - t0 < 0.05  # the worker is stuck; the caller is not
        assert first.command == GripperCommand.OPEN and "no fresh" in first.reason
        gate.go.set()
        deadline = time.monotonic() + 5.0
        while live.act(frame, "red cup").command != GripperCommand.CLOSE:
            assert time.monotonic() < deadline, "the worker never delivered a decision"
            time.sleep(0.01)
        assert live.act(frame, "red cup").details["decided_on_frame_t"] == frame.t
    finally:
        assert live.close(timeout_s=2.0)
    real = AsyncGraspPolicy(shipped_policy, max_age_s=1.0)
    try:
        deadline = time.monotonic() + 10.0
        while "no fresh" in (a := real.act(frame, "red cup")).reason:
            assert time.monotonic() < deadline, "TinyVLA on the worker never answered"
            time.sleep(0.01)
        assert a.command == shipped_policy.act(frame, "red cup").command
    finally:
        assert real.close(timeout_s=2.0)


class _Scripted:
    """A grasp policy that answers from a script, one command per call."""

    def __init__(self, commands):
        self.commands = list(commands)

    def act(self, frame, prompt, detection=None):
        from dronevla_cli.types import GraspAction

        return GraspAction(self.commands.pop(0), 0.9, "scripted")


def test_a_close_stands_only_after_consecutive_close_frames(approach_scene):
    from dataclasses import replace

    from dronevla_cli.vla.policy import ConfirmedGraspPolicy

    frame, _ = approach_scene.frame_at("red_cup", 0.0)
    at = [replace(frame, t=t) for t in (0.0, 0.067, 0.133, 0.2, 0.267, 2.0, 2.067)]
    c, o = GripperCommand.CLOSE, GripperCommand.OPEN
    confirmed = ConfirmedGraspPolicy(_Scripted([c, o, c, c, c, c, c]), frames=2)
    got = [confirmed.act(f, "red cup").command for f in at]
    # A lone Close is held back; the second in a row stands; a gap (a retry) starts the count again.
    assert got == [o, o, o, c, c, o, c]
    fresh = ConfirmedGraspPolicy(_Scripted([c, c]), frames=2)
    assert [fresh.act(at[0], "red cup").command, fresh.act(at[1], "the banana").command] == [o, o]
    with pytest.raises(ValueError):
        ConfirmedGraspPolicy(_Scripted([]), frames=0)


def test_vla_only_lets_the_model_decide_and_logs_what_geometry_would_say(approach_scene, shipped_policy):
    import copy

    from dronevla_cli.geometry import camera_mount_transform
    from dronevla_cli.vla.geometric import GeometricGraspPolicy
    from dronevla_cli.vla.policy import CheckedGraspPolicy

    p = approach_scene.platform
    mount = p.camera.mount
    T_body_cam = camera_mount_transform(mount.offset_m, math.radians(mount.pitch_down_deg))  # noqa: N806
    geo = GeometricGraspPolicy(p.gripper, T_body_cam, margin_m=0.0)
    eager, never = copy.copy(shipped_policy), copy.copy(shipped_policy)  # the same model, other thresholds
    eager.threshold, never.threshold = 1e-9, 1.0 + 1e-9
    far, _ = approach_scene.frame_at("red_cup", 0.15)
    kept = CheckedGraspPolicy(eager, geo, veto=False).act(far, "red cup",
                                                          detection=approach_scene.detection(far, "red_cup"))
    # The Close geometry finds impossible stands: only the model decides; geometry's view is recorded.
    assert kept.command == GripperCommand.CLOSE and kept.details["veto"] is False
    assert kept.details["geometric_command"] == "open" and kept.details["vla_command"] == "close"
    near, margin = approach_scene.frame_at("red_cup", 0.0)
    assert margin > 0
    held = CheckedGraspPolicy(never, geo, veto=False).act(near, "red cup",
                                                          detection=approach_scene.detection(near, "red_cup"))
    # An Open frame is judged by geometry too (with the veto on, only Closes are).
    assert held.command == GripperCommand.OPEN and held.details["geometric_command"] == "close"
    assert "geometric_command" not in CheckedGraspPolicy(never, geo).act(
        near, "red cup", detection=approach_scene.detection(near, "red_cup")).details


def test_policy_choices_map_onto_the_config():
    from dronevla_cli.config import GeometricGraspPolicyConfig, VlaGraspPolicyConfig
    from dronevla_cli.vla.factory import POLICY_CHOICES, choose_policy, policy_name

    cfg = VlaGraspPolicyConfig(threshold=0.4)
    only = choose_policy(cfg, "vla-only")
    assert (only.type, only.veto, only.threshold) == ("vla", False, 0.4)
    assert choose_policy(only, "vla").veto is True  # "vla": checked by geometry, whatever the config said
    assert [policy_name(choose_policy(cfg, c)) for c in POLICY_CHOICES] == list(POLICY_CHOICES)
    # from the geometric config (another class of the union): TinyVLA's defaults, and back
    geometric = choose_policy(cfg, "geometric")
    assert isinstance(geometric, GeometricGraspPolicyConfig)
    assert isinstance(choose_policy(geometric, "vla-only"), VlaGraspPolicyConfig)
    with pytest.raises(ValueError, match="vla-only"):
        choose_policy(cfg, "vla_only")
