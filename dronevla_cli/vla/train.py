"""Train TinyVLA on a dataset folder from `dronevla vla dataset`.

    dronevla vla train --data data/grasp --out runs/tinyvla [--config config/vla/train.yaml]

AdamW with linear warm-up and cosine decay, cross-entropy over {Open, Close}, a validation split by
episode, every seed fixed. `aux_margin_weight` and `aux_identity_weight` add the losses of linear
probes on the latents (`probes.py`: the capture-zone margin and which object is named and which is
approached, from the sim's ground truth); they train the encoders far faster than the label alone
and never ship. `prompt_swap` trains that share of the Close frames a second time with a prompt
naming another object, labelled Open (`with_prompt_swaps`). `precision: bf16` runs forward and
backward under CPU autocast (about 1.4x faster on CPUs with AMX / AVX-512 BF16); weights and
optimiser stay float32.
`teacher` distils a checkpoint into the model trained here (`distill.py`: the 112 x 112 student).
Writes `last.safetensors` every epoch, `best.safetensors` on the best validation accuracy, and
`tinyvla.safetensors` (fp16, the shippable form) of the best at the end.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from dronevla_cli.config import load_yaml_model
from dronevla_cli.resources import resolve_shipped, train_config_path
from dronevla_cli.vla.configuration_tinyvla import TinyVLAConfig

DEFAULT_TRAIN_CONFIG = train_config_path()


class TrainConfig(BaseModel):
    """Training hyper-parameters (config/vla/train.yaml); `model` overrides TinyVLAConfig fields."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    seed: int = 0
    epochs: int = Field(3, gt=0)
    batch_size: int = Field(32, gt=0)
    lr: float = Field(5e-4, gt=0)
    weight_decay: float = Field(0.05, ge=0)
    warmup_frac: float = Field(0.05, ge=0, lt=1)
    val_fraction: float = Field(0.1, ge=0, lt=1)
    threads: int = Field(2, gt=0)
    max_steps: int | None = Field(None, gt=0)  # stop early (tests, quick checks)
    log_every: int = Field(50, gt=0)  # a log line every this many steps (progress where no bar shows)
    # Start from this checkpoint's weights (a second stage; `shipped`: the package's); `model` must match
    # it, but for `input_pool` (a student starts from its teacher).
    init: str | None = None
    precision: Literal["fp32", "bf16"] = "fp32"  # bf16: CPU autocast for forward and backward
    aux_margin_weight: float = Field(0.0, ge=0)  # weight of the margin-regression probes (0: off)
    aux_identity_weight: float = Field(0.0, ge=0)  # weight of the object-identity probes (0: off)
    aux_margin_clip_m: tuple[float, float] = (-0.06, 0.04)  # margins are clipped to this range first
    prompt_swap: float = Field(0.0, ge=0, le=1)  # share of Close frames trained again naming another object
    # The student (`distill.py`): `teacher` is the checkpoint it stands in for (recorded by name and
    # sha256); with `distill_weight` > 0 it also learns the teacher's softened {Open, Close}
    # probabilities with that share of the loss (the rest is the label's cross-entropy).
    teacher: str | None = None
    distill_weight: float = Field(0.0, ge=0, le=1)
    distill_temperature: float = Field(2.0, gt=0)
    freeze_text: bool = False  # keep the text encoder as `init` had it (the teacher's prompt latents)
    model: dict = {}

    @field_validator("init", "teacher")
    @classmethod
    def _shipped(cls, path: str | None) -> str | None:
        """`shipped` names the checkpoint in the package (the student's teacher and start)."""
        if path == SHIPPED:
            from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT

            return str(SHIPPED_CHECKPOINT)
        return path


SHIPPED = "shipped"  # `init` / `teacher`: the checkpoint shipped in the package


def load_train_config(path: Path | None) -> TrainConfig:
    return load_yaml_model(resolve_shipped(path) if path else DEFAULT_TRAIN_CONFIG, TrainConfig)


