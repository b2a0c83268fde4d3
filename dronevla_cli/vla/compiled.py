"""TinyVLA's grasp frame in bfloat16, compiled by TorchInductor with frozen weights: the fast CPU path.

    frame = CompiledFrame(model)             # compiles now (about 20 s the first time, seconds once cached)
    logits = frame(images, text_latent)      # (N, 3, 224, 224) float32 in [0, 1], (N, 256) -> (N, 2) float32

A frame costs the vision encoder and the head (the prompt's text latent is computed once per grasp in
float32). In bfloat16 the matrix products run on the CPU's AMX / AVX-512 BF16 units, and freezing lets
Inductor fold the weights into prepacked kernels and fuse the layer norms, GELUs and adds between
them: on the 2-core Xeon here a frame takes 7-9 ms against 16-17 ms for float32 eager torch
(`dronevla vla bench`), with P(close) within 0.05 of float32 on 5,120 held-out frames. Inductor
writes C++ and needs a compiler (gcc or clang) on the PATH.
"""

from __future__ import annotations

import copy


class CompileError(RuntimeError):
    """TorchInductor could not compile the model (most often: no C++ compiler)."""


class CompiledFrame:
    """Image batch + text latent -> logits, through a bfloat16 copy of `model` compiled with freezing."""

    def __init__(self, model, warmup: bool = True):
        import torch

        self.model = copy.deepcopy(model).eval().to(torch.bfloat16)
        self._fn = torch.compile(self._frame, dynamic=False)
        if warmup:
            size, dim = self.model.cfg.image_size, self.model.cfg.text_dim
            self(torch.zeros(1, 3, size, size), torch.zeros(1, dim))

    def _frame(self, images, text_latent):
        import torch

        v = self.model.vision(images.to(torch.bfloat16))
        return self.model.head(v, text_latent.to(torch.bfloat16)).float()

    def __call__(self, images, text_latent):
        import torch
        import torch._inductor.config

        # Inductor reads `freezing` when it compiles (the first call, or a new input shape); set here
        # rather than process-wide. (`torch.compile(options=...)` did not freeze: 9.8 ms, not 7.4.)
        with torch.inference_mode(), torch._inductor.config.patch(freezing=True):
            try:
                return self._fn(images, text_latent)
            except Exception as exc:  # Inductor raises many kinds; all mean "cannot run compiled"
                if type(exc).__name__ in ("BackendCompilerFailed", "InductorError", "CalledProcessError"):
                    raise CompileError(
                        f"TorchInductor could not compile TinyVLA ({type(exc).__name__}); the torch-bf16 "
                        "runtime needs a C++ compiler on the PATH (apt install g++), or use runtime torch"
                    ) from exc
                raise
