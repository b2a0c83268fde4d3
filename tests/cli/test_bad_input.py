"""Misuse of the commands as a careless or hostile user would: one line and the documented exit code,
never a traceback. Each case is fast (nothing flies)."""

import json
from pathlib import Path

import pytest
from mcap.writer import Writer
from typer.testing import CliRunner

from dronevla_cli import cli
from dronevla_cli.cli import app
from dronevla_cli.record.reader import METADATA_NAME
from dronevla_cli.record.recorder import McapRecorder

runner = CliRunner()


def _raw_log(path: Path, messages: list[tuple[str, bytes]], meta: object = None) -> Path:
    """A tagged dronevla log whose JSON channels carry exactly `messages` (any bytes)."""
    meta = {"format": "dronevla-mcap/1", "prompt": "p", "seed": 1} if meta is None else meta
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata(METADATA_NAME, {"metadata_json": json.dumps(meta)})
        channels: dict[str, int] = {}
        for i, (topic, data) in enumerate(messages):
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", 0)
            w.add_message(channels[topic], log_time=i * 10**8, data=data, publish_time=i * 10**8)
        w.finish()
    return path


JUNK = [b"\xff\xfe not json", b"[1, 2, 3]", b'"a string"', b"{}", b'{"to": 5}', b'{"p_world": "x"}',
        b'{"leg": "a", "waypoints": [[1, 2]]}', b'{"p_world": [1e400, 0, 0]}', b"null"]  # fmt: skip
TOPICS = ["/mission/state", "/mission/event", "/planning/path", "/vehicle/telemetry", "/truth/person",
          "/truth/handover", "/truth/target", "/truth/grasp", "/mission/summary", "/perception/detections",
          "/truth/objects"]  # fmt: skip


def test_replay_reports_junk_messages_as_gaps(tmp_path):
    good = [("/mission/state", b'{"to": "takeoff", "event": "start"}')]
    log = _raw_log(tmp_path / "junk.mcap", good + [(t, j) for t in TOPICS for j in JUNK])
    r = runner.invoke(app, ["replay", str(log), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["gaps"]["/mission/state"] == len(JUNK) and out["timeline"][0]["state"] == "takeoff"
    assert set(out["gaps"]) == set(TOPICS)
    r = runner.invoke(app, ["replay", str(log)])
    assert r.exit_code == 0 and "could not be read" in r.stdout
    r = runner.invoke(app, ["replay", str(log), "--plot", str(tmp_path / "new" / "p.png")])
    assert r.exit_code == 0 and (tmp_path / "new" / "p.png").stat().st_size > 10_000


TAG = {"format": "dronevla-mcap/1"}


@pytest.mark.parametrize("meta", [[1, 2], {**TAG, "mission": "x", "world": [1]},
                                  {**TAG, "mission": {"handover": {"distance_m": "far"}}}])
def test_replay_of_junk_metadata(tmp_path, meta):
    log = _raw_log(tmp_path / "m.mcap", [("/mission/state", b'{"to": "land", "event": null}')], meta)
    r = runner.invoke(app, ["replay", str(log), "--json"])
    assert r.exit_code in (0, 2), r.output
    assert r.exception is None or isinstance(r.exception, SystemExit)


def test_video_of_a_log_without_frames(tmp_path):
    log = tmp_path / "nf.mcap"
    with McapRecorder(log, {"prompt": "x"}) as rec:
        rec.log("/mission/state", {"to": "takeoff", "event": "start"}, 0.0)
    r = runner.invoke(app, ["replay", str(log), "--video", str(tmp_path / "v.mp4")])
    assert r.exit_code == 2 and "no camera frames" in r.stderr


@pytest.mark.parametrize("target", ["plot", "video"])
def test_outputs_that_cannot_be_written(tmp_path, target):
    log = tmp_path / "nf.mcap"
    with McapRecorder(log, {"prompt": "x"}) as rec:
        rec.log("/mission/state", {"to": "takeoff", "event": "start"}, 0.0)
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = runner.invoke(app, ["replay", str(log), f"--{target}", str(blocker / "sub" / "x.out")])
    assert r.exit_code == 2 and "cannot create the folder" in r.stderr
    r = runner.invoke(app, ["replay", str(log), f"--{target}", str(tmp_path)])
    assert r.exit_code == 2 and "is a folder" in r.stderr


@pytest.mark.parametrize(
    "args",
    [["run", "bring me the red cup", "--seed", "-1"], ["intent", "bring me the red cup", "--seed", "-1"],
     ["eval", "--seed", "-1"], ["sim", "serve", "--seed", "-1"], ["run", "x", "--seed", str(2**40)]],
)  # fmt: skip
def test_a_bad_seed_names_the_option(args):
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "--seed" in r.output


def test_an_unexpected_error_is_one_line_and_debug_shows_it(tmp_path, monkeypatch):
    """Fault injected: the mission loader raises something no handler expects."""
    import dronevla_cli.config as config

    def broken(path):
        raise RuntimeError("injected fault")

    monkeypatch.setattr(config, "load_mission", broken)
    r = runner.invoke(app, ["missions", "show", "survey"])
    assert r.exit_code == cli.EXIT_INTERNAL
    assert "internal error: RuntimeError: injected fault" in r.stderr and "--debug" in r.stderr
    assert r.stderr.count("\n") == 1
    r = runner.invoke(app, ["--debug", "missions", "show", "survey"])
    assert isinstance(r.exception, RuntimeError)  # --debug lets it through, with its traceback
    cli._debug["on"] = False


def test_an_os_error_on_a_user_path_is_a_usage_error(tmp_path):
    r = runner.invoke(app, ["logs", "list", "--dir", str(tmp_path / "nope")])
    assert r.exit_code == 2
    r = runner.invoke(app, ["eval", "--trials", "1", "--report", str(tmp_path / "no" / "r.md"), "--mission",
                            str(tmp_path / "missing.yaml")])  # fmt: skip
    assert r.exit_code == 2 and "file not found" in r.stderr


def test_pipes_and_devices_never_hang(tmp_path):
    import os

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for args in (["missions", "validate", str(fifo)], ["replay", str(fifo)], ["replay", "/dev/zero"],
                 ["run", "x", "--world", str(fifo)]):  # fmt: skip
        r = runner.invoke(app, args)
        assert r.exit_code == 2 and ("pipe" in r.stderr or "regular file" in r.stderr), (args, r.output)
