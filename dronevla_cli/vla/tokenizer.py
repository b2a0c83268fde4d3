"""Byte-level prompt tokenizer: every string has a tokenization, so no word is ever unknown.

    ids, mask = ByteTokenizer(64).encode(["red cup", "the zöpfli thing"])   # (2, 64) int64, (2, 64) bool

Why bytes rather than WordPiece: the text encoder is trained from scratch on our prompts, so a
pretrained vocabulary brings no meaning, only a 30k x 256 embedding (7.8 M parameters, more than the
rest of the model). Bytes need 259 embeddings, cope with typos, unseen words and any script (UTF-8),
and ship no vocabulary file. Prompts are short ("bring me the red cup" is 20 bytes).
"""

from __future__ import annotations

import numpy as np

PAD, BOS, EOS = 0, 1, 2
OFFSET = 3  # byte b has id b + OFFSET
VOCAB_SIZE = 256 + OFFSET


def normalise_prompt(text: str) -> str:
    """Lower case, single spaces: the model never sees case or spacing differences."""
    return " ".join(text.lower().split())


class ByteTokenizer:
    """UTF-8 bytes of the normalised prompt between BOS and EOS, padded or cut to `max_tokens`."""

    vocab_size = VOCAB_SIZE

    def __init__(self, max_tokens: int = 64):
        if max_tokens < 3:
            raise ValueError("max_tokens must leave room for BOS, EOS and one byte")
        self.max_tokens = max_tokens

    def ids(self, text: str) -> list[int]:
        body = [b + OFFSET for b in normalise_prompt(text).encode("utf-8")][: self.max_tokens - 2]
        return [BOS, *body, EOS]

    def encode(self, texts: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """(ids (N, max_tokens) int64, attention mask (N, max_tokens) bool: True on real tokens)."""
        out = np.full((len(texts), self.max_tokens), PAD, dtype=np.int64)
        for i, text in enumerate(texts):
            seq = self.ids(text)
            out[i, : len(seq)] = seq
        return out, out != PAD
