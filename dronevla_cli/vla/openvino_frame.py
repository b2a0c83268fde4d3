"""TinyVLA's grasp frame on OpenVINO in bfloat16: the fast path on a CPU with AMX or AVX-512 BF16.

    path = build_float_frame(model, "tinyvla-frame.onnx", digest)    # once per checkpoint (float32 ONNX)
    frame = OpenVinoFrame(path); logits = frame(images, text_latent)  # (N,3,224,224), (N,256) -> (N,2)

The graph is the float32 ``vision + head`` of ``int8.frame_module`` (the prompt's text latent is
computed once per grasp), stamped with its checkpoint's sha256 like the int8 model. OpenVINO
compiles it in about a second and, with ``INFERENCE_PRECISION_HINT=bf16``, runs its matrix products
on the AMX tiles (``brgemm_avx512_amx_bf16`` in its profile) and fuses the layer norms, GELUs and
adds between them; accumulation stays float32. The weights are the checkpoint's, rounded to
bfloat16 at compile time: nothing is retrained or recalibrated.

One inference thread and no CPU pinning: on a shared 2-core machine a pinned or second thread waits
for a core another process holds (see ``policy.DEFAULT_THREADS``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# Built by `build_float_frame` from the shipped checkpoint (README, "TinyVLA grasp frame").
SHIPPED_FLOAT_FRAME = Path(__file__).resolve().parent / "weights" / "tinyvla-frame.onnx"


def build_float_frame(model, path: Path | str, digest: str) -> Path:
    """Export ``vision + head`` of ``model`` in float32 to ``path``, stamped with ``digest``
    (``int8.checkpoint_digest`` of the checkpoint it came from)."""
    import onnx

    from dronevla_cli.vla.int8 import DIGEST_KEY, export_frame_onnx

    path = export_frame_onnx(model, path)
    stamped = onnx.load(str(path))
    onnx.helper.set_model_props(stamped, {DIGEST_KEY: digest})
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
    """OpenVINO CPU compiles of a frame graph: (images, text_latent) -> logits, numpy in and out.

    Each batch size gets its own compile with static shapes (batch 1 at once, others when first
    asked): with the graph's dynamic batch left open a frame cost 6.3 ms of CPU here, static 4.5 ms.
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
        # What the CPU plugin really runs: "bf16" with bfloat16 units, "f32" where it has none.
        self.precision = self._request(1)[0].get_property("INFERENCE_PRECISION_HINT").get_type_name()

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
        _, request, output = self._request(images.shape[0])
        feeds = [np.ascontiguousarray(a, dtype=np.float32) for a in (images, text_latent)]
        # A copy: the request's output buffer is reused by the next call.
        return np.array(request.infer(feeds)[output], copy=True)
