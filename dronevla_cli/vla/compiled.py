"""TinyVLA's grasp frame in bfloat16, compiled by TorchInductor with frozen weights: the fast CPU path.

    frame = CompiledFrame(model)             # compiles now: about 20 s
    logits = frame(images, text_latent)      # (N, 3, 224, 224) float32 in [0, 1], (N, 256) -> (N, 2) float32

A frame costs the vision encoder and the head (the prompt's text latent is computed once per grasp in
float32). In bfloat16 the matrix products run on the CPU's AMX / AVX-512 BF16 units, and freezing lets
Inductor fold the weights into prepacked kernels and fuse the layer norms, GELUs and adds between
them. On the 2-core Xeon here (AMX) a frame takes about 8.5 ms against 16-20 ms for float32 eager
torch (`dronevla vla bench`), and is right on 98.89% of 5,120 held-out frames against float32's
98.91% (`dronevla vla eval --runtime torch-bf16`); a CPU without bfloat16 units gains less, or loses.
Inductor writes C++ and needs a compiler (gcc or clang).
"""

from __future__ import annotations

import copy


class CompileError(RuntimeError):
    """TorchInductor could not compile the model (most often: no C++ compiler)."""


class CompiledFrame:
    """Image batch + text latent -> logits, through a bfloat16 copy of `model` compiled with freezing."""

    def __init__(self, model, warmup: bool = True):
        import torch

        _require_compiler()
        self.model = copy.deepcopy(model).eval().to(torch.bfloat16)
        self._fn = torch.compile(self._frame, dynamic=False)
        if warmup:
            size, dim = self.model.cfg.image_size, self.model.cfg.text_dim
            self(torch.zeros(1, 3, size, size), torch.zeros(1, dim))

    def _frame(self, images, text_latent):
        return self.model.head(self.model.vision(images), text_latent).float()

    def __call__(self, images, text_latent):
        import torch
        import torch._inductor.config

        # Inductor reads `freezing` when it compiles (the first call, or a new input shape); set here
        # rather than process-wide. (`torch.compile(options=...)` did not freeze: 9.8 ms, not 7.4.)
        with torch.inference_mode(), torch._inductor.config.patch(freezing=True):
            # Fresh bfloat16 copies made here are always inference tensors: the compiled code's guards
            # check that, and an input made outside inference mode (the warm-up's, a bench's) would
            # otherwise recompile (10 s) on the first real frame.
            images = images.to(torch.bfloat16, copy=True)
            text_latent = text_latent.to(torch.bfloat16, copy=True)
            try:
                return self._fn(images, text_latent)
            except torch._dynamo.exc.BackendCompilerFailed as exc:
                raise CompileError(_why(exc)) from exc


NO_COMPILER = ("the torch-bf16 runtime needs a C++ compiler on the PATH for TorchInductor (apt install g++), "
               "or use runtime torch")  # fmt: skip


def _require_compiler() -> None:
    """CompileError at once, not after tracing the model, when Inductor finds no working C++ compiler."""
    try:
        from torch._inductor.cpp_builder import get_cpp_compiler
        from torch._inductor.exc import InvalidCxxCompiler
    except ImportError:  # another torch layout: the compile itself will say
        return
    try:
        get_cpp_compiler()
    except InvalidCxxCompiler:
        raise CompileError(NO_COMPILER) from None


def _why(exc) -> str:
    """One line on why Inductor failed: no compiler (the usual case), or its own first line."""
    from torch._inductor.exc import InvalidCxxCompiler

    inner = getattr(exc, "inner_exception", None) or exc
    if isinstance(inner, (InvalidCxxCompiler, FileNotFoundError)):
        return NO_COMPILER
    first = (str(inner).strip().splitlines() or [""])[0][:200]
    return f"TorchInductor could not compile TinyVLA ({type(inner).__name__}: {first}); use runtime torch"
