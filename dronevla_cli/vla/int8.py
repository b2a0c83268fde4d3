"""TinyVLA's grasp frame in int8: onnxruntime static quantisation (QDQ), calibrated on training frames.

    path = build_int8_frame(model, "tinyvla-frame-int8.onnx", calib_images, calib_prompts)
    frame = OnnxFrame(path); logits = frame(images, text_latent)   # (N,3,224,224) float32, (N,256) -> (N,2)

A grasp frame costs the vision encoder and the head: the prompt's text latent is computed once per
grasp (in float32 torch), so only ``vision + head`` is exported (``FrameModule``). Its MatMul, Gemm
and Conv weights are quantised to int8 and their inputs to uint8 with ranges calibrated on frames of
the *training* scenes (``vla dataset --seed 0``; never a held-out seed); layer norms, softmax, GELU,
attention's activation products and the head stay float32 (``float_nodes``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

OPSET = 17
# Built by `dronevla vla quantize --data <seed-0 frames>` from the shipped checkpoint (README).
SHIPPED_INT8 = Path(__file__).resolve().parent / "weights" / "tinyvla-frame-int8.onnx"
HELD_OUT_SEEDS = (1, 2, 6)  # the README's held-out dataset seeds: never calibration data
DIGEST_KEY = "dronevla_checkpoint_sha256"  # the int8 model's metadata: which checkpoint it was made from


class Int8ModelError(ValueError):
    """An int8 frame model is missing, or was made from another checkpoint."""


def checkpoint_digest(path: Path | str) -> str:
    """sha256 of a checkpoint file: ties an int8 model to the weights it was quantised from."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def frame_module(model):
    """A torch module ``(images, text_latent) -> logits``: the part of TinyVLA a grasp frame runs."""
    import torch

    class FrameModule(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.vision, self.head = m.vision, m.head

        def forward(self, images, text_latent):
            return self.head(self.vision(images), text_latent)

    return FrameModule(model).eval()


def export_frame_onnx(model, path: Path | str) -> Path:
    """Write ``vision + head`` of ``model`` (float32) as ONNX: inputs image, text_latent; dynamic batch."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    size, dim = model.cfg.image_size, model.cfg.text_dim
    args = (torch.rand(2, 3, size, size), torch.randn(2, dim))
    # Traced with autograd on: under no_grad torch swaps in a fused encoder kernel ONNX has no op for.
    torch.onnx.export(
        frame_module(model.float().eval()), args, str(path), input_names=["image", "text_latent"],
        output_names=["logits"], dynamic_axes={k: {0: "batch"} for k in ("image", "text_latent", "logits")},
        opset_version=OPSET, dynamo=False,
    )  # fmt: skip
    return path


class _Calibration:
    """onnxruntime's CalibrationDataReader over (image uint8 HWC, prompt) pairs, one frame per read."""

    def __init__(self, model, images: np.ndarray, prompts: list[str]):
        import torch

        from dronevla_cli.vla.tokenizer import ByteTokenizer

        ids, mask = ByteTokenizer(model.cfg.max_prompt_tokens).encode(list(prompts))
        with torch.inference_mode():
            self.latents = model.text(torch.from_numpy(ids), torch.from_numpy(mask)).numpy()
        self.images = images
        self.i = 0

    def get_next(self):
        if self.i >= len(self.images):
            return None
        x = np.ascontiguousarray(self.images[self.i].transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
        feed = {"image": x, "text_latent": self.latents[self.i : self.i + 1]}
        self.i += 1
        return feed

    def rewind(self):
        self.i = 0


def float_nodes(onnx_path: Path | str) -> list[str]:
    """Nodes kept in float32: attention's two activation x activation MatMuls (Q K^T and A V, whose
    softmax between would otherwise be requantised: slower, measured) and the head (one token; its
    error goes straight into P(close))."""
    import onnx

    graph = onnx.load(str(onnx_path)).graph
    weights = {t.name for t in graph.initializer}
    attention = [n.name for n in graph.node if n.op_type == "MatMul" and not set(n.input) & weights]
    return attention + [n.name for n in graph.node if n.name.startswith("/head/")]


def build_int8_frame(model, path: Path | str, images: np.ndarray, prompts: list[str], digest: str = ""):
    """Export the frame graph, quantise it statically (QDQ) with ``images`` / ``prompts`` as calibration
    data, and write the int8 model to ``path``, stamped with ``digest`` (``checkpoint_digest``)."""
    import tempfile

    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        fp32 = export_frame_onnx(model, Path(tmp) / "frame.onnx")
        prep = Path(tmp) / "frame-prep.onnx"
        # Shape inference and folding, as onnxruntime advises (its symbolic pass fails on the attention).
        quant_pre_process(str(fp32), str(prep), skip_symbolic_shape=True)
        quantize_static(
            str(prep), str(path), _Calibration(model, images, prompts), quant_format=QuantFormat.QDQ,
            # U8S8 per tensor: the combination onnxruntime's x86 kernels run fastest (per-channel and S8S8
            # both measured slower here).
            per_channel=False, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
            op_types_to_quantize=["MatMul", "Gemm", "Conv"], nodes_to_exclude=float_nodes(prep),
            calibrate_method=CalibrationMethod.MinMax,
        )  # fmt: skip
    stamped = onnx.load(str(path))
    onnx.helper.set_model_props(stamped, {DIGEST_KEY: digest, "calibration_frames": str(len(images))})
    onnx.save(stamped, str(path))
    return path


def check_int8_model(path: Path | str, checkpoint: Path | str) -> Path:
    """``path`` if it exists and was quantised from ``checkpoint``; else Int8ModelError saying what to do."""
    how = "`dronevla vla quantize --checkpoint ...`"
    return check_frame_model(path, checkpoint, "int8 frame model", how, made="quantised")


def check_frame_model(path: Path | str, checkpoint: Path | str, what: str, how: str,
                      made: str = "made") -> Path:  # fmt: skip
    """``path`` if it exists and is stamped with ``checkpoint``'s digest; else Int8ModelError naming
    ``what`` it is and ``how`` to build one."""
    import onnx

    path = Path(path)
    if not path.is_file():
        raise Int8ModelError(f"{path}: no {what}; build one with {how}")
    props = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
    if props.get(DIGEST_KEY) != checkpoint_digest(checkpoint):
        raise Int8ModelError(f"{path} was not {made} from {checkpoint}; build one for it with {how}")
    return path


class OnnxFrame:
    """An onnxruntime CPU session over a frame graph (float32 or int8): (images, text_latent) -> logits."""

    def __init__(self, path: Path | str, threads: int = 2):
        from dronevla_cli.vla.onnx_export import cpu_session

        self.session = cpu_session(path, threads)

    def __call__(self, images: np.ndarray, text_latent: np.ndarray) -> np.ndarray:
        feeds = {"image": images.astype(np.float32, copy=False),
                 "text_latent": text_latent.astype(np.float32, copy=False)}  # fmt: skip
        return self.session.run(["logits"], feeds)[0]
