"""TinyVLA's grasp frame on OpenVINO in bfloat16: the fast path on a CPU with AMX or AVX-512 BF16.

    path = build_float_frame(model, "tinyvla-frame.onnx", digest)    # once per checkpoint (float32 ONNX)
    frame = OpenVinoFrame(path); logits = frame(images, text_latent)  # (N,224,224,3) uint8, (N,256) -> (N,2)
    p = frame.p_close(image, text_latent)                              # one (224,224,3) uint8 frame

The graph is the float32 ``vision + head`` of the checkpoint (the prompt's text latent is computed
once per grasp), stamped with its checkpoint's sha256 like the int8 model, and exported as
``FastFrameModule``: the same function as ``int8.frame_module`` (equal within 1e-6 in float32) in a
form that costs less (``FastFrameModule`` says how). OpenVINO compiles it in about a second and,
with ``INFERENCE_PRECISION_HINT=bf16``, runs its matrix products on the AMX tiles
(``brgemm_avx512_amx_bf16`` in its profile) and fuses the layer norms, GELUs and adds between them;
accumulation stays float32. The weights are the checkpoint's, rounded to bfloat16 at compile time:
nothing is retrained or recalibrated.

One inference thread and no CPU pinning: on a shared 2-core machine a pinned or second thread waits
for a core another process holds (see ``policy.DEFAULT_THREADS``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dronevla_cli.vla.preprocess import block_mean

# Built by `build_float_frame` from the shipped checkpoint (README, "TinyVLA grasp frame").
SHIPPED_FLOAT_FRAME = Path(__file__).resolve().parent / "weights" / "tinyvla-frame.onnx"
OPSET = 17


def _attention(layer, h_query, h):
    """``layer.self_attn(h_query, h, h)`` batch-first, heads split by one reshape: (N, Lq, E)."""
    import torch
    from torch.nn.functional import linear

    attn = layer.self_attn
    dim, heads = attn.embed_dim, attn.num_heads
    d_head = dim // heads
    w, b = attn.in_proj_weight, attn.in_proj_bias
    n, lq, lk = h.shape[0], h_query.shape[1], h.shape[1]
    if h_query is h:  # one product for q, k and v
        q, k, v = linear(h, w, b).reshape(n, lk, 3, heads, d_head).permute(2, 0, 3, 1, 4).unbind(0)
    else:
        q = linear(h_query, w[:dim], b[:dim]).reshape(n, lq, heads, d_head).transpose(1, 2)
        k, v = linear(h, w[dim:], b[dim:]).reshape(n, lk, 2, heads, d_head).permute(2, 0, 3, 1, 4).unbind(0)
    scores = torch.softmax((q * (1.0 / math.sqrt(d_head))) @ k.transpose(-1, -2), dim=-1)
    return attn.out_proj((scores @ v).transpose(1, 2).reshape(n, lq, dim))


def _feed_forward(layer, x):
    return layer.linear2(layer.activation(layer.linear1(layer.norm2(x))))


def fast_frame_module(model):
    """``int8.frame_module(model)`` rewritten for speed, same weights, same function (eval mode):

    - the image comes in as the camera gives it, (N, 224, 224, 3) uint8, and is scaled to [0, 1] and
      put channels-first inside the graph (no float copy in Python); a student's (``input_pool`` > 1)
      comes in as its view, the block means of those pixels, (N, 112, 112, 3) float32 in 0..255
      (``preprocess.block_mean``: 60 us in Python, where pooling in the graph cost 300 us);
    - attention is written batch-first with q, k and v from one product and split by one reshape
      (torch's export of ``nn.MultiheadAttention`` goes sequence-first: 34 transposes, 11 here);
    - the last encoder layer computes only the class token's output (keys and values still from every
      token), since the class token is all the head reads: its other 196 tokens were thrown away.
    Measured on the AMX Xeon, interleaved with the plain export: 4.17 against 4.88 ms of CPU a frame.
    """
    import torch

    class FastFrameModule(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.vision, self.head = m.vision, m.head

        def forward(self, images, text_latent):
            v = self.vision
            x = v.tokens(images.permute(0, 3, 1, 2).float() / 255.0, pooled=v.input_pool > 1)
            *layers, last = v.encoder.layers  # norm_first layers: x + attn(norm1 x), then + ff(norm2 x)
            for layer in layers:
                h = layer.norm1(x)
                x = x + _attention(layer, h, h)
                x = x + _feed_forward(layer, x)
            h = last.norm1(x)
            cls = x[:, :1] + _attention(last, h[:, :1], h)
            cls = cls + _feed_forward(last, cls)
            return self.head(v.encoder.norm(cls)[:, 0], text_latent)

    return FastFrameModule(model).eval()


def image_input(cfg) -> str:
    """What a frame graph of a model with config `cfg` reads as its image (its metadata's image_input)."""
    k = cfg.input_pool
    return "uint8 NHWC" if k == 1 else f"float32 NHWC {k}x{k} block means"


def export_fast_frame_onnx(model, path: Path | str) -> Path:
    """Write ``fast_frame_module(model)`` (float32) as ONNX: inputs image (``image_input``), text_latent."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = model.cfg
    size, k = cfg.image_size // cfg.input_pool, cfg.input_pool
    image = torch.randint(0, 256, (2, size, size, 3), dtype=torch.uint8)
    args = (image if k == 1 else image.float(), torch.randn(2, cfg.text_dim))
    torch.onnx.export(
        fast_frame_module(model.float().eval()), args, str(path), input_names=["image", "text_latent"],
        output_names=["logits"], dynamic_axes={k: {0: "batch"} for k in ("image", "text_latent", "logits")},
        opset_version=OPSET, dynamo=False,
    )  # fmt: skip
    return path


def build_float_frame(model, path: Path | str, digest: str) -> Path:
    """Export ``vision + head`` of ``model`` in float32 (``fast_frame_module``) to ``path``, stamped
    with ``digest`` (``int8.checkpoint_digest`` of the checkpoint it came from)."""
    import onnx

    from dronevla_cli.vla.int8 import DIGEST_KEY

    path = export_fast_frame_onnx(model, path)
    stamped = onnx.load(str(path))
    onnx.helper.set_model_props(stamped, {DIGEST_KEY: digest, "image_input": image_input(model.cfg)})
    onnx.save(stamped, str(path))
    return path


FLOAT_FRAME_HOW = "`openvino_frame.build_float_frame` (README, TinyVLA grasp frame)"


def check_float_frame(path: Path | str, checkpoint: Path | str) -> Path:
    """``path`` if it is a float32 frame graph of ``checkpoint``; else ``int8.Int8ModelError``."""
    from dronevla_cli.vla.int8 import check_frame_model

    return check_frame_model(path, checkpoint, "float32 frame graph", FLOAT_FRAME_HOW)


def openvino_available() -> bool:
    """True where the openvino package imports (the `vla` extra installs it)."""
    try:
        import openvino  # noqa: F401
    except ImportError:
        return False
    return True


class OpenVinoFrame:
    """OpenVINO CPU compiles of a frame graph: (images uint8 NHWC, text_latent) -> logits, numpy in and out.

    Each batch size gets its own compile with static shapes (batch 1 at once, others when first
    asked): with the graph's dynamic batch left open a frame cost 6.3 ms of CPU here, static 4.5 ms.
    A graph whose image input is float32 (a student's, ``image_input``) reads the block means of the
    uint8 frames it is given, at its own input's size (``preprocess.block_mean``).
    """

    def __init__(self, path: Path | str, threads: int = 1, precision: str = "bf16"):
        import openvino as ov

        self._core = ov.Core()
        self._path = str(path)
        self._config = {
            "INFERENCE_PRECISION_HINT": precision,
            "INFERENCE_NUM_THREADS": int(threads),
            "NUM_STREAMS": 1,
            "PERFORMANCE_HINT": "LATENCY",
            "ENABLE_CPU_PINNING": False,
        }
        self._requests: dict[int, tuple] = {}
        image = self._core.read_model(self._path).inputs[0]
        self._view_px = image.get_partial_shape()[1].get_length()  # the side of the image it reads
        self._pooled = image.get_element_type() == ov.Type.f32
        # What the CPU plugin really runs: "bf16" with bfloat16 units, "f32" where it has none.
        self.precision = self._request(1)[0].get_property("INFERENCE_PRECISION_HINT").get_type_name()
        self._latent_one: np.ndarray | None = None  # the text latent bound to batch 1's request

    def _request(self, batch: int) -> tuple:
        """(compiled model, infer request, output port) for ``batch`` frames; compiled on first use."""
        if batch not in self._requests:
            model = self._core.read_model(self._path)
            shapes = {}
            for port in model.inputs:  # (batch, ...): only the batch is dynamic in the export
                shape = port.get_partial_shape()
                shape[0] = batch
                shapes[port.get_any_name()] = shape
            model.reshape(shapes)
            compiled = self._core.compile_model(model, "CPU", self._config)
            self._requests[batch] = (compiled, compiled.create_infer_request(), compiled.output(0))
        return self._requests[batch]

    def __call__(self, images: np.ndarray, text_latent: np.ndarray) -> np.ndarray:
        """Logits (N, 2) of ``images`` (N, H, W, 3) uint8 under ``text_latent`` (N, text_dim)."""
        _, request, output = self._request(images.shape[0])
        self._latent_one = None  # batch 1's request may be rebound below
        if self._pooled:
            k = images.shape[1] // self._view_px
            images = np.stack([block_mean(image, k) for image in images])
        feeds = [np.ascontiguousarray(images, dtype=np.float32 if self._pooled else np.uint8),
                 np.ascontiguousarray(text_latent, dtype=np.float32)]  # fmt: skip
        # A copy: the request's output buffer is reused by the next call.
        return np.array(request.infer(feeds)[output], copy=True)

    def p_close(self, image: np.ndarray, text_latent: np.ndarray) -> float:
        """P(Close) of one (H, W, 3) uint8 frame: the flight path. The image and (once per prompt) the
        prompt's latent are written straight into the request's own input tensors; a tensor sharing
        the caller's memory would stay bound after the call, and the next ``__call__`` would copy its
        inputs into a buffer the caller may have freed."""
        _, request, _ = self._request(1)
        if self._latent_one is not text_latent:
            request.get_input_tensor(1).data[0] = text_latent
            self._latent_one = text_latent
        if self._pooled:
            block_mean(image, image.shape[0] // self._view_px, out=request.get_input_tensor(0).data[0])
        else:
            request.get_input_tensor(0).data[0] = image
        request.infer()
        open_, close = request.get_output_tensor(0).data[0]
        gap = float(open_) - float(close)  # softmax over {open, close}, without overflow either way
        return 1.0 / (1.0 + math.exp(gap)) if gap <= 0.0 else math.exp(-gap) / (1.0 + math.exp(-gap))
