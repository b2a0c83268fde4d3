"""TinyVLA: a ViT-Tiny image encoder and a small text transformer, fused, with an {Open, Close} head.

    model = TinyVLA(TinyVLAConfig())
    logits = model(images, ids, mask)     # images (N, 3, 224, 224) float in [0, 1]; logits (N, 2)

The sizes are the paper's (DroneVLA Sec. III): a 6-layer ViT-Tiny (patch 16, 192-dim) over 224 x 224
RGB (patches embedded by a convolutional stem by default, see `_patch_stem`), a 4-layer text
transformer (256 hidden, 8 heads) over byte tokens of the prompt, and a 2-layer MLP action head.
Fusion: the image's class token projected to the text width, then [v, t, v * t] (the product lets
the head match "what is in the gripper" against "what was named").
"""

from __future__ import annotations

import torch
from torch import nn

from dronevla_cli.vla.configuration_tinyvla import TinyVLAConfig
from dronevla_cli.vla.tokenizer import VOCAB_SIZE

ACTIONS = ("open", "close")  # logit index -> GripperCommand value
# ImageNet statistics, as ViTs are conventionally fed.
IMAGE_MEAN = (0.485, 0.456, 0.406)
IMAGE_STD = (0.229, 0.224, 0.225)


def _encoder(dim: int, layers: int, heads: int, mlp_ratio: float, dropout: float) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(
        dim,
        heads,
        int(dim * mlp_ratio),
        dropout=dropout,
        activation="gelu",
        batch_first=True,
        norm_first=True,
    )
    # The nested-tensor fast path changes numerics with padding; plain math keeps torch and ONNX equal.
    return nn.TransformerEncoder(layer, layers, norm=nn.LayerNorm(dim), enable_nested_tensor=False)


def _patch_stem(cfg: TinyVLAConfig) -> nn.Module:
    """Image -> one `vision_dim` token per 16 x 16 patch.

    "linear": the original ViT patchify (one strided 16 x 16 convolution). "conv": the convolutional
    stem of Xiao et al. 2021 ("Early convolutions help transformers see better"): stride-2 3 x 3
    convolutions down to the same 14 x 14 grid of patches, then a 1 x 1 projection; the same tokens
    for the transformer, and an optimisation that converges in far fewer steps.
    """
    if cfg.patch_stem == "linear":
        return nn.Conv2d(3, cfg.vision_dim, cfg.patch_size, stride=cfg.patch_size)
    n = cfg.patch_size.bit_length() - 1
    if cfg.patch_size != 2**n:
        raise ValueError(f"the conv stem needs a power-of-two patch size, got {cfg.patch_size}")
    layers, c_in = [], 3
    for k in range(n):
        c_out = cfg.vision_dim // 2 ** (n - 1 - k)  # 24, 48, 96, 192 for ViT-Tiny
        layers += [
            nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(),
        ]
        c_in = c_out
    return nn.Sequential(*layers, nn.Conv2d(c_in, cfg.vision_dim, 1))


class VisionEncoder(nn.Module):
    """ViT-Tiny: 16 x 16 patches, a class token, learned positions; returns the class token (N, dim)."""

    def __init__(self, cfg: TinyVLAConfig):
        super().__init__()
        n_patches = cfg.grid**2
        self.input_pool = cfg.input_pool
        self.patch = _patch_stem(cfg)
        self.cls = nn.Parameter(torch.zeros(1, 1, cfg.vision_dim))
        self.pos = nn.Parameter(torch.randn(1, n_patches + 1, cfg.vision_dim) * 0.02)
        self.encoder = _encoder(cfg.vision_dim, cfg.vision_layers, cfg.vision_heads, cfg.vision_mlp_ratio,
                                cfg.dropout)  # fmt: skip
        self.register_buffer("mean", torch.tensor(IMAGE_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGE_STD).view(1, 3, 1, 1), persistent=False)

    def tokens(self, images: torch.Tensor, pooled: bool = False) -> torch.Tensor:
        """The encoder's input: the class token and one token per patch, positions added (N, 1 + P, dim).
        `pooled`: `images` are already the input_pool x input_pool block means (the student's view)."""
        if self.input_pool > 1 and not pooled:  # the same as pooling after the per-channel normalisation
            images = nn.functional.avg_pool2d(images, self.input_pool)
        x = self.patch((images - self.mean) / self.std).flatten(2).transpose(1, 2)
        return torch.cat([self.cls.expand(x.shape[0], -1, -1), x], dim=1) + self.pos

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.encoder(self.tokens(images))[:, 0]


class TextEncoder(nn.Module):
    """A 4-layer transformer over byte tokens; returns the mean of its outputs over real tokens (N, dim)."""

    def __init__(self, cfg: TinyVLAConfig):
        super().__init__()
        self.embed = nn.Embedding(VOCAB_SIZE, cfg.text_dim, padding_idx=0)
        self.pos = nn.Parameter(torch.randn(1, cfg.max_prompt_tokens, cfg.text_dim) * 0.02)
        self.encoder = _encoder(
            cfg.text_dim, cfg.text_layers, cfg.text_heads, cfg.text_mlp_ratio, cfg.dropout
        )

    def forward(self, ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = self.embed(ids) + self.pos[:, : ids.shape[1]]
        # Padding is masked out of attention by an additive bias (the form ONNX export handles).
        bias = torch.zeros(mask.shape, dtype=x.dtype, device=x.device).masked_fill(~mask, float("-inf"))
        x = self.encoder(x, src_key_padding_mask=bias)
        w = mask.to(x.dtype).unsqueeze(-1)
        return (x * w).sum(1) / w.sum(1).clamp(min=1.0)


class ActionHead(nn.Module):
    """Fusion of the two latents and a 2-layer MLP over {Open, Close}."""

    def __init__(self, cfg: TinyVLAConfig):
        super().__init__()
        self.proj = nn.Sequential(nn.LayerNorm(cfg.vision_dim), nn.Linear(cfg.vision_dim, cfg.text_dim))
        self.mlp = nn.Sequential(
            nn.Linear(3 * cfg.text_dim, cfg.head_hidden), nn.GELU(), nn.Linear(cfg.head_hidden, len(ACTIONS))
        )

    def fuse(self, v: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """The fused latent (N, 3 * text_dim) the MLP reads."""
        v = self.proj(v)
        return torch.cat([v, t, v * t], dim=-1)

    def forward(self, v: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.fuse(v, t))


class TinyVLA(nn.Module):
    """Image + prompt tokens -> logits over ACTIONS."""

    def __init__(self, cfg: TinyVLAConfig | None = None):
        super().__init__()
        self.cfg = cfg or TinyVLAConfig()
        self.vision = VisionEncoder(self.cfg)
        self.text: nn.Module
        if self.cfg.text_encoder == "minilm":
            from dronevla_cli.vla.text_minilm import MiniLMTextEncoder

            self.text = MiniLMTextEncoder(self.cfg)
        else:
            self.text = TextEncoder(self.cfg)
        self.head = ActionHead(self.cfg)
        self.apply(_init)

    def forward(self, images: torch.Tensor, ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.head(self.vision(images), self.text(ids, mask))

    def param_counts(self) -> dict[str, int]:
        """Parameters of each part and in total."""
        counts = {
            k: sum(p.numel() for p in getattr(self, k).parameters()) for k in ("vision", "text", "head")
        }
        counts["total"] = sum(counts.values())
        return counts


def _init(m: nn.Module) -> None:
    if isinstance(m, nn.Linear):
        nn.init.trunc_normal_(m.weight, std=0.02)
        if m.bias is not None:
            nn.init.zeros_(m.bias)
