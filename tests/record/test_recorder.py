"""McapRecorder and read_log: round trips, metadata, refusals, and logs of killed runs."""

from __future__ import annotations

import dataclasses
import enum
import math
import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from dronevla_cli.record.reader import LogError, read_log
from dronevla_cli.record.recorder import McapRecorder, RecorderError

REPO_ROOT = Path(__file__).resolve().parents[2]
META = {
    "prompt": "bring me the red cup",
    "seed": np.int64(7),
    "backend": "sim",
    "mission_file": "missions/fetch_and_handover.yaml",
    "config": {"rates": {"control_hz": 50, "camera_hz": 15}, "geofence_m": [10.0, 10.0, 5.0]},
}


def _rgb_test_image(h: int = 120, w: int = 160) -> np.ndarray:
    """Smooth gradients (JPEG-friendly) with a pure red left edge and pure blue right edge."""
    yy, xx = np.mgrid[0:h, 0:w]
    rgb = np.stack([xx * 255 // w, yy * 255 // h, (xx + yy) * 255 // (w + h)], axis=-1).astype(np.uint8)
    rgb[:, :16] = (255, 0, 0)
    rgb[:, -16:] = (0, 0, 255)
    return rgb


def test_round_trip_json_pose_image_depth(tmp_path: Path) -> None:
    path = tmp_path / "mission.mcap"
    rgb = _rgb_test_image()
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.2, 10.0, (120, 160)).astype(np.float32)
    depth[0, 0], depth[0, 2], depth[2, 0], depth[2, 2] = np.nan, -1.0, np.inf, 70.0
    with McapRecorder(path, META) as rec:
        assert rec.path == path
        for i in range(5):
            rec.log(
                "/mission/state",
                {
                    "i": i,
                    "p_world": np.array([1.0, 2.0, 3.0]) * i,
                    "yaw_rad": np.float32(0.5),
                    "n": np.int64(i),
                    "ok": np.bool_(True),
                    "bad": float("nan"),
                    "nested": {"v": (1, 2)},
                },
                t=0.1 * i,
            )
        rec.log_pose("/vehicle/pose", np.array([1.0, -2.0, 3.5]), (0.9, 0.1, -0.2, 0.3), t=0.25)
        rec.log_image("/camera/rgb", rgb, t=0.3, frame_id="cam_optical")
        rec.log_depth("/camera/depth", depth, t=0.3)

    log = read_log(path)
    assert not log.truncated and log.error is None
    assert log.topics() == ["/camera/depth", "/camera/rgb", "/meta", "/mission/state", "/vehicle/pose"]

    states = log.json("/mission/state")
    assert [m["i"] for _, m in states] == list(range(5))
    assert [t for t, _ in states] == pytest.approx([0.1 * i for i in range(5)], abs=1e-9)
    t2, m2 = states[2]
    assert m2 == {
        "i": 2,
        "p_world": [2.0, 4.0, 6.0],
        "yaw_rad": 0.5,
        "n": 2,
        "ok": True,
        "bad": None,
        "nested": {"v": [1, 2]},
    }

    [(tp, p_world, q_wxyz)] = log.poses("/vehicle/pose")
    assert tp == pytest.approx(0.25)
    np.testing.assert_allclose(p_world, [1.0, -2.0, 3.5])
    np.testing.assert_allclose(q_wxyz, [0.9, 0.1, -0.2, 0.3])
    raw_pose = log.json("/vehicle/pose")[0][1]
    assert raw_pose["frame_id"] == "world"
    assert raw_pose["pose"]["orientation"] == {"x": 0.1, "y": -0.2, "z": 0.3, "w": 0.9}  # foxglove's order

    [(ti, img)] = log.images("/camera/rgb")
    assert ti == pytest.approx(0.3) and img.format == "jpeg" and img.frame_id == "cam_optical"
    assert img.stamp_ns == log.start_epoch_ns + 300_000_000
    decoded = img.decode()
    bgr = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(decoded, bgr[..., ::-1])
    assert decoded.shape == rgb.shape and decoded.dtype == np.uint8
    err = np.abs(decoded.astype(int) - rgb.astype(int))
    assert err.mean() < 3.0, err.mean()
    assert decoded[60, 4, 0] > 230 and decoded[60, 4, 2] < 25  # red stays red: RGB/BGR not swapped
    assert decoded[60, -4, 2] > 230 and decoded[60, -4, 0] < 25

    [(_, dimg)] = log.images("/camera/depth")
    assert dimg.format == "raw" and dimg.is_depth and dimg.decimate == 2
    assert log.channels["/camera/depth"].metadata["dronevla.encoding"] == "depth_mm_u16"
    assert log.channels["/camera/depth"].schema_name == "foxglove.RawImage"  # 16UC1: Foxglove shows it
    depth_m = dimg.decode()
    assert depth_m.dtype == np.float32 and depth_m.shape == (60, 80)
    expected_mm = np.rint(np.nan_to_num(depth[::2, ::2], nan=0.0, posinf=0.0) * 1000)
    expected_mm = np.clip(expected_mm, 0, 65535)
    np.testing.assert_array_equal(np.rint(depth_m.astype(np.float64) * 1000), expected_mm)
    assert depth_m[0, 0] == 0.0 and depth_m[0, 1] == 0.0 and depth_m[1, 0] == 0.0  # nan, negative, inf
    assert depth_m[1, 1] == pytest.approx(65.535)  # saturates


def test_metadata_is_in_the_file(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    with McapRecorder(path, META) as rec:
        start = rec.start_epoch_ns
    log = read_log(path)
    expected = {**META, "seed": 7}
    for key, value in expected.items():
        assert log.metadata[key] == value
    assert log.metadata["start_epoch_ns"] == start == log.start_epoch_ns
    assert log.metadata["format"].startswith("dronevla-mcap/")
    record = log.mcap_metadata["dronevla.mission"]
    assert record["prompt"] == META["prompt"] and record["seed"] == "7"  # strings, for Foxglove's panel
    [(t0, meta_msg)] = log.json("/meta")
    assert t0 == 0.0 and meta_msg["prompt"] == META["prompt"]


def test_standard_mcap_reader_opens_a_closed_file(tmp_path: Path) -> None:
    path = tmp_path / "std.mcap"
    with McapRecorder(path, META) as rec:
        rec.log("/a", {"x": 1}, t=1.0)
        rec.log_image("/img", _rgb_test_image(), t=1.5)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 3  # /meta, /a, /img
        topics = sorted(ch.topic for _, ch, _ in reader.iter_messages())
    assert topics == ["/a", "/img", "/meta"]


def test_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "exists.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        McapRecorder(path, META)
    assert path.read_bytes() == b"precious"


def test_two_recorders_in_one_process_keep_their_own_channels(tmp_path: Path) -> None:
    a = McapRecorder(tmp_path / "a.mcap", {"name": "a"})
    b = McapRecorder(tmp_path / "b.mcap", {"name": "b"})
    a.log("/x", {"who": "a"}, t=0.1)
    b.log("/x", {"who": "b"}, t=0.1)
    b.log("/only_b", {"who": "b"}, t=0.2)
    a.close()
    b.close()
    la, lb = read_log(a.path), read_log(b.path)
    assert [m for _, m in la.json("/x")] == [{"who": "a"}]
    assert [m for _, m in lb.json("/x")] == [{"who": "b"}]
    assert "/only_b" not in la.topics()


class _Phase(enum.Enum):
    APPROACH = "approach"


@dataclasses.dataclass(frozen=True)
class _Guard:
    name: str
    margin_m: np.float64


def test_enums_dataclasses_and_paths_are_logged_as_plain_json(tmp_path: Path) -> None:
    with McapRecorder(tmp_path / "e.mcap", {"mission": Path("missions/m.yaml")}) as rec:
        rec.log("/g", {"phase": _Phase.APPROACH, "guard": _Guard("geofence", np.float64(1.5)), 3: {4}}, t=1.0)
    log = read_log(tmp_path / "e.mcap")
    assert log.metadata["mission"] == "missions/m.yaml"
    assert log.json("/g")[0][1] == {
        "phase": "approach",
        "guard": {"name": "geofence", "margin_m": 1.5},
        "3": [4],
    }


def test_bad_metadata_leaves_no_file(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="not JSON-serialisable"):
        McapRecorder(tmp_path / "bad.mcap", {"x": object()})
    assert not (tmp_path / "bad.mcap").exists()


def test_misuse_raises_clear_errors(tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "r.mcap", {})
    rec.log("/x", {"a": 1}, t=0.0)
    with pytest.raises(RecorderError, match="already used for json"):
        rec.log_pose("/x", (0, 0, 0), (1, 0, 0, 0), t=0.1)
    with pytest.raises(RecorderError, match="uint8 RGB"):
        rec.log_image("/img", np.zeros((4, 4), np.uint8), t=0.1)
    with pytest.raises(RecorderError, match="not JSON-serialisable"):
        rec.log("/y", {"obj": object()}, t=0.1)
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(RecorderError, match="closed"):
        rec.log("/x", {"a": 2}, t=0.2)


def test_not_mcap_files_raise_log_error(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(LogError, match="not an MCAP file") as e:
        read_log(garbage)
    assert str(garbage) in str(e.value)

    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogError, match="empty"):
        read_log(empty)

    with pytest.raises(LogError, match="cannot open"):
        read_log(tmp_path / "missing.mcap")


def test_cut_files_read_as_a_prefix(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    with McapRecorder(path, META, chunk_size=4096) as rec:
        for i in range(400):
            rec.log("/n", {"i": i, "pad": "x" * 50}, t=i * 0.01)
    data = path.read_bytes()
    for frac in (0.0, 0.3, 0.6, 0.9, 0.999):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: max(8, int(len(data) * frac))])
        log = read_log(cut)
        assert log.truncated and log.error
        got = [m["i"] for _, m in log.messages.get("/n", [])]
        assert got == list(range(len(got)))
    assert len(got) > 300  # the last cut loses at most the final chunk


_CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from dronevla_cli.record.recorder import McapRecorder

    path, with_images, flush_s = sys.argv[1], sys.argv[2] == "1", float(sys.argv[3])
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (120, 160, 3), dtype=np.uint8) for _ in range(4)]
    rec = McapRecorder(path, {"prompt": "killed run"}, flush_interval_s=flush_s)
    for i in range(100_000):
        t = i * 0.005
        rec.log("/telemetry", {"i": i, "p_world": np.array([0.0, 0.0, 0.01 * i])}, t=t)
        if with_images and i % 4 == 0:
            rec.log_image("/camera/rgb", frames[i % len(frames)], t=t)
        print(i, flush=True)
        time.sleep(0.005)
    """
)


def _wait_for_line(proc: subprocess.Popen, target: int, timeout_s: float) -> int:
    """Reads the child's progress lines until it reports message `target`; returns the last seen."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    last = -1
    while last < target:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError(f"child reached message {last}, not {target}, within {timeout_s} s")
        ready, _, _ = select.select([proc.stdout], [], [], remaining)
        if not ready:
            continue
        line = proc.stdout.readline()
        if not line:
            raise RuntimeError(f"child exited early (rc={proc.wait(timeout=5)}): {proc.stderr.read()}")
        last = int(line)
    return last


