"""The writer thread: images encoded off the caller's thread land in the log, in order, exactly; a
worker's failure reaches the caller; a full queue waits only so long."""

import threading

import numpy as np
import pytest

from dronevla_cli.record.reader import read_log
from dronevla_cli.record.recorder import McapRecorder, RecorderError
from dronevla_cli.record.writer_thread import ThreadedRecorder


def test_images_and_json_land_in_the_log_in_order_and_unchanged(tmp_path):
    path = tmp_path / "m.mcap"
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (24, 32, 3), dtype=np.uint8) for _ in range(20)]
    with ThreadedRecorder(McapRecorder(path, {"seed": 0})) as rec:
        for i, rgb in enumerate(frames):
            buf = rgb.copy()
            rec.log_image("/camera/rgb", buf, t=0.1 * i, lossless=True)
            buf[:] = 0  # the caller reuses its buffer at once: the queued copy must not change
            rec.log_depth("/camera/depth", np.full((24, 32), 1.5, np.float32), t=0.1 * i, decimate=1)
            rec.log("/mission/state", {"i": i}, t=0.1 * i)
    log = read_log(path)
    images = log.images("/camera/rgb")
    assert [round(t, 6) for t, _ in images] == [round(0.1 * i, 6) for i in range(20)]
    for (_, img), rgb in zip(images, frames, strict=True):
        assert np.array_equal(img.decode(), rgb)
    assert len(log.images("/camera/depth")) == 20 and [m["i"] for _, m in log.json("/mission/state")] == list(
        range(20)
    )


def test_a_bad_image_fails_in_the_worker_and_is_raised_to_the_caller(tmp_path):
    rec = ThreadedRecorder(McapRecorder(tmp_path / "m.mcap", {}))
    rec.log_depth("/camera/depth", np.zeros((2, 3, 4), np.float32), t=0.0)  # not (H, W): the worker raises
    with pytest.raises(RecorderError, match="expected an"):
        rec.flush()
    rec.log("/mission/state", {"ok": True}, t=0.1)  # reported once; the recorder goes on
    rec.close()
    assert read_log(tmp_path / "m.mcap").json("/mission/state")[0][1] == {"ok": True}


def test_a_stuck_writer_makes_the_caller_wait_only_put_timeout_s(tmp_path):
    gate = threading.Event()

    class Slow(McapRecorder):
        @staticmethod
        def encode_image(*a, **k):
            gate.wait(5.0)
            return McapRecorder.encode_image(*a, **k)

    rec = ThreadedRecorder(Slow(tmp_path / "m.mcap", {}), max_queue=1, put_timeout_s=0.2)
    img = np.zeros((4, 4, 3), np.uint8)
    rec.log_image("/a", img, 0.0)  # taken by the worker, which now waits
    rec.log_image("/a", img, 0.1)  # fills the queue
    with pytest.raises(RecorderError, match="fell 1 images behind"):
        rec.log_image("/a", img, 0.2)
    gate.set()
    rec.close()
    assert len(read_log(tmp_path / "m.mcap").images("/a")) == 2


def test_json_writes_do_not_wait_for_an_image_being_encoded(tmp_path):
    encoding, release = threading.Event(), threading.Event()

    class SlowEncode(McapRecorder):
        @staticmethod
        def encode_image(*a, **k):
            encoding.set()
            release.wait(5.0)  # the encode ends only after the JSON write below has returned
            return McapRecorder.encode_image(*a, **k)

    rec = ThreadedRecorder(SlowEncode(tmp_path / "m.mcap", {}))
    rec.log_image("/camera/rgb", np.zeros((8, 8, 3), np.uint8), 0.0)
    assert encoding.wait(5.0)
    writer = threading.Thread(target=rec.log, args=("/mission/state", {"i": 1}, 0.0))
    writer.start()
    writer.join(2.0)
    done = not writer.is_alive()  # False if the worker held the recorder's lock while encoding
    release.set()
    writer.join(5.0)
    rec.close()
    assert done
    log = read_log(tmp_path / "m.mcap")
    assert len(log.images("/camera/rgb")) == 1 and log.json("/mission/state")[0][1] == {"i": 1}
