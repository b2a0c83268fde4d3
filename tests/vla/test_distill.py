"""The distilled student: a 2 x 2 block mean before the stem, positions resized, the teacher's answers."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import torch

from dronevla_cli.vla.configuration_tinyvla import TinyVLAConfig
from dronevla_cli.vla.tinyvla import TinyVLA

SMALL = {"patch_size": 32, "vision_dim": 64, "vision_heads": 2, "vision_layers": 1, "text_dim": 64,
         "text_heads": 2, "text_layers": 1, "head_hidden": 64}  # fmt: skip


def test_input_pool_sees_the_2x2_block_means_of_the_image():
    torch.manual_seed(0)
    student = TinyVLA(TinyVLAConfig(input_pool=2)).eval()
    assert student.vision.pos.shape[1] == 7 * 7 + 1  # 49 patches over the 112 x 112 view
    plain = TinyVLA(TinyVLAConfig(image_size=112)).eval()
    plain.load_state_dict(student.state_dict())
    x = torch.rand(2, 3, 224, 224)
    means = x.reshape(2, 3, 112, 2, 112, 2).mean((3, 5))  # each pixel of the view: a 2 x 2 block's mean
    with torch.inference_mode():
        assert torch.allclose(student.vision(x), plain.vision(means), atol=1e-5)
        # ... and not the image's top-left pixel of each block (what a plain stride-2 subsample sees).
        assert not torch.allclose(student.vision(x), plain.vision(x[:, :, ::2, ::2]), atol=1e-3)


def test_the_size_must_divide_into_pooled_patches():
    with pytest.raises(ValueError, match="multiple of input_pool x patch_size"):
        TinyVLAConfig(image_size=224, input_pool=3)
    assert TinyVLAConfig(input_pool=2).grid == 7 and TinyVLAConfig().grid == 14


def test_positions_are_resized_by_block_means_and_the_class_token_kept():
    from dronevla_cli.vla.distill import resize_positions

    teacher = TinyVLA(TinyVLAConfig())
    state = resize_positions(teacher.state_dict(), 7)
    pos, old = state["vision.pos"], teacher.vision.pos.detach()
    assert pos.shape == (1, 50, 192)
    assert torch.equal(pos[0, 0], old[0, 0])
    grid = old[0, 1:].reshape(14, 14, 192)
    # Student patch (row 2, column 5) covers teacher patches rows 4-5, columns 10-11.
    assert torch.allclose(pos[0, 1 + 2 * 7 + 5], grid[4:6, 10:12].reshape(4, 192).mean(0), atol=1e-6)
    TinyVLA(TinyVLAConfig(input_pool=2)).load_state_dict(state)  # every other tensor fits as it is
    assert resize_positions(state, 7) is state  # already that size: unchanged


def test_the_distillation_loss_is_zero_against_the_teachers_own_answers(tiny_dataset, tmp_path):
    from dronevla_cli.vla.checkpoint import save_checkpoint
    from dronevla_cli.vla.dataset import load
    from dronevla_cli.vla.distill import Distiller
    from dronevla_cli.vla.tokenizer import ByteTokenizer
    from dronevla_cli.vla.train import batches

    torch.manual_seed(0)
    teacher = TinyVLA(TinyVLAConfig(**SMALL)).eval()
    path = save_checkpoint(teacher, tmp_path / "teacher.safetensors")
    data = load(tiny_dataset)
    distill = Distiller(path, data["images"], None, temperature=2.0, log=lambda s: None)
    ids, mask = ByteTokenizer(64).encode(data["prompts"])
    x, i, m, _, j = next(batches(data["images"], ids, mask, data["labels"], np.arange(16), 16))
    with torch.inference_mode():
        own = teacher(x, i, m)
        assert float(distill.loss(own, i, m, j)) == pytest.approx(0.0, abs=1e-6)
        # A student that answers otherwise is charged: the loss sees the difference.
        assert float(distill.loss(own + torch.tensor([3.0, -3.0]), i, m, j)) > 0.5


def test_a_student_is_distilled_from_its_teacher_and_keeps_its_text_encoder(tiny_dataset, tmp_path):
    from safetensors import safe_open

    from dronevla_cli.vla.checkpoint import load_checkpoint
    from dronevla_cli.vla.dataset import load
    from dronevla_cli.vla.distill import Distiller
    from dronevla_cli.vla.tokenizer import ByteTokenizer
    from dronevla_cli.vla.train import TrainConfig, batches, train

    data = load(tiny_dataset)
    data["path"] = str(tiny_dataset)
    first = TrainConfig(epochs=2, batch_size=32, lr=2e-3, warmup_frac=0.0, val_fraction=0.0, threads=1,
                        model={**SMALL, "patch_size": 16})  # fmt: skip
    train(data, first, tmp_path / "teacher", log=lambda s: None)
    teacher_path = tmp_path / "teacher" / "best.safetensors"

    def student(weight: float, out: str) -> dict:
        cfg = TrainConfig(epochs=3, batch_size=32, lr=2e-3, warmup_frac=0.0, val_fraction=0.0, threads=1,
                          init=str(teacher_path), teacher=str(teacher_path) if weight else None,
                          distill_weight=weight, freeze_text=True,
                          model={**SMALL, "patch_size": 16, "input_pool": 2})  # fmt: skip
        return train(data, cfg, tmp_path / out, log=lambda s: None)

    record = student(1.0, "student")
    student(0.0, "labels_only")
    assert all("aux_distill_loss" in e for e in record["epochs"])
    # Taught by the teacher's answers, the student gives them far more nearly than one taught by labels.
    distill = Distiller(teacher_path, data["images"], None, temperature=2.0, log=lambda s: None)
    ids, mask = ByteTokenizer(64).encode(data["prompts"])

    def gap(path) -> float:
        model, _ = load_checkpoint(path)
        with torch.inference_mode():
            return float(np.mean([float(distill.loss(model(x, i, m), i, m, j))
                                  for x, i, m, _, j in batches(data["images"], ids, mask, data["labels"],
                                                               np.arange(len(ids)), 32)]))  # fmt: skip

    taught, by_labels = tmp_path / "student", tmp_path / "labels_only"
    assert gap(taught / "best.safetensors") < 0.05 * gap(by_labels / "best.safetensors")  # measured 0.0016x
    student, meta = load_checkpoint(tmp_path / "student" / "best.safetensors")
    teacher, _ = load_checkpoint(teacher_path)
    assert student.cfg.input_pool == 2 and student.vision.pos.shape[1] == 7 * 7 + 1
    for name, w in teacher.text.state_dict().items():  # frozen: the teacher's prompt latents exactly
        assert torch.equal(student.text.state_dict()[name], w), name
    assert not torch.equal(student.vision.encoder.layers[0].linear1.weight,
                           teacher.vision.encoder.layers[0].linear1.weight)  # fmt: skip
    with safe_open(str(tmp_path / "student" / "tinyvla.safetensors"), framework="np") as f:
        header = f.metadata()["train"]
    rec = json.loads(header)
    assert rec["config"]["teacher"] == "best.safetensors"
    assert rec["config"]["teacher_sha256"] == hashlib.sha256(teacher_path.read_bytes()).hexdigest()
    assert str(tmp_path) not in header


def test_shipped_names_the_packages_checkpoint_as_start_and_teacher():
    from dronevla_cli.resources import resolve_shipped
    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT
    from dronevla_cli.vla.train import TrainConfig, load_train_config

    cfg = load_train_config(resolve_shipped("config/vla/train_student.yaml"))
    assert cfg.init == cfg.teacher == str(SHIPPED_CHECKPOINT) and cfg.model["input_pool"] == 2
    assert TrainConfig(init="runs/a/best.safetensors").init == "runs/a/best.safetensors"
