"""Tokenizer and model shape: unseen words, the paper's sizes, parameter counts from first principles."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.vla.configuration_tinyvla import TinyVLAConfig
from dronevla_cli.vla.tokenizer import BOS, EOS, PAD, ByteTokenizer


def test_any_prompt_tokenizes_unseen_words_unicode_and_overlong_text():
    tok = ByteTokenizer(16)
    ids, mask = tok.encode(["red cup", "Bring me the ZÖRBLAX 🚁", "x" * 100, ""])
    assert ids.shape == (4, 16) and mask.dtype == bool
    assert ids[0, 0] == BOS and ids[0, 8] == EOS and ids[0, 9] == PAD  # 7 bytes between
    assert mask[1].all() and mask[2].all()  # cut to the length, still ending in EOS
    assert ids[2, -1] == EOS
    assert list(ids[3, :3]) == [BOS, EOS, PAD]
    # Case and spacing never change what the model sees.
    assert (tok.encode(["  RED   cup "])[0] == tok.encode(["red cup"])[0]).all()


def _encoder_layer(d: int, mlp: int) -> int:
    return 4 * d * d + 4 * d + 2 * d * mlp + mlp + d + 4 * d  # attention, MLP, two LayerNorms


def test_parameter_counts_match_the_papers_architecture():
    pytest.importorskip("torch")
    from dronevla_cli.vla.tinyvla import TinyVLA

    cfg = TinyVLAConfig()
    assert (cfg.image_size, cfg.patch_size, cfg.vision_dim, cfg.vision_layers) == (224, 16, 192, 6)
    assert (cfg.text_dim, cfg.text_layers, cfg.text_heads) == (256, 4, 8)
    n_tokens = (224 // 16) ** 2 + 1
    transformer = 192 + n_tokens * 192 + 6 * _encoder_layer(192, 768) + 2 * 192  # class token, positions
    # Conv stem: 3x3 stride-2 convolutions 3 -> 24 -> 48 -> 96 -> 192 with BatchNorm, then a 1x1 projection.
    chans = [3, 24, 48, 96, 192]
    stem = sum(9 * a * b + 2 * b for a, b in zip(chans, chans[1:], strict=False)) + 192 * 192 + 192
    text = 259 * 256 + 64 * 256 + 4 * _encoder_layer(256, 1024) + 2 * 256
    head = 2 * 192 + 192 * 256 + 256 + 3 * 256 * 256 + 256 + 256 * 2 + 2  # LN, projection, 2-layer MLP
    counts = TinyVLA(cfg).param_counts()
    assert counts == {
        "vision": stem + transformer,
        "text": text,
        "head": head,
        "total": stem + transformer + text + head,
    }
    linear = TinyVLA(TinyVLAConfig(patch_stem="linear")).param_counts()
    assert linear["vision"] == 3 * 16 * 16 * 192 + 192 + transformer  # the original ViT patchify
    assert 5.5e6 < counts["total"] < 7.5e6


def test_model_outputs_two_logits_for_any_batch():
    torch = pytest.importorskip("torch")
    from dronevla_cli.vla.tinyvla import TinyVLA

    torch.manual_seed(0)
    model = TinyVLA(TinyVLAConfig(vision_layers=1, text_layers=1)).eval()
    ids, mask = ByteTokenizer(64).encode(["a", "the quixotic spork"])
    with torch.inference_mode():
        out = model(torch.rand(2, 3, 224, 224), torch.from_numpy(ids), torch.from_numpy(mask))
    assert out.shape == (2, 2) and np.isfinite(out.numpy()).all()
