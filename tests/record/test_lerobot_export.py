"""`logs export --lerobot`: three real flights as LeRobotDataset v3.0 episodes, one frame per control tick."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.record import topics as tp
from dronevla_cli.record.reader import time_key
from dronevla_cli.record.replay import open_log
from tests.lerobot_v3_spec import v3_problems

runner = CliRunner()


@pytest.fixture(scope="module")
def flights(flight_logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("lerobot") / "flights"
    r = runner.invoke(app, ["logs", "export", *map(str, flight_logs), "--lerobot", str(out), "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.stdout)


def test_three_flights_pass_the_v3_structure_check(flights):
    out, report = flights
    assert report["episodes"] == 3 and report["skipped"] == [] and report["fps"] == 50
    assert v3_problems(out) == []
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"]["observation.images.camera"]["dtype"] == "image"
    features = info["features"]
    assert features["action"]["shape"] == [10] and features["observation.state"]["shape"] == [8]


def test_each_tick_holds_the_telemetry_the_setpoint_sent_and_the_latest_frame(flights, flight_logs):
    out, _ = flights
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    for e, path in zip(eps, flight_logs, strict=True):
        log = open_log(path)
        summary = log.messages[tp.SUMMARY][0][1]
        assert (e["log"], e["success"], e["outcome"]) == (path.name, summary["success"], summary["outcome"])
        assert e["tasks"] == [log.metadata["prompt"]]
        ticks = log.messages[tp.TELEMETRY]
        assert e["length"] == len(ticks)
        rows = data.slice(e["dataset_from_index"], e["length"]).to_pydict()
        setpoints = {time_key(t): m for t, m in log.messages[tp.SETPOINT]}
        images = log.messages[tp.RGB]
        for k in (0, len(ticks) // 3, len(ticks) - 1):
            t, tel = ticks[k]
            state = rows["observation.state"][k]
            assert state[:3] == pytest.approx(tel["p_world"], abs=1e-5)
            assert state[6] == pytest.approx(tel["yaw"], abs=1e-6)
            sp = setpoints.get(time_key(t))
            if sp is not None and sp["mode"] == "position":
                assert rows["action"][k][:3] == pytest.approx(sp["p_world"], abs=1e-5)
            before = [img for ti, img in images if ti <= t + 1e-9]
            latest = before[-1] if before else images[0][1]  # ticks before the first frame carry it
            assert rows["observation.images.camera"][k]["bytes"] == latest.data
            assert rows["timestamp"][k] == pytest.approx(t - ticks[0][0], abs=1e-4)
        # The gripper command turns on at the mission's close and the state follows it.
        grip_cmd, grip_state = np.array(rows["action"])[:, 8], np.array(rows["observation.state"])[:, 7]
        assert grip_cmd.max() == 1.0 and grip_state.max() == 1.0
        assert np.argmax(grip_cmd) <= np.argmax(grip_state)


def test_an_unfinished_log_is_skipped_with_the_reason(flight_logs, tmp_path):
    cut = tmp_path / "cut.mcap"
    raw = flight_logs[1].read_bytes()
    cut.write_bytes(raw[: len(raw) // 2])  # a killed run: no summary, no footer
    out = tmp_path / "ds"
    r = runner.invoke(app, ["logs", "export", str(flight_logs[0]), str(cut), "--lerobot", str(out), "--json"])
    assert r.exit_code == 0, r.output
    report = json.loads(r.stdout)
    assert report["episodes"] == 1 and [s["log"] for s in report["skipped"]] == [str(cut)]
    assert "did not finish" in report["skipped"][0]["why"]
    r = runner.invoke(app, ["logs", "export", str(cut), "--lerobot", str(tmp_path / "none")])
    assert r.exit_code == 2 and "none of the 1 logs" in r.output and not (tmp_path / "none").exists()