def batches(images: np.ndarray, ids: np.ndarray, mask: np.ndarray, labels: np.ndarray, idx: np.ndarray,
            batch_size: int, image_of: np.ndarray | None = None):  # fmt: skip
    """Torch batches (images in [0, 1] NCHW, ids, mask, labels, frame indices) over `idx`, prompts cut to
    the longest. `image_of`: the image row of each frame, where frames share images (prompt swaps)."""
    import torch

    for i in range(0, len(idx), batch_size):
        j = idx[i : i + batch_size]
        n_tok = int(mask[j].sum(1).max())
        rows = j if image_of is None else image_of[j]
        x = torch.from_numpy(images[rows]).permute(0, 3, 1, 2).float().div_(255.0)
        yield (x, torch.from_numpy(ids[j, :n_tok]), torch.from_numpy(mask[j, :n_tok]),
               torch.from_numpy(labels[j]), j)  # fmt: skip


def predict_proba(model, images: np.ndarray, prompts: list[str], batch_size: int = 64) -> np.ndarray:
    """P(Close) for each (image (224, 224, 3) uint8, prompt) pair."""
    import torch

    from dronevla_cli.vla.tokenizer import ByteTokenizer

    ids, mask = ByteTokenizer(model.cfg.max_prompt_tokens).encode(prompts)
    out = []
    with torch.inference_mode():
        for x, i, m, _, _ in batches(images, ids, mask, np.zeros(len(images), dtype=np.int64),
                                     np.arange(len(images)), batch_size):  # fmt: skip
            out.append(torch.softmax(model(x, i, m), dim=-1)[:, 1].numpy())
    return np.concatenate(out) if out else np.zeros(0)


NEAR_OUTSIDE_M = 0.02  # validation frames with the target outside the zone by less than this ...
MAX_NEAR_FALSE_CLOSE = 0.04  # ... may be closed on at most this often at the calibrated threshold


def calibrate_threshold(p_close: np.ndarray, labels: np.ndarray,
                        margin_m: np.ndarray | None = None) -> tuple[float, float]:  # fmt: skip
    """(threshold on P(close), accuracy there) with the best accuracy on validation frames.

    With `margin_m`, only thresholds that close on at most MAX_NEAR_FALSE_CLOSE of the frames whose
    target is just outside the zone (by less than NEAR_OUTSIDE_M) are candidates: in flight the
    object slides in across that edge, and a Close a few millimetres early is the error that
    matters, while a Close a frame late costs nothing. Ties go to the highest threshold: of equally
    accurate rules, the one that closes least readily.
    """
    y = labels == 1
    candidates = np.unique(np.concatenate([[0.5], np.clip(p_close, 0.02, 0.999)]))
    acc = np.array([np.mean((p_close >= t) == y) for t in candidates])
    score = acc
    if margin_m is not None:
        near = (margin_m < 0) & (margin_m >= -NEAR_OUTSIDE_M)
        if near.any():
            early = np.array([np.mean(p_close[near] >= t) for t in candidates])
            score = np.where(early <= MAX_NEAR_FALSE_CLOSE, acc, -1.0)  # the highest, if none qualifies
    best = np.flatnonzero(score == score.max())[-1]
    return float(candidates[best]), float(acc[best])


def finish(model, record: dict, data: dict, val_idx: np.ndarray, out: Path) -> dict:
    """Calibrate the Close threshold on the validation split and write the shippable fp16 checkpoint."""
    from dronevla_cli.vla.checkpoint import save_checkpoint

    if len(val_idx):
        p = predict_proba(model, data["images"][val_idx], [data["prompts"][k] for k in val_idx])
        margin = data["margin_m"][val_idx] if "margin_m" in data else None
        record["threshold"], record["val_accuracy_at_threshold"] = calibrate_threshold(
            p, data["labels"][val_idx], margin
        )
    shipped = {k: v for k, v in record.items() if k != "losses"}
    save_checkpoint(model, Path(out) / "tinyvla.safetensors", shipped, fp16=True)
    return record


