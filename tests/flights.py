"""Flights more than one test file flies, with the hooks they share (tests/conftest.py's fixtures)."""

from __future__ import annotations

from pathlib import Path


class FrameCapture:
    """A read-only hook: every frame the mission perceived, by its time in microseconds (log times are
    integer nanoseconds). Hooks run before perception, so `ctx.frame` is the previous tick's frame."""

    def __init__(self) -> None:
        self.seen: dict[int, object] = {}

    def __call__(self, runner) -> None:
        f = runner.ctx.frame
        if f is not None:
            self.seen[int(round(f.t * 1e6))] = f


def fly_quick_survey(quick_survey: Path, log_dir: Path):
    """`survey the table`, seed 0, the one-view survey, frames captured: (launch result, FrameCapture)."""
    from dronevla_cli.mission.launch import launch

    capture = FrameCapture()
    r = launch("survey the table", seed=0, log_dir=log_dir, mission_path=quick_survey, hooks=[capture])
    return r, capture
