"""A camera that plays back the frames of a recorded mission log, so perception can run on past flights.

    cam = LogCamera("logs/<mission>.mcap")
    for frame in cam.frames(): ...                 # every recorded frame, in order
    cam = LogCamera("logs/<mission>.mcap", clock=WallClock())
    frame = cam.latest()                           # the newest frame at or before clock.now()

A frame is rebuilt from what the runner records at the frame's time: the JPEG colour image,
/camera/info (intrinsics and T_world_cam) and, where one was logged, a depth image: the
full-resolution /camera/depth_grasp, else /camera/depth, which keeps every `decimate`-th pixel;
the pixels it did not keep are 0 (no measurement), as are frames logged without depth. Sim logs
also give back the segmentation and the world's objects, so the oracle detector runs on them too.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dronevla_cli.errors import UnavailableError
from dronevla_cli.record.reader import LogError, MissionLog, read_log, time_key
from dronevla_cli.types import CameraIntrinsics, Frame, ObjectInfo


def _intrinsics(info: dict) -> CameraIntrinsics:
    coeffs = tuple(float(c) for c in info.get("coeffs", (0.0,) * 5))
    return CameraIntrinsics(
        int(info["width"]),
        int(info["height"]),
        float(info["fx"]),
        float(info["fy"]),
        float(info["cx"]),
        float(info["cy"]),
        info.get("distortion", "none"),
        coeffs,
    )


class LogCamera:
    """`Camera` over a mission log's frames; `latest()` follows `clock` (log time), or steps without one."""

    def __init__(self, log: MissionLog | str | Path, clock: Any = None) -> None:
        if not isinstance(log, MissionLog):
            try:
                log = read_log(log)
            except LogError as exc:
                raise UnavailableError(f"cannot play back camera frames: {exc}") from None
        self.log = log
        self.clock = clock
        msgs = log.messages
        self._rgb = msgs.get("/camera/rgb", [])
        if not self._rgb:
            raise UnavailableError(f"{log.path}: the log holds no camera frames (/camera/rgb) to play back")
        self._info = {time_key(t): m for t, m in msgs.get("/camera/info", [])}
        # Full-resolution grasp depth wins over the decimated stream when both exist for a frame.
        self._depth = {time_key(t): m for t, m in msgs.get("/camera/depth", [])}
        self._depth.update({time_key(t): m for t, m in msgs.get("/camera/depth_grasp", [])})
        self._seg = {time_key(t): m for t, m in msgs.get("/truth/segmentation", [])}
        world = log.metadata.get("world", {})
        self._objects = tuple(
            ObjectInfo(o["name"], o["category"], o.get("color"), tuple(o.get("synonyms", ())))
            for o in world.get("objects", [])
        )
        self._times = np.array([t for t, _ in self._rgb])
        self._next = 0

    def __len__(self) -> int:
        return len(self._rgb)

    @property
    def has_segmentation(self) -> bool:
        """Whether the log holds segmentation (a sim dry-run's): the oracle detector can run on it."""
        return bool(self._seg)

    @property
    def times(self) -> np.ndarray:
        """Log time (s) of every frame, in order."""
        return self._times.copy()

    def frame(self, i: int) -> Frame | None:
        """Frame `i`, or None when its camera info is missing (a log cut off between the two)."""
        t, image = self._rgb[i]
        info = self._info.get(time_key(t))
        if info is None:
            return None
        rgb = image.decode()
        h, w = rgb.shape[:2]
        depth = np.zeros((h, w), np.float32)
        d = self._depth.get(time_key(t))
        if d is not None:
            k = max(int(d.decimate), 1)
            kept = d.decode()
            depth[::k, ::k][: kept.shape[0], : kept.shape[1]] = kept
        seg = self._seg.get(time_key(t))
        segmentation = None if seg is None else seg.decode() - 1  # the log stores 0 for "no object"
        return Frame(
            t=t,
            rgb=rgb,
            depth_m=depth,
            intrinsics=_intrinsics(info),
            T_world_cam=np.asarray(info["T_world_cam"], dtype=float),
            segmentation=segmentation,
            objects=self._objects if segmentation is not None else (),
        )

    def frames(self) -> Iterator[Frame]:
        """Every frame with camera info, in log order."""
        for i in range(len(self._rgb)):
            f = self.frame(i)
            if f is not None:
                yield f

    def latest(self) -> Frame | None:
        """With a clock: the newest frame at or before `clock.now()` (None before the first). Without:
        the next frame on each call, None after the last."""
        if self.clock is None:
            while self._next < len(self._rgb):
                self._next += 1
                f = self.frame(self._next - 1)
                if f is not None:
                    return f
            return None
        i = int(np.searchsorted(self._times, self.clock.now() + 1e-9, side="right")) - 1
        return None if i < 0 else self.frame(i)

    def render(self, segmentation: bool = True) -> Frame | None:  # noqa: ARG002 - the sim camera's signature
        """The mission runner's camera call: `latest()`."""
        return self.latest()
