"""TinyVLA checkpoints: safetensors weights with the model config and training record as metadata.

save_checkpoint(model, "runs/tinyvla/model.safetensors", train_info, fp16=False)
model, meta = load_checkpoint(SHIPPED_CHECKPOINT)      # float32, eval mode
"""

from __future__ import annotations

import json
from pathlib import Path

from dronevla_cli.vla.configuration_tinyvla import TinyVLAConfig

SHIPPED_CHECKPOINT = Path(__file__).resolve().parent / "weights" / "tinyvla.safetensors"


class CheckpointError(ValueError):
    """A checkpoint file is missing or not a TinyVLA checkpoint."""


def save_checkpoint(model, path: Path | str, train_info: dict | None = None, fp16: bool = False) -> Path:
    """Write `model`'s weights (fp16 if asked) with its config and `train_info` in the header."""
    import torch
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dtype = torch.float16 if fp16 else torch.float32
    tensors = {k: v.detach().to("cpu", dtype if v.is_floating_point() else v.dtype).contiguous()
               for k, v in model.state_dict().items()}  # fmt: skip
    meta = {"format": "dronevla-tinyvla-1", "config": json.dumps(model.cfg.to_dict()),
            "train": json.dumps(train_info or {})}  # fmt: skip
    if model.cfg.text_encoder == "minilm":  # its frozen sentence encoder is not in the file: say which
        from dronevla_cli.vla.text_minilm import MINILM_NAME

        meta["text_model"] = MINILM_NAME
    save_file(tensors, str(path), metadata=meta)
    return path


def load_checkpoint(path: Path | str | None = None):
    """(TinyVLA in float32 and eval mode, metadata dict with `config` and `train`) from `path`."""
    import torch
    from safetensors import safe_open
    from safetensors.torch import load_file

    from dronevla_cli.vla.tinyvla import TinyVLA

    path = Path(path) if path else SHIPPED_CHECKPOINT
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
        state = load_file(str(path))
    except Exception as exc:  # safetensors raises its own error types for a bad header
        raise CheckpointError(f"{path}: not a safetensors file ({exc})") from None
    if meta.get("format") != "dronevla-tinyvla-1":
        raise CheckpointError(f"{path}: not a TinyVLA checkpoint (no dronevla-tinyvla-1 header)")
    cfg = TinyVLAConfig.from_dict(json.loads(meta["config"]))
    model = TinyVLA(cfg)
    model.load_state_dict({k: v.to(torch.float32) if v.is_floating_point() else v for k, v in state.items()})
    model.eval()
    out = {"config": cfg.to_dict(), "train": json.loads(meta.get("train", "{}")), "path": str(path)}
    if "text_model" in meta:
        out["text_model"] = meta["text_model"]
    return model, out