def validation_split(data: dict, cfg: TrainConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(train frame indices, validation frame indices): whole episodes, drawn from `rng`."""
    episodes = np.unique(data["episode_index"])
    val_eps = rng.choice(episodes, int(round(cfg.val_fraction * len(episodes))), replace=False)
    is_val = np.isin(data["episode_index"], val_eps)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


SWAPPED = "swapped"  # the kind of a frame added by `with_prompt_swaps`


def with_prompt_swaps(data: dict, idx: np.ndarray, share: float,
                      rng: np.random.Generator) -> tuple[dict, np.ndarray]:  # fmt: skip
    """Free hard negatives: `share` of the Close frames among `idx` whose prompt names the object
    approached come back once more with a prompt naming another object of the world, labelled Open.

    The image is the same, so only the name can tell the two apart: the grounding the `other`
    episodes teach, at the frames where a wrong Close matters. Returns (the data with those frames
    appended, their indices); an appended frame's image is `images[image_of[k]]`, its margin NaN (the
    named object's is not known) and its kind `swapped`. No image is copied.
    """
    from dronevla_cli.vla.prompts import phrase

    descriptions = data["info"]["dronevla"].get("descriptions") or {}
    if not descriptions:
        raise ValueError("prompt swaps need the dataset's object descriptions (meta/info.json)")
    labels, kinds = data["labels"], data["kind"]
    ok = [k for k in idx if labels[k] == 1 and kinds[k] != "occluded" and data["named"][k] is not None
          and data["named"][k] == data["target"][k]]  # fmt: skip
    picked = sorted(rng.choice(ok, int(round(share * len(ok))), replace=False)) if ok else []
    prompts, named = [], []
    for k in picked:
        others = sorted(o for o, d in descriptions.items() if o != data["target"][k] and d)
        if not others:
            raise ValueError("prompt swaps need a second object with a description of its own")
        other = others[int(rng.integers(len(others)))]
        prompts.append(phrase(rng, descriptions[other][int(rng.integers(len(descriptions[other])))]))
        named.append(other)
    picked = np.asarray(picked, dtype=np.int64)
    n = len(labels)
    out = dict(data)
    image_of = data.get("image_of", np.arange(n))
    out["image_of"] = np.concatenate([image_of, image_of[picked]])
    out["labels"] = np.concatenate([labels, np.zeros(len(picked), dtype=labels.dtype)])
    out["margin_m"] = np.concatenate([data["margin_m"], np.full(len(picked), np.nan, dtype=np.float32)])
    out["along_m"] = np.concatenate([data["along_m"], data["along_m"][picked]])
    out["episode_index"] = np.concatenate([data["episode_index"], data["episode_index"][picked]])
    out["prompts"] = list(data["prompts"]) + prompts
    out["named"] = list(data["named"]) + named
    out["target"] = list(data["target"]) + [data["target"][k] for k in picked]
    out["kind"] = list(kinds) + [SWAPPED] * len(picked)
    return out, np.arange(n, n + len(picked))


def _portable(path):
    """Folder names, not this machine's paths: a checkpoint's header says what, not where."""
    if path is None:
        return None
    return [Path(p).name for p in path] if isinstance(path, list) else Path(path).name


def _portable_config(cfg: TrainConfig) -> dict:
    """The config as recorded: `init` as the file's name and its sha256, which identify it anywhere."""
    import hashlib

    d = cfg.model_dump()
    for key in ("init", "teacher"):
        if d[key] is not None:
            d[f"{key}_sha256"] = hashlib.sha256(Path(d[key]).read_bytes()).hexdigest()
            d[key] = Path(d[key]).name
    return d


def train(data: dict, cfg: TrainConfig, out: Path, on_step: Callable[[int, int, float], None] | None = None,
          log: Callable[[str], None] = print) -> dict:  # fmt: skip
    """Train on `data` (from `dataset.load`), writing checkpoints to `out`; returns the training record."""
    import torch

    from dronevla_cli.vla.checkpoint import load_checkpoint, save_checkpoint
    from dronevla_cli.vla.tokenizer import ByteTokenizer

    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng(cfg.seed)
    model, init_train = _initial_model(cfg, log)
    data, train_idx, val_idx, swaps = _splits(data, cfg, rng, log)
    ids, mask = ByteTokenizer(model.cfg.max_prompt_tokens).encode(data["prompts"])
    steps_per_epoch = math.ceil(len(train_idx) / cfg.batch_size)
    total = (
        steps_per_epoch * cfg.epochs
        if cfg.max_steps is None
        else min(cfg.max_steps, steps_per_epoch * cfg.epochs)
    )
    probes = _probes(data, model.cfg, cfg)
    if cfg.freeze_text:
        model.text.requires_grad_(False)
    distill = None
    if cfg.teacher is not None and cfg.distill_weight > 0:
        from dronevla_cli.vla.distill import Distiller

        distill = Distiller(cfg.teacher, data["images"], data.get("image_of"), cfg.distill_temperature, log)
    opt, sched = _optimizer(model, probes, cfg, total)
    record = {"dataset": _portable(data.get("path")), "dataset_seed": data["info"]["dronevla"]["seed"],
              **_lineage(data, init_train), "train_frames": len(train_idx),
              "val_frames": len(val_idx), "prompt_swaps": len(swaps), "config": _portable_config(cfg),
              "epochs": []}  # fmt: skip
    best, step = -1.0, 0
    losses: list[float] = []
    aux_losses: list[dict] = []  # the probes' loss parts, per step
    out = Path(out)
    for epoch in range(cfg.epochs):
        model.train()
        order = rng.permutation(train_idx)
        for x, i, m, y, j in batches(data["images"], ids, mask, data["labels"], order, cfg.batch_size,
                                     data.get("image_of")):  # fmt: skip
            ce = _step(model, probes, opt, sched, cfg, (x, i, m, y, j), aux_losses, distill)
            step += 1
            losses.append(ce)  # the classifier's loss alone: comparable with or without the probe
            if on_step:
                on_step(step, total, losses[-1])
            if step % cfg.log_every == 0:
                log(
                    f"step {step}/{total}: loss {np.mean(losses[-cfg.log_every :]):.4f}, "
                    f"{time.perf_counter() - t0:.0f} s"
                )
            if step >= total:
                break
        recent = losses[-steps_per_epoch:], aux_losses[-steps_per_epoch:]
        score = _end_epoch(model, data, val_idx, record, epoch, cfg, recent, t0, log)
        record["wall_s"] = round(time.perf_counter() - t0, 1)
        save_checkpoint(model, out / "last.safetensors", record)
        if score >= best:
            best = score
            record["best_epoch"] = epoch + 1
            save_checkpoint(model, out / "best.safetensors", record)
        if step >= total:
            break
    record["losses"] = losses
    record["wall_s"] = round(time.perf_counter() - t0, 1)
    best_model, _ = load_checkpoint(out / "best.safetensors")
    return finish(best_model, record, data, val_idx, out)


def _lineage(data: dict, init_train: dict | None) -> dict:
    """`scene_seeds`: every scene behind the weights, the `init` checkpoint's (`init_train`: its training
    record) included, so the frozen-split check of a later stage's header covers the whole chain;
    `init_dataset_seed`: its dataset seeds."""
    scenes = set(data["info"]["dronevla"]["scene_seeds"])
    if init_train is None:
        return {"scene_seeds": sorted(scenes)}
    return {"scene_seeds": sorted(scenes | set(init_train.get("scene_seeds", []))),
            "init_dataset_seed": init_train.get("dataset_seed")}  # fmt: skip


def _initial_model(cfg: TrainConfig, log: Callable[[str], None]):
    """(a fresh TinyVLA of the config's size, None), or (the `init` checkpoint's weights, its training
    record): same size required."""
    from dronevla_cli.vla.tinyvla import TinyVLA

    model_cfg = TinyVLAConfig.from_dict({**TinyVLAConfig().to_dict(), **cfg.model})
    model = TinyVLA(model_cfg)
    if cfg.init is not None:
        from dataclasses import replace

        from dronevla_cli.vla.checkpoint import load_checkpoint
        from dronevla_cli.vla.distill import resize_positions

        start, start_meta = load_checkpoint(cfg.init)
        same = dict(input_pool=model_cfg.input_pool, text_encoder=model_cfg.text_encoder)
        if replace(start.cfg, **same) != model_cfg:
            raise ValueError(f"{cfg.init}: its model config differs from this training config's")
        # Another input_pool (the student from its teacher): the same weights, positions resized.
        state = resize_positions(start.state_dict(), model_cfg.grid)
        if start.cfg.text_encoder != model_cfg.text_encoder:  # a new text pathway: image and head kept
            state = {k: v for k, v in state.items() if not k.startswith("text.")}
            state |= {k: v for k, v in model.state_dict().items() if k.startswith("text.")}
            log(f"text encoder {start.cfg.text_encoder} -> {model_cfg.text_encoder}: a fresh text pathway")
        model.load_state_dict(state)
        log(f"starting from {cfg.init} (trained {start_meta['train'].get('wall_s')} s)")
        return model, start_meta["train"]
    return model, None


def _splits(data: dict, cfg: TrainConfig, rng: np.random.Generator, log: Callable[[str], None]):
    """(data, train indices, validation indices, prompt-swap indices); swaps join the training split."""
    train_idx, val_idx = validation_split(data, cfg, rng)
    swaps = np.zeros(0, dtype=np.int64)
    if cfg.prompt_swap > 0:  # on the training split only: validation stays the dataset as it is
        swap_rng = np.random.default_rng([cfg.seed, 1])  # its own stream: the batch order stays the same
        data, swaps = with_prompt_swaps(data, train_idx, cfg.prompt_swap, swap_rng)
        train_idx = np.concatenate([train_idx, swaps])
        log(f"prompt swaps: {len(swaps)} Close frames also trained as Open with another object named")
    return data, train_idx, val_idx, swaps


def _probes(data: dict, model_cfg: TinyVLAConfig, cfg: TrainConfig):
    """The auxiliary training probes (vla/probes.py) when the config weighs them, else None."""
    if not (cfg.aux_margin_weight > 0 or cfg.aux_identity_weight > 0):
        return None
    from dronevla_cli.vla.probes import TrainingProbes

    if "margin_m" not in data:
        raise ValueError("the auxiliary probes need the dataset's truth.zone_margin_m column")
    weights = cfg.aux_margin_weight, cfg.aux_identity_weight
    return TrainingProbes(data, model_cfg, *weights, cfg.aux_margin_clip_m)


def _optimizer(model, probes, cfg: TrainConfig, total: int):
    """AdamW over the model (and probes), with a linear warm-up and a cosine decay over `total` steps."""
    import torch

    params = [p for p in model.parameters() if p.requires_grad]
    params += list(probes.parameters()) if probes is not None else []
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    warm = max(1, int(cfg.warmup_frac * total))
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / warm) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / total)))
    )
    return opt, sched


