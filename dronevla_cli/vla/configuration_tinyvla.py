"""TinyVLA's configuration: the paper's sizes as defaults, kept beside the model (LeRobot's layout).

cfg = TinyVLAConfig()                      # ViT-Tiny 6 x 192, patch 16, 224 px; text 4 x 256, 8 heads
cfg = TinyVLAConfig.from_dict(json.loads(path.read_text()))
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class TinyVLAConfig:
    """Sizes of the vision encoder, the text encoder and the action head (DroneVLA, Sec. III)."""

    image_size: int = 224
    patch_size: int = 16
    patch_stem: str = "conv"  # "conv" (Xiao et al. 2021) or "linear" (ViT patchify); see tinyvla._patch_stem
    vision_dim: int = 192
    vision_layers: int = 6
    vision_heads: int = 3  # ViT-Tiny: 3 heads of 64
    vision_mlp_ratio: float = 4.0
    text_dim: int = 256
    text_layers: int = 4
    text_heads: int = 8
    text_mlp_ratio: float = 4.0
    max_prompt_tokens: int = 64
    head_hidden: int = 256
    dropout: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> TinyVLAConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown TinyVLA config keys: {', '.join(sorted(unknown))}")
        return cls(**data)
