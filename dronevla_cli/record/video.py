"""The onboard camera as an MP4 with what the mission knew burnt in: boxes, target, state, gripper, time."""

from __future__ import annotations

import bisect
from pathlib import Path

import cv2
import numpy as np

from dronevla_cli.record.reader import MissionLog


class VideoError(ValueError):
    """No video can be written: no frames, a first frame that does not decode, a place it cannot go."""


class _Series:
    """The latest message of a topic at or before a time."""

    def __init__(self, msgs):
        self.t = [t for t, _ in msgs]
        self.m = [m for _, m in msgs]

    def at(self, t: float):
        i = bisect.bisect_right(self.t, t + 1e-9) - 1
        return self.m[i] if i >= 0 else None


def write_video(log: MissionLog, out: str | Path, fps: float = 15.0, progress=None) -> tuple[Path, int]:
    """Write the onboard frames as an MP4 (in sim time: frames repeat where the camera ran slower).

    Returns the path and the number of camera frames used."""
    frames = log.images("/camera/rgb") if log.messages.get("/camera/rgb") else []
    if not frames:
        raise VideoError(f"{log.path}: the log holds no camera frames: no video to write")
    states = _Series([(t, m["to"]) for t, m in log.messages.get("/mission/state", [])])
    tel = _Series(log.messages.get("/vehicle/telemetry", []))
    dets = _Series(log.messages.get("/perception/detections", []))
    target = next((m.get("label") for _, m in log.messages.get("/mission/event", [])
                   if m.get("kind") == "target_located"), None)  # fmt: skip
    try:
        first = frames[0][1].decode()
    except ValueError as exc:
        raise VideoError(f"{log.path}: the first camera frame does not decode: {exc}") from None
    h, w = first.shape[:2]
    out = Path(out)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        import os

        if not os.access(out.parent, os.W_OK):
            raise VideoError(f"cannot write {out}: the folder {out.parent} is not writable")
        raise VideoError(f"opencv cannot write {out} (no mp4v encoder in this opencv build?)")
    try:
        bgr = np.zeros((h, w, 3), np.uint8)
        for k, (t, img) in enumerate(frames):
            try:
                bgr = cv2.cvtColor(img.decode(), cv2.COLOR_RGB2BGR)
            except (ValueError, cv2.error):
                bgr = bgr.copy()  # a frame that does not decode repeats the last good one
            if bgr.shape[:2] != (h, w):
                bgr = cv2.resize(bgr, (w, h))
            _overlay(bgr, t, states.at(t), tel.at(t), dets.at(t), target)
            t_next = frames[k + 1][0] if k + 1 < len(frames) else t + 1.0 / fps
            for _ in range(max(1, round((t_next - t) * fps))):
                writer.write(bgr)
            if progress is not None:
                progress(k + 1, len(frames))
    finally:
        writer.release()
    return out, len(frames)


def _overlay(img: np.ndarray, t: float, state, tel, dets, target) -> None:
    for d in (dets or {}).get("detections", []):
        x0, y0, x1, y1 = (int(round(v)) for v in d["box_xyxy"])
        is_target = d.get("label") == target
        colour = (0, 0, 255) if is_target else (0, 200, 255)
        cv2.rectangle(img, (x0, y0), (x1, y1), colour, 2 if is_target else 1)
        label = f"{d.get('query', '')} {d.get('score', 0.0):.2f}"
        cv2.putText(img, label, (x0, max(10, y0 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    colour, 1, cv2.LINE_AA)  # fmt: skip
        if is_target:
            cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
            cv2.drawMarker(img, (cx, cy), (0, 0, 255), cv2.MARKER_CROSS, 12, 2)
    gripper = "-" if tel is None else ("closed" if tel.get("gripper_closed") else "open")
    lines = [f"t {t:6.2f} s  {state or ''}", f"gripper {gripper}"]
    cv2.rectangle(img, (0, 0), (img.shape[1], 30), (0, 0, 0), -1)
    for i, text in enumerate(lines):
        cv2.putText(
            img, text, (4, 12 + 13 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA
        )