def _step(model, probes, opt, sched, cfg: TrainConfig, batch: tuple, aux_losses: list, distill=None) -> float:
    """One optimiser step on `batch`; returns the classifier's cross-entropy (the probes' parts go to
    `aux_losses`). `distill`: a `distill.Distiller`, whose loss takes `cfg.distill_weight` of the
    classifier's."""
    import torch
    import torch.nn.functional as F  # noqa: N812

    x, i, m, y, j = batch
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.precision == "bf16"):
        v, t = model.vision(x), model.text(i, m)
        z = model.head.fuse(v, t)
        logits = model.head.mlp(z).float()
        ce = F.cross_entropy(logits, y)
        loss, parts = ce, {}
        if distill is not None:
            kd = distill.loss(logits, i, m, j)
            loss = (1.0 - cfg.distill_weight) * ce + cfg.distill_weight * kd
            parts["distill"] = kd.item()
        if probes is not None:
            aux, probe_parts = probes(v, t, z, j)
            loss = loss + aux
            parts.update(probe_parts)
        if parts:
            aux_losses.append(parts)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    sched.step()
    return ce.item()


def _end_epoch(
    model, data: dict, val_idx, record: dict, epoch: int, cfg: TrainConfig, recent: tuple[list, list],
    t0: float, log: Callable[[str], None],
) -> float:
    """Validate, add the epoch's line to `record` and log it; returns the checkpoint's score (higher is
    better: validation accuracy, else minus the training loss). `recent`: the epoch's losses and the
    probes' loss parts."""
    epoch_losses, recent_aux = recent
    model.eval()
    val_acc = None
    if len(val_idx):
        p = predict_proba(model, data["images"][val_idx], [data["prompts"][k] for k in val_idx])
        val_acc = float(np.mean((p >= 0.5) == (data["labels"][val_idx] == 1)))
    ep_loss = float(np.mean(epoch_losses))
    elapsed_s = round(time.perf_counter() - t0, 1)
    line = {"epoch": epoch + 1, "train_loss": ep_loss, "val_accuracy": val_acc, "elapsed_s": elapsed_s}
    record["epochs"].append(line)
    if recent_aux:
        for k in dict.fromkeys(k for parts in recent_aux for k in parts):
            record["epochs"][-1][f"aux_{k}_loss"] = float(np.mean([p[k] for p in recent_aux if k in p]))
    log(
        f"epoch {epoch + 1}/{cfg.epochs}: train loss {ep_loss:.4f}, "
        f"val accuracy {'-' if val_acc is None else f'{val_acc:.4f}'}, {time.perf_counter() - t0:.0f} s"
    )
    return val_acc if val_acc is not None else -ep_loss
