"""Real motion capture through the `motioncapture` package (Vicon, OptiTrack, Qualisys, VRPN, ...).

    with MotionCaptureReader("vicon", "192.168.10.1", body="drone") as reader:
        t_s, p_room, q_room_body = reader.next_pose(timeout_s=1.0)

An optional extra (`pip install dronevla[mocap]`); MocapError with what to do when it is missing, when the
system does not answer, or when the body is not among the tracked ones. The library's calls block while
holding the GIL (its connect retries for ever), so it runs in a child process that sends each frame's
pose through a pipe: our side waits with timeouts and stays responsive.
"""

from __future__ import annotations

import multiprocessing as mp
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


def body_pose(bodies: dict, body: str, system: str) -> tuple[np.ndarray, np.ndarray]:
    """(p_room, q_room_body w x y z) of `body` in one frame's rigid bodies; MocapError if it is not there."""
    if body not in bodies:
        seen = ", ".join(sorted(bodies)) or "none"
        raise MocapError(f"body {body!r} is not tracked by {system} (tracked now: {seen})")
    rb = bodies[body]
    q = rb.rotation
    return np.asarray(rb.position, dtype=float), np.array([q.w, q.x, q.y, q.z], dtype=float)


def _reader_main(system: str, host: str, body: str, conn) -> None:
    """The child: connect, then one message per frame: ("pose", t, p, q) or ("error", text)."""
    try:
        mc = _import_motioncapture().connect(system, {"hostname": host})
        conn.send(("connected",))
        while True:
            mc.waitForNextFrame()
            t_s = time.time()
            try:
                p, q = body_pose(mc.rigidBodies, body, system)
            except MocapError as exc:
                conn.send(("error", str(exc)))
                continue
            conn.send(("pose", t_s, p.tolist(), q.tolist()))
    except Exception as exc:  # the library's own errors, reported by the parent
        conn.send(("error", f"{system} at {host}: {exc}"))


class MotionCaptureReader:
    """One rigid body's pose from a mocap system, read in a child process (see the module docstring)."""

    def __init__(self, system: str, host: str, body: str, connect_timeout_s: float = 5.0):
        if system not in SYSTEMS:
            raise MocapError(f"unknown mocap system {system!r}; one of: {', '.join(SYSTEMS)}")
        self.system, self.host, self.body = system, host, body
        self.connect_timeout_s = float(connect_timeout_s)
        self._proc = None
        self._conn = None

    def open(self) -> MotionCaptureReader:
        _import_motioncapture()  # a missing package fails here, with its message, not in the child
        parent, child = mp.get_context("spawn").Pipe(duplex=False)
        self._conn = parent
        self._proc = mp.get_context("spawn").Process(
            target=_reader_main, args=(self.system, self.host, self.body, child), daemon=True
        )
        self._proc.start()
        msg = self._receive(self.connect_timeout_s, f"no answer from {self.system} at {self.host}")
        if msg[0] != "connected":
            self.close()
            raise MocapError(msg[1])
        return self

    def _receive(self, timeout_s: float, what: str):
        if not self._conn.poll(timeout_s):
            self.close()
            raise MocapError(f"{what} within {timeout_s:g} s")
        return self._conn.recv()

    def next_pose(self, timeout_s: float = 1.0) -> tuple[float, np.ndarray, np.ndarray]:
        """(t_s wall clock, p_room, q_room_body w x y z) of the body in the next frame; MocapError if none
        came within `timeout_s` or the body is not tracked."""
        if self._conn is None:
            raise MocapError("the mocap reader is not open")
        msg = self._receive(timeout_s, f"no frame from {self.system}")
        if msg[0] == "error":
            raise MocapError(msg[1])
        return float(msg[1]), np.asarray(msg[2]), np.asarray(msg[3])

    def close(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and proc.is_alive():
            proc.kill()  # blocked inside the library: nothing gentler reaches it
            proc.join(timeout=5)
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> MotionCaptureReader:
        return self.open() if self._conn is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()
