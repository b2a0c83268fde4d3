"""Image encoding off the control thread: a recorder whose camera images are encoded and written by a worker.

    with ThreadedRecorder(McapRecorder(path, metadata)) as rec:   # the same calls as McapRecorder
        rec.log_image("/camera/rgb", rgb, t)        # returns at once: a copy of rgb is queued
        rec.log("/mission/state", {...}, t)         # JSON is written at once, as before

JPEG / PNG encoding (about 1.5 ms a frame here) is what the mission loop paid for every camera frame;
OpenCV releases the GIL while it encodes, so on a second core it overlaps the physics and control.
Small JSON messages are written on the caller's thread (their dicts may hold live arrays, and a copy
would cost what the write does). One lock keeps the two writers off the file at the same time, and
each topic's messages stay in order. The worker encodes an image *outside* that lock
(`McapRecorder.encode_image`) and takes it only to write the bytes: while it held the lock through
the encode, the control thread's JSON writes waited behind it (0.45 s of a 42 s loop in a profile of
seed 0). A full queue waits at most `put_timeout_s`, then raises.
"""

from __future__ import annotations

import queue
import threading
from types import TracebackType
from typing import Any

import numpy as np

from dronevla_cli.record.recorder import RecorderError

_IMAGE_CALLS = ("log_image", "log_depth", "log_labels")


class ThreadedRecorder:
    """Wraps a recorder (`McapRecorder`): image calls go to a worker thread, the rest pass through."""

    def __init__(self, recorder: Any, max_queue: int = 256, put_timeout_s: float = 10.0,
                 drain_timeout_s: float = 30.0) -> None:  # fmt: skip
        self._rec = recorder
        self._lock = threading.Lock()
        self._queue: queue.Queue = queue.Queue(max_queue)
        self._put_timeout_s = put_timeout_s
        self._drain_timeout_s = drain_timeout_s
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="recorder-writer", daemon=True)
        self._thread.start()

    # --- the recorder's calls -------------------------------------------------------------------

    def log(self, topic: str, message: dict[str, Any], t: float) -> None:
        self._raise_pending()
        with self._lock:
            self._rec.log(topic, message, t)

    def log_pose(self, *args: Any, **kwargs: Any) -> None:
        self._raise_pending()
        with self._lock:
            self._rec.log_pose(*args, **kwargs)

    def log_image(self, topic: str, rgb: np.ndarray, t: float, **kwargs: Any) -> None:
        self._put("log_image", topic, rgb, t, kwargs)

    def log_depth(self, topic: str, depth_m: np.ndarray, t: float, **kwargs: Any) -> None:
        self._put("log_depth", topic, depth_m, t, kwargs)

    def log_labels(self, topic: str, labels: np.ndarray, t: float, **kwargs: Any) -> None:
        self._put("log_labels", topic, labels, t, kwargs)

    def flush(self) -> None:
        """Writes everything queued, then closes the current chunk."""
        self._drain()
        with self._lock:
            self._rec.flush()

    def close(self) -> None:
        """Writes everything queued, stops the worker and finishes the file; re-raises a worker error."""
        try:
            self._drain()
        finally:
            self._queue.put(None)
            self._thread.join(self._drain_timeout_s)
            with self._lock:
                self._rec.close()
        self._raise_pending()

    def __getattr__(self, name: str) -> Any:  # path, start_epoch_ns, closed, ...
        return getattr(self._rec, name)

    def __enter__(self) -> ThreadedRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:  # fmt: skip
        self.close()

    # --- the worker -----------------------------------------------------------------------------

    def _put(self, call: str, topic: str, array: np.ndarray, t: float, kwargs: dict) -> None:
        self._raise_pending()
        # A copy: the renderer may reuse its buffers for the next frame before the worker gets here.
        item = (call, topic, np.array(array, copy=True), t, kwargs)
        try:
            self._queue.put(item, timeout=self._put_timeout_s)
        except queue.Full:
            raise RecorderError(f"{topic}: the log writer fell {self._queue.maxsize} images behind for "
                                f"{self._put_timeout_s:.0f} s") from None  # fmt: skip

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                call, topic, array, t, kwargs = item
                if self._error is None:
                    self._write(call, topic, array, t, kwargs)
            except BaseException as exc:  # kept for the caller: a worker must not die silently
                self._error = exc
            finally:
                self._queue.task_done()

    def _write(self, call: str, topic: str, array: np.ndarray, t: float, kwargs: dict) -> None:
        """One queued image into the log; a colour image is encoded before the lock is taken."""
        if call == "log_image" and hasattr(self._rec, "encode_image"):
            frame_id = kwargs.pop("frame_id", "camera")
            data, fmt = self._rec.encode_image(topic, array, **kwargs)
            with self._lock:
                self._rec.log_encoded_image(topic, data, fmt, t, frame_id)
            return
        with self._lock:
            getattr(self._rec, call)(topic, array, t, **kwargs)

    def _drain(self) -> None:
        """Waits until the worker has written everything queued (at most `drain_timeout_s`)."""
        done = threading.Event()

        def wait() -> None:
            self._queue.join()
            done.set()

        threading.Thread(target=wait, daemon=True).start()
        if not done.wait(self._drain_timeout_s):
            raise RecorderError(f"the log writer did not finish within {self._drain_timeout_s:.0f} s")
        self._raise_pending()

    def _raise_pending(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err
