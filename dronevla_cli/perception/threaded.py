"""Run a slow Detector in a worker thread at its own rate, so the control loop never waits for it.

    det = ThreadedDetector(GroundingDinoDetector("models/grounding-dino-tiny"), max_hz=5.0)
    dets = det.detect(frame, ["red cup"])   # returns at once: [] or the newest result not yet handed out
    frame_of_dets = det.result_frame        # the (earlier) frame those boxes belong to
    det.close()

`detect()` only leaves the frame for the worker (a newer frame replaces one not yet started, per
query set) and hands back a finished result once; boxes must be localised with `result_frame`,
whose depth and camera pose they were computed on. A failure inside the worker is counted and
reported through `on_result`, never raised into the control loop: the mission's detection-freshness
guard deals with a detector that stops answering.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from dronevla_cli.types import Detection, Frame


class ThreadedDetector:
    """Wraps any `Detector`; `on_result(info)` is called on the caller's thread for every result handed out.

    `info` holds frame_t, queries, n (detections), latency_ms (the inner detector's time) and
    age_ms (from submission until the result was ready), or error for a frame the detector failed on.
    """

    def __init__(
        self,
        inner: Any,
        max_hz: float | None = None,
        on_result: Callable[[dict], None] | None = None,
        poll_s: float = 0.05,
    ) -> None:
        self.inner = inner
        self.min_period_s = 0.0 if not max_hz else 1.0 / max_hz
        self.on_result = on_result
        self.poll_s = poll_s
        self.result_frame: Frame | None = None
        self.errors = 0
        self.results = 0
        self._pending: dict[tuple[str, ...], tuple[Frame, float]] = {}
        self._done: dict[tuple[str, ...], tuple[Frame, list[Detection], dict]] = {}
        self._cv = threading.Condition()
        self._stop = threading.Event()
        self._busy = False
        self._thread = threading.Thread(target=self._work, name="detector", daemon=True)
        self._thread.start()

    def detect(self, frame: Frame, queries: list[str]) -> list[Detection]:
        """Never blocks for inference: queue `frame`, return the newest unseen result for these queries."""
        key = tuple(queries)
        with self._cv:
            self._pending[key] = (frame, time.perf_counter())
            self._cv.notify()
            done = self._done.pop(key, None)
        if done is None:
            self.result_frame = None
            return []
        self.result_frame, dets, info = done
        if self.on_result is not None:
            self.on_result(info)
        return dets

    @property
    def busy(self) -> bool:
        """Whether the worker is running the inner detector right now."""
        return self._busy

    def _work(self) -> None:
        last = -float("inf")
        while not self._stop.is_set():
            with self._cv:
                if not self._pending:
                    self._cv.wait(self.poll_s)
                    continue
                # The query set waiting longest goes first, so an inventory call is not starved.
                key = min(self._pending, key=lambda k: self._pending[k][1])
                frame, t_submit = self._pending.pop(key)
                self._busy = True
            wait = last + self.min_period_s - time.perf_counter()
            if wait > 0 and self._stop.wait(wait):
                break
            t0 = time.perf_counter()
            info: dict = {"frame_t": frame.t, "queries": list(key)}
            try:
                dets = list(self.inner.detect(frame, list(key)))
                info["n"] = len(dets)
            except Exception as exc:  # noqa: BLE001 - any failure of a model must not stop the worker
                dets = []
                self.errors += 1
                info["error"] = f"{type(exc).__name__}: {exc}"
            last = time.perf_counter()
            info["latency_ms"] = 1e3 * (last - t0)
            info["age_ms"] = 1e3 * (last - t_submit)
            with self._cv:
                self._done[key] = (frame, dets, info)
                self._busy = False
                self.results += 1

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop the worker; waits up to `timeout_s` for an inference in progress to end."""
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        self._thread.join(timeout_s)

    def __enter__(self) -> ThreadedDetector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TimedDetector:
    """Runs a Detector in the caller's thread and reports each call's latency like `ThreadedDetector`.

    For the dry-run: the sim clock stands still while the model runs, so a slow detector costs
    wall time but no sim time and the mission stays deterministic.
    """

    def __init__(self, inner: Any, on_result: Callable[[dict], None] | None = None) -> None:
        self.inner = inner
        self.on_result = on_result
        self.result_frame: Frame | None = None
        self.errors = 0

    def detect(self, frame: Frame, queries: list[str]) -> list[Detection]:
        """The inner detector's answer for `frame`; a failure is counted and reported, and gives []."""
        t0 = time.perf_counter()
        info: dict = {"frame_t": frame.t, "queries": list(queries)}
        try:
            dets = list(self.inner.detect(frame, queries))
            info["n"] = len(dets)
        except Exception as exc:  # noqa: BLE001 - as in the worker: a failed frame gives no detections
            dets = []
            self.errors += 1
            info["error"] = f"{type(exc).__name__}: {exc}"
        self.result_frame = frame
        info["latency_ms"] = info["age_ms"] = 1e3 * (time.perf_counter() - t0)
        if self.on_result is not None:
            self.on_result(info)
        return dets

    def close(self) -> None:
        """Nothing to stop (the same interface as ThreadedDetector)."""
