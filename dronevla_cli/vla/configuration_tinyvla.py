"""TinyVLA's configuration: the paper's sizes as defaults, kept beside the model (LeRobot's layout).

cfg = TinyVLAConfig()                      # ViT-Tiny 6 x 192, patch 16, 224 px; text 4 x 256, 8 heads
cfg = TinyVLAConfig(input_pool=2)          # the student: the same sizes over a 112 x 112 view
cfg = TinyVLAConfig.from_dict(json.loads(path.read_text()))
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

TEXT_ENCODERS = ("bytes", "minilm")


@dataclass(frozen=True)
class TinyVLAConfig:
    """Sizes of the vision encoder, the text encoder and the action head (DroneVLA, Sec. III)."""

    image_size: int = 224  # the input, (N, 3, image_size, image_size)
    # The input is averaged over input_pool x input_pool blocks before the patch stem: 2 makes the
    # distilled student, which sees a 112 x 112 view of the same 224 x 224 input (49 patches, not 196).
    input_pool: int = 1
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
    # "bytes": the 4-layer byte transformer above, learnt from the training prompts (the default);
    # "minilm": a frozen all-MiniLM-L6-v2 sentence embedding, projected (vla/text_minilm.py).
    text_encoder: str = "bytes"
    head_hidden: int = 256
    dropout: float = 0.0

    def __post_init__(self):
        if self.text_encoder not in TEXT_ENCODERS:
            raise ValueError(f"text_encoder is one of {', '.join(TEXT_ENCODERS)}, not {self.text_encoder!r}")
        if self.input_pool < 1 or self.image_size % (self.input_pool * self.patch_size):
            raise ValueError(
                f"image_size {self.image_size} must be a multiple of input_pool x patch_size "
                f"({self.input_pool} x {self.patch_size})"
            )

    @property
    def grid(self) -> int:
        """Patches along each side of the image the stem sees."""
        return self.image_size // self.input_pool // self.patch_size

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> TinyVLAConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown TinyVLA config keys: {', '.join(sorted(unknown))}")
        return cls(**data)
