"""Real motion capture through the `motioncapture` package (Vicon, OptiTrack, Qualisys, VRPN, ...).

    with MotionCaptureReader("vicon", "192.168.10.1", body="drone") as reader:
        t_s, p_room, q_room_body = reader.next_pose(timeout_s=1.0)

An optional extra (`pip install dronevla[mocap]`); MocapError with what to do when it is missing, when the
system does not answer, or when the body is not among the tracked ones.
"""

from __future__ import annotations

import threading
import time

import numpy as np

SYSTEMS = ("vicon", "optitrack", "optitrack_closed_source", "qualisys", "vrpn", "motionanalysis", "nokov")


class MocapError(RuntimeError):
    """The mocap cannot be read; the message says why and what to do."""


def _import_motioncapture():
    try:
        import motioncapture
    except ImportError:
        raise MocapError("reading a motion capture system needs the `motioncapture` package: "
                         "pip install 'dronevla[mocap]'") from None  # fmt: skip
    return motioncapture


class MotionCaptureReader:
    """One rigid body's pose from a mocap system; the library's blocking calls run with a timeout."""

    def __init__(self, system: str, host: str, body: str, connect_timeout_s: float = 5.0):
        if system not in SYSTEMS:
            raise MocapError(f"unknown mocap system {system!r}; one of: {', '.join(SYSTEMS)}")
        self.system, self.host, self.body = system, host, body
        self.connect_timeout_s = float(connect_timeout_s)
        self._mc = None

    def open(self) -> MotionCaptureReader:
        mc_lib = _import_motioncapture()
        self._mc = self._with_timeout(lambda: mc_lib.connect(self.system, {"hostname": self.host}),
                                      self.connect_timeout_s, f"no answer from {self.system} at {self.host}")
        return self

    @staticmethod
    def _with_timeout(fn, timeout_s: float, what: str):
        """The library blocks (it retries the connection for ever): run it on a daemon thread."""
        box: dict = {}

        def call() -> None:
            try:
                box["value"] = fn()
            except Exception as exc:  # the library's own error, reported below
                box["error"] = exc

        worker = threading.Thread(target=call, daemon=True)
        worker.start()
        worker.join(timeout_s)
        if "error" in box:
            raise MocapError(f"{what}: {box['error']}")
        if "value" not in box:
            raise MocapError(f"{what} within {timeout_s:g} s")
        return box["value"]

    def next_pose(self, timeout_s: float = 1.0) -> tuple[float, np.ndarray, np.ndarray]:
        """(t_s, p_room, q_room_body w x y z) of the body in the next frame; MocapError if not tracked."""
        if self._mc is None:
            raise MocapError("the mocap reader is not open")
        self._with_timeout(self._mc.waitForNextFrame, timeout_s, f"no frame from {self.system}")
        t_s = time.monotonic()
        bodies = self._mc.rigidBodies
        if self.body not in bodies:
            seen = ", ".join(sorted(bodies)) or "none"
            raise MocapError(f"body {self.body!r} is not tracked by {self.system} (tracked now: {seen})")
        rb = bodies[self.body]
        q = rb.rotation
        return t_s, np.asarray(rb.position, dtype=float), np.array([q.w, q.x, q.y, q.z], dtype=float)

    def close(self) -> None:
        self._mc = None  # the library closes its socket when the object goes

    def __enter__(self) -> MotionCaptureReader:
        return self.open() if self._mc is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()
