"""TinyVLA to ONNX, and an onnxruntime session that runs it on the CPU.

    export_onnx(model, "tinyvla.onnx")                    # inputs: image, ids, mask; output: logits
    session = OnnxTinyVLA("tinyvla.onnx"); logits = session(images, ids, mask)   # numpy in, numpy out

The batch is a dynamic axis; prompts are always padded to `max_prompt_tokens` (64), since the
traced attention fixes the sequence length. Parity with torch: max |logit difference| below
ONNX_ATOL (float32 on both sides; checked by tests/vla/test_onnx.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ONNX_ATOL = 1e-4  # max |torch logit - onnxruntime logit|, float32 both (measured: ~3e-7)
OPSET = 17


def export_onnx(model, path: Path | str) -> Path:
    """Write `model` (a TinyVLA, float32) as ONNX with a dynamic batch; prompts padded to full length."""
    import torch

    from dronevla_cli.vla.tokenizer import ByteTokenizer

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ids, mask = ByteTokenizer(model.cfg.max_prompt_tokens).encode(["bring me the red cup", "cup"])
    args = (
        torch.rand(2, 3, model.cfg.image_size, model.cfg.image_size),
        torch.from_numpy(ids),
        torch.from_numpy(mask),
    )
    model = model.float().eval()
    # Traced with autograd on: under no_grad torch swaps in a fused encoder kernel ONNX has no op for.
    torch.onnx.export(
        model, args, str(path), input_names=["image", "ids", "mask"], output_names=["logits"],
        dynamic_axes={k: {0: "batch"} for k in ("image", "ids", "mask", "logits")},
        opset_version=OPSET, dynamo=False,
    )  # fmt: skip
    return path


def cpu_session(path: Path | str, threads: int):
    """An onnxruntime session on the CPU with `threads` intra-op threads (one inter-op: a frame at a time)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


class OnnxTinyVLA:
    """An onnxruntime CPU session over an exported TinyVLA; called like the torch model, on numpy."""

    def __init__(self, path: Path | str, threads: int = 2):
        self.session = cpu_session(path, threads)

    def __call__(self, images: np.ndarray, ids: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Logits (N, 2); `ids` and `mask` as `ByteTokenizer.encode` returns them (full length)."""
        feeds = {"image": images.astype(np.float32, copy=False), "ids": ids.astype(np.int64, copy=False),
                 "mask": mask.astype(bool, copy=False)}  # fmt: skip
        return self.session.run(["logits"], feeds)[0]


def parity(model, path: Path | str, batch: int = 3, seed: int = 0) -> float:
    """Max |logit difference| between torch and onnxruntime on random images and assorted prompts."""
    import torch

    from dronevla_cli.vla.tokenizer import ByteTokenizer

    rng = np.random.default_rng(seed)
    prompts = ["bring me the red cup", "the zorblax thingamajig, bitte", "cup"][:batch]
    prompts += ["tool"] * (batch - len(prompts))
    ids, mask = ByteTokenizer(model.cfg.max_prompt_tokens).encode(prompts)
    x = rng.random((batch, 3, model.cfg.image_size, model.cfg.image_size), dtype=np.float32)
    with torch.inference_mode():
        ref = model(torch.from_numpy(x), torch.from_numpy(ids), torch.from_numpy(mask)).numpy()
    return float(np.abs(OnnxTinyVLA(path)(x, ids, mask) - ref).max())
