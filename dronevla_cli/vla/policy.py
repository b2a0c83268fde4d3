"""TinyVLA as a `GraspPolicy`, the geometric cross-check that vetoes its impossible closes, and a worker
thread for real flights.

    policy = TinyVLAGraspPolicy()                              # the shipped checkpoint, torch on the CPU
    checked = CheckedGraspPolicy(policy, GeometricGraspPolicy(gripper, T_body_cam))
    action = checked.act(frame, "red cup", detection=det)      # action.details: both decisions, the veto
    live = AsyncGraspPolicy(checked); action = live.act(...)   # never waits: the latest finished decision

The sim calls the policy synchronously (deterministic); a real flight wraps it in `AsyncGraspPolicy`
so the control loop never waits on inference.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, get_args

import numpy as np

from dronevla_cli.config import GraspRuntime
from dronevla_cli.types import Detection, Frame, GraspAction, GripperCommand
from dronevla_cli.vla.preprocess import to_model_image

RUNTIMES = get_args(GraspRuntime)  # the runtimes a platform config may name
# One intra-op thread: on these 2 shared cores a second one only waits for a core another process
# holds (a float32 grasp frame took 161 ms p50 on 2 threads beside other work, 44 ms on 1).
DEFAULT_THREADS = 1


class TinyVLAGraspPolicy:
    """`GraspPolicy` from the image and the prompt alone: Close when P(close) >= `threshold`."""

    def __init__(self, checkpoint: Path | str | None = None, runtime: str = "auto",
                 threshold: float | None = None, threads: int = DEFAULT_THREADS,
                 onnx_path: Path | str | None = None, int8_path: Path | str | None = None,
                 student_path: Path | str | None = None):  # fmt: skip
        """`threshold` None: the checkpoint's calibrated one (else 0.5). `runtime="auto"`: see
        `runtime.resolve_runtime` (`self.runtime` says what it chose, `self.runtime_reason` why).
        `runtime="onnx"` runs `onnx_path` (exported from the same checkpoint), or exports one now;
        `"onnx-int8"` runs `int8_path` (default: the shipped int8 frame model; it must have been
        quantised from this checkpoint); `"openvino-bf16"` the shipped float32 frame graph of this
        checkpoint on OpenVINO in bfloat16 (`openvino_frame.py`); `"openvino-student"` the student
        distilled from this checkpoint (`student_path`, default the shipped one; `student.py`) in
        float32 on OpenVINO, with the student's threshold and weights; `"torch-bf16"` compiles a
        bfloat16 copy now (`compiled.CompiledFrame`: about 20 s, then about half float32's latency)."""
        import torch

        from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT, load_checkpoint
        from dronevla_cli.vla.runtime import resolve_runtime
        from dronevla_cli.vla.tokenizer import ByteTokenizer

        if runtime not in RUNTIMES:
            raise ValueError(f"unknown TinyVLA runtime {runtime!r}; use one of {', '.join(RUNTIMES)}")
        torch.set_num_threads(threads)
        self.runtime, self.runtime_reason = resolve_runtime(runtime, checkpoint, int8_path)
        runtime = self.runtime
        if runtime == "openvino-student":  # the student stands in for `checkpoint`: its own weights
            from dronevla_cli.vla.student import SHIPPED_STUDENT, check_student

            student = check_student(student_path or SHIPPED_STUDENT, checkpoint or SHIPPED_CHECKPOINT)
            checkpoint = student
        self.model, self.meta = load_checkpoint(checkpoint)
        self.tokenizer = ByteTokenizer(self.model.cfg.max_prompt_tokens)
        self.threshold = float(
            threshold if threshold is not None else self.meta["train"].get("threshold", 0.5)
        )
        self._onnx = None
        self._compiled = None
        self._frame: Any = None  # a frame graph (int8 or OpenVINO): image + text latent -> logits
        if runtime == "torch-bf16":
            from dronevla_cli.vla.compiled import CompiledFrame

            self._compiled = CompiledFrame(self.model)
        if runtime == "onnx-int8":
            from dronevla_cli.vla.int8 import SHIPPED_INT8, OnnxFrame, check_int8_model

            path = check_int8_model(int8_path or SHIPPED_INT8, checkpoint or SHIPPED_CHECKPOINT)
            self._frame = OnnxFrame(path, threads=threads)
        if runtime == "openvino-bf16":
            from dronevla_cli.vla.openvino_frame import SHIPPED_FLOAT_FRAME, OpenVinoFrame, check_float_frame

            path = check_float_frame(SHIPPED_FLOAT_FRAME, checkpoint or SHIPPED_CHECKPOINT)
            self._frame = OpenVinoFrame(path, threads=threads)
        if runtime == "openvino-student":
            from dronevla_cli.vla.openvino_frame import OpenVinoFrame
            from dronevla_cli.vla.student import frame_path

            self._frame = OpenVinoFrame(frame_path(student), threads=threads, precision="f32")
        if runtime == "onnx":
            import tempfile

            from dronevla_cli.vla.onnx_export import OnnxTinyVLA, export_onnx

            if onnx_path is not None:
                self._onnx = OnnxTinyVLA(onnx_path, threads=threads)
            else:
                with tempfile.TemporaryDirectory() as tmp:
                    self._onnx = OnnxTinyVLA(export_onnx(self.model, Path(tmp) / "m.onnx"), threads=threads)
        # The prompt of a grasp does not change between frames: its tokens, and (torch) its text
        # latent, are computed once, so each frame costs only the vision encoder and the head.
        self._prompt_cache: tuple[str, np.ndarray, np.ndarray, object, object] | None = None

    def _prompt(self, prompt: str) -> tuple[np.ndarray, np.ndarray, object]:
        import torch

        if self._prompt_cache is None or self._prompt_cache[0] != prompt:
            ids, mask = self.tokenizer.encode([prompt])
            latent = None
            if self._onnx is None:
                with torch.inference_mode():
                    latent = self.model.text(torch.from_numpy(ids), torch.from_numpy(mask))
            self._prompt_cache = (prompt, ids, mask, latent, None if latent is None else latent.numpy())
        return self._prompt_cache[1:4]

    def p_close(self, image: np.ndarray, prompt: str) -> float:
        """P(Close) for one 224 x 224 RGB uint8 image (after `to_model_image`) and a prompt."""
        import torch

        ids, mask, text_latent = self._prompt(prompt)
        if hasattr(self._frame, "p_close"):  # OpenVINO: uint8 in, the prompt's latent bound once
            assert self._prompt_cache is not None  # set by _prompt just above
            return self._frame.p_close(image, self._prompt_cache[4])
        x = np.ascontiguousarray(image.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
        if self._onnx is not None:
            logits = self._onnx(x, ids, mask)[0]
        elif self._frame is not None:
            logits = self._frame(x, text_latent.numpy())[0]
        else:
            with torch.inference_mode():
                if self._compiled is not None:
                    logits = self._compiled(torch.from_numpy(x), text_latent)[0].numpy()
                else:
                    logits = self.model.head(self.model.vision(torch.from_numpy(x)), text_latent)[0].numpy()
        e = np.exp(logits - logits.max())
        return float(e[1] / e.sum())

    def act(self, frame: Frame, prompt: str, detection: Detection | None = None) -> GraspAction:
        """`GraspPolicy.act`: the detection is not used; the model finds the named object itself."""
        p = self.p_close(to_model_image(frame.rgb), prompt)
        close = p >= self.threshold
        return GraspAction(GripperCommand.CLOSE if close else GripperCommand.OPEN, p if close else 1.0 - p,
                           f"TinyVLA P(close) {p:.3f}", details={"vla_p_close": round(p, 4)})  # fmt: skip


class ConfirmedGraspPolicy:
    """A Close that stands only once the inner policy has said Close on `frames` frames in a row.

    One frame's Close is the model's single opinion; on an approach the object changes little
    between frames, so a Close repeated on consecutive frames (at 15 Hz, 2 frames are 0.07 s apart)
    filters isolated false alarms at almost no cost in time. Frames further apart than `max_gap_s`
    (a retry after a back-off), or a new prompt, start the count again. State is per instance: the
    factory makes one per mission around the shared, cached model.
    """

    def __init__(self, policy, frames: int = 2, max_gap_s: float = 0.5):
        if frames < 1:
            raise ValueError("frames must be at least 1")
        self.policy = policy
        self.frames = int(frames)
        self.max_gap_s = float(max_gap_s)
        self._run = 0
        self._last: tuple[float, str] | None = None  # (frame time, prompt) of the previous call

    def act(self, frame: Frame, prompt: str, detection: Detection | None = None) -> GraspAction:
        a = self.policy.act(frame, prompt, detection=detection)
        fresh = self._last is None or self._last[1] != prompt or frame.t - self._last[0] > self.max_gap_s
        self._last = (frame.t, prompt)
        self._run = (1 if fresh else self._run + 1) if a.command == GripperCommand.CLOSE else 0
        details = {**a.details, "close_run": self._run}
        if a.command == GripperCommand.CLOSE and self._run < self.frames:
            reason = f"{a.reason}; Close {self._run} of {self.frames} frames"
            return GraspAction(GripperCommand.OPEN, 0.5, reason, details=details)
        return GraspAction(a.command, a.confidence, a.reason, details=details)


class CheckedGraspPolicy:
    """A learned policy whose Close stands only if the geometric policy finds it possible.

    "Impossible" is geometry not placing the target inside the capture zone by its margin (the
    factory uses the geometric policy's own 1.2 cm). Without a detection or depth it cannot judge
    and lets the Close stand. `details` of the result record both decisions and whether it vetoed.
    With `veto=False` (`--policy vla-only`) the learned policy alone decides: geometry is asked on
    every frame and only recorded (`geometric_command`), so each decision can be scored afterwards.
    """

    def __init__(self, learned, geometric, veto: bool = True):
        self.learned = learned
        self.geometric = geometric
        self.veto = veto

    def act(self, frame: Frame, prompt: str, detection: Detection | None = None) -> GraspAction:
        a = self.learned.act(frame, prompt, detection=detection)
        details = {**a.details, "vla_command": a.command.value, "vla_confidence": round(a.confidence, 4)}
        if a.command != GripperCommand.CLOSE and self.veto:
            return GraspAction(a.command, a.confidence, a.reason, details={**details, "veto": False})
        g = self.geometric.act(frame, prompt, detection=detection)
        judged = detection is not None and g.reason.startswith("target at")
        details.update(geometric_command=g.command.value, geometric_reason=g.reason)
        if self.veto and judged and g.command == GripperCommand.OPEN:
            reason = f"{a.reason}; vetoed by geometry: {g.reason}"
            return GraspAction(GripperCommand.OPEN, g.confidence, reason, details={**details, "veto": True})
        return GraspAction(a.command, a.confidence, a.reason, details={**details, "veto": False})


class AsyncGraspPolicy:
    """Runs a policy on a worker thread; `act` hands over the newest frame and returns at once.

    The result is the newest finished decision if it is no older than `max_age_s` (wall time), else
    Open ("no fresh decision"). A frame waiting when a newer one arrives is dropped, never queued.
    """

    def __init__(self, policy, max_age_s: float = 0.3, clock=time.monotonic):
        self.policy = policy
        self.max_age_s = float(max_age_s)
        self._clock = clock
        self._cv = threading.Condition()
        self._pending: tuple[Frame, str, Detection | None] | None = None
        self._result: tuple[float, float, GraspAction] | None = None  # (done at, frame t, action)
        self._stop = False
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="grasp-policy", daemon=True)
        self._thread.start()

    def act(self, frame: Frame, prompt: str, detection: Detection | None = None) -> GraspAction:
        with self._cv:
            self._pending = (frame, prompt, detection)
            self._cv.notify()
            result = self._result
        if result is None or self._clock() - result[0] > self.max_age_s:
            return GraspAction(GripperCommand.OPEN, 1.0, "no fresh grasp decision yet")
        done_at, frame_t, action = result
        return GraspAction(action.command, action.confidence, action.reason,
                           details={**action.details, "decided_on_frame_t": frame_t})  # fmt: skip

    def _work(self) -> None:
        while True:
            with self._cv:
                while self._pending is None and not self._stop:
                    self._cv.wait(timeout=0.5)
                if self._stop:
                    return
                frame, prompt, det = self._pending
                self._pending = None
            try:
                action = self.policy.act(frame, prompt, detection=det)
            except Exception as exc:  # a failing model must not kill the thread silently
                self.error = exc
                action = GraspAction(GripperCommand.OPEN, 1.0, f"grasp policy failed: {exc}")
            with self._cv:
                self._result = (self._clock(), frame.t, action)

    def close(self, timeout_s: float = 2.0) -> bool:
        """Stop the worker; True if it ended within `timeout_s`."""
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout_s)
        return not self._thread.is_alive()
