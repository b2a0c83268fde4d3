"""The distilled student: TinyVLA's sizes over a 112 x 112 view, taught by the shipped 224 x 224 model.

    dronevla vla train --data ... --out runs/student --config config/vla/train_student.yaml

A grasp frame of the paper's model costs the vision encoder over 196 patches: about 16 ms of one
core of an AVX2 CPU even in int8 (README, "Speed"). The student (`TinyVLAConfig(input_pool=2)`)
averages the same 224 x 224 input over 2 x 2 blocks first, so its encoder reads 49 patches: about a
quarter of the work. It starts from the teacher's weights (the convolutional stem does not care about
the size; the position table is resized here, `resize_positions`), keeps the teacher's text encoder
(`freeze_text`: the same prompt latent), and is trained on the label and on the teacher's softened
probabilities (`Distiller`), which carry what the teacher learned about how near the edge a frame is.

The teacher's vision latent of each image is computed once before training (its head and text
encoder are cheap and run per batch, so a prompt swap's teacher answer is the teacher's for that
prompt).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def resize_positions(state: dict, grid: int) -> dict:
    """`state` (a TinyVLA state dict) with its vision position table resized to `grid` x `grid` patches.

    The class token's position is kept; the patch positions are area-averaged (a 14 x 14 table to
    7 x 7 averages 2 x 2 blocks: each student patch covers those four teacher patches). Unchanged
    where the table already has that size."""
    import torch

    pos = state["vision.pos"]
    n = pos.shape[1] - 1
    old = int(round(n**0.5))
    if old * old != n:
        raise ValueError(f"the position table has {n} patch positions, not a square grid")
    if old == grid:
        return state
    dim = pos.shape[2]
    table = pos[0, 1:].reshape(old, old, dim).permute(2, 0, 1)[None]
    resized = torch.nn.functional.adaptive_avg_pool2d(table, grid)[0].permute(1, 2, 0)
    resized = resized.reshape(1, grid * grid, dim)
    return {**state, "vision.pos": torch.cat([pos[:, :1], resized], dim=1).contiguous()}


def teacher_latents(teacher, images: np.ndarray, log: Callable[[str], None] = print,
                    batch_size: int = 16) -> np.ndarray:  # fmt: skip
    """The teacher's vision latent (its class token, N x vision_dim) of each uint8 image, computed on
    OpenVINO in float32 where it is installed (about three times torch's rate on these cores), else
    in torch."""
    import torch

    t0, n = time.perf_counter(), len(images)
    out = np.empty((n, teacher.cfg.vision_dim), dtype=np.float32)
    run = _openvino_vision(teacher, batch_size)
    for k in range(0, n, batch_size):
        chunk = images[k : k + batch_size]
        if run is not None and len(chunk) == batch_size:
            out[k : k + batch_size] = run(chunk)
        else:
            with torch.inference_mode():
                out[k : k + len(chunk)] = teacher.vision(
                    torch.from_numpy(chunk).permute(0, 3, 1, 2).float().div_(255.0)
                ).numpy()
        done = min(n, k + batch_size)
        if done == n or (k // batch_size) % 200 == 0:
            log(f"teacher latents: {done}/{n} images, {time.perf_counter() - t0:.0f} s")
    return out


def _openvino_vision(teacher, batch: int):
    """A function (batch, H, W, 3) uint8 -> the teacher's vision latents, on OpenVINO; None without it."""
    import copy
    import tempfile
    from pathlib import Path

    import torch

    from dronevla_cli.vla.openvino_frame import openvino_available

    if not openvino_available():
        return None
    import openvino as ov

    class Vision(torch.nn.Module):
        def __init__(self, vision):
            super().__init__()
            self.vision = vision

        def forward(self, images_u8):
            return self.vision(images_u8.permute(0, 3, 1, 2).float() / 255.0)

    size = teacher.cfg.image_size
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "vision.onnx"
        example = torch.randint(0, 256, (batch, size, size, 3), dtype=torch.uint8)
        # Traced with autograd on (a copy that wants gradients): otherwise torch swaps in a fused
        # encoder kernel ONNX has no op for.
        vision = copy.deepcopy(teacher.vision).requires_grad_(True)
        with torch.enable_grad():
            torch.onnx.export(Vision(vision).eval(), (example,), str(path), input_names=["image"],
                              output_names=["latent"], opset_version=17, dynamo=False)  # fmt: skip
        compiled = ov.Core().compile_model(str(path), "CPU", {"INFERENCE_PRECISION_HINT": "f32",
                                                               "PERFORMANCE_HINT": "LATENCY"})  # fmt: skip
    request = compiled.create_infer_request()
    return lambda chunk: np.array(request.infer([np.ascontiguousarray(chunk)])[compiled.output(0)], copy=True)


class Distiller:
    """The teacher's answers for training frames, and the student's loss against them.

    `images`: the dataset's image rows (N, 224, 224, 3) uint8; `image_of`: the image row of each frame
    where frames share images (prompt swaps), else None."""

    def __init__(self, teacher_path, images: np.ndarray, image_of: np.ndarray | None, temperature: float,
                 log: Callable[[str], None] = print, batch_size: int = 16):  # fmt: skip
        import torch

        from dronevla_cli.vla.checkpoint import load_checkpoint

        self.teacher, _ = load_checkpoint(teacher_path)
        self.teacher.requires_grad_(False)
        self.temperature = float(temperature)
        self.image_of = image_of
        self.latents = torch.from_numpy(teacher_latents(self.teacher, images, log, batch_size))

    def teacher_logits(self, ids, mask, frames: np.ndarray):
        """The teacher's logits (B, 2) for these frames (indices into the dataset's frames)."""
        import torch

        rows = frames if self.image_of is None else self.image_of[frames]
        with torch.no_grad():
            latents = self.latents[torch.from_numpy(np.asarray(rows))]
            return self.teacher.head(latents, self.teacher.text(ids, mask))

    def loss(self, student_logits, ids, mask, frames: np.ndarray):
        """KL(teacher || student) of the {Open, Close} probabilities at the temperature, times its square
        (Hinton et al. 2015: keeps the gradient's size independent of the temperature)."""
        import torch.nn.functional as F  # noqa: N812

        tau = self.temperature
        target = F.softmax(self.teacher_logits(ids, mask, frames) / tau, dim=-1)
        kl = F.kl_div(F.log_softmax(student_logits / tau, dim=-1), target, reduction="batchmean")
        return kl * tau * tau