@pytest.mark.parametrize(
    ("with_images", "flush_s", "slack"),
    [
        (True, 1.0, 60),  # images fill 32 KiB chunks every few frames
        (False, 0.25, 80),  # JSON alone would take ~20 s to fill a chunk: the timed flush bounds the loss
    ],
    ids=["json+images", "json-only-timed-flush"],
)
@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
def test_sigkilled_run_leaves_a_readable_log(
    tmp_path: Path, with_images: bool, flush_s: float, slack: int
) -> None:
    path = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(path), "1" if with_images else "0", str(flush_s)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=REPO_ROOT,
    )
    try:
        reached = _wait_for_line(proc, 300, timeout_s=15.0)  # ~1.5 s of logging
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.communicate(timeout=10)
    assert proc.returncode == -signal.SIGKILL

    log = read_log(path)
    assert log.truncated
    assert log.error  # says where reading stopped
    assert log.metadata["prompt"] == "killed run"
    got = [m["i"] for _, m in log.json("/telemetry")]
    assert got == list(range(len(got)))  # a gap-free prefix
    assert len(got) >= reached + 1 - slack, (len(got), reached)
    if with_images:
        frames = log.images("/camera/rgb")
        assert len(frames) >= (reached - slack) // 4
        assert frames[-1][1].decode().shape == (120, 160, 3)
    assert math.isclose(log.json("/telemetry")[-1][0], (len(got) - 1) * 0.005, abs_tol=1e-9)


def test_format_1_depth_and_labels_pngs_still_decode() -> None:
    """Logs written before format 2 hold depth and labels as 16-bit PNGs in CompressedImage."""
    from dronevla_cli.record.reader import ImageMessage

    mm = np.array([[0, 1234], [65535, 7]], dtype=np.uint16)
    png = cv2.imencode(".png", mm)[1].tobytes()
    depth = ImageMessage(png, "png", "camera", 0, "depth_mm_u16_png", 0.001, 2)
    assert depth.is_depth and depth.decode()[0, 1] == np.float32(1.234)
    labels = ImageMessage(png, "png", "camera", 0, "labels_u16_png")
    assert labels.is_labels and labels.decode().tolist() == mm.astype(np.int32).tolist()
    assert np.array_equal(depth.u16(), mm)
