"""LogCamera plays back the frames of a dry-run's log as the mission saw them."""

import numpy as np
import pytest

from dronevla_cli.cameras.log_camera import LogCamera
from dronevla_cli.perception.errors import UnavailableError
from dronevla_cli.perception.oracle import OracleDetector
from dronevla_cli.record.reader import read_log

pytestmark = pytest.mark.timeout(120)


class _TickClock:
    """A Clock set by hand (a replay's position), for `latest()`."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


def _us(t: float) -> int:
    return int(round(t * 1e6))  # log times are integer nanoseconds: match frames to the microsecond


@pytest.fixture(scope="module")
def flown(quick_survey_flight):
    """(the read log, frames the mission perceived): a one-view survey, about 3 s of wall time
    (tests/conftest.py's quick_survey_flight, shared with the determinism test)."""
    r, capture = quick_survey_flight
    assert r.outcome == "surveyed"
    return read_log(r.log), capture.seen  # read once; LogCamera takes a path or a read log


def test_frames_round_trip_through_the_log(flown):
    log_path, seen = flown
    cam = LogCamera(log_path)
    frames = {_us(f.t): f for f in cam.frames()}
    assert len(seen) > 20 and set(seen) <= set(frames)
    n_depth = 0
    for t, orig in seen.items():
        back = frames[t]
        assert back.intrinsics == orig.intrinsics
        np.testing.assert_allclose(back.T_world_cam, orig.T_world_cam, rtol=0, atol=1e-12)
        assert back.rgb.shape == orig.rgb.shape and back.rgb.dtype == np.uint8
        # JPEG at quality 80: small per-pixel error, no shift.
        assert np.abs(back.rgb.astype(int) - orig.rgb.astype(int)).mean() < 4.0
        if back.depth_m.any():
            n_depth += 1
            kept = back.depth_m > 0
            expect = np.round(orig.depth_m[kept] * 1000.0) / 1000.0  # millimetre PNG
            np.testing.assert_allclose(back.depth_m[kept], expect, atol=1e-6)
            assert kept[::2, ::2].mean() > 0.5 * (orig.depth_m[::2, ::2] > 0).mean()
        if orig.segmentation is not None:
            np.testing.assert_array_equal(back.segmentation, orig.segmentation)
            assert back.objects == orig.objects
    assert n_depth >= len(seen) // 4  # the runner keeps the depth of every third frame


def test_the_oracle_sees_the_same_on_played_back_frames(flown):
    log_path, seen = flown
    cam = LogCamera(log_path)
    t = next(t for t, f in seen.items() if f.segmentation is not None)
    back = next(f for f in cam.frames() if _us(f.t) == t)
    det = OracleDetector(seed=0, box_noise_px=0.0, miss_rate=0.0, false_positive_rate=0.0)
    assert [d.label for d in det.detect(back, [])] == [d.label for d in det.detect(seen[t], [])]


def test_latest_follows_the_clock_or_steps_through(flown):
    log_path, _ = flown
    clock = _TickClock(-1.0)
    cam = LogCamera(log_path, clock=clock)
    times = cam.times
    assert cam.latest() is None  # before the first frame
    clock.t = float(times[5]) + 1e-4
    assert cam.latest().t == times[5]
    clock.t = 1e9
    assert cam.render().t == times[-1]
    stepper = LogCamera(log_path)
    got = [stepper.latest().t for _ in range(3)]
    assert got == list(times[:3])


def test_a_log_without_frames_or_a_bad_file_says_so(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not mcap at all")
    with pytest.raises(UnavailableError, match="cannot play back camera frames: .*not an MCAP file"):
        LogCamera(bad)
