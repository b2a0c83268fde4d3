"""Labelled frames from a real simulated mission log (`vla dataset --from-logs`); training on two datasets."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import load_platform, load_world
from dronevla_cli.record.reader import time_key
from dronevla_cli.record.replay import open_log
from dronevla_cli.vla.dataset import DatasetError, decode_png, load, load_many
from dronevla_cli.vla.flight_data import from_logs, label_frames, split_attempts
from dronevla_cli.vla.preprocess import to_model_image

runner = CliRunner()


@pytest.fixture(scope="module")
def mission_log(red_cup_flight) -> str:
    """One real dry-run with the geometric policy (single survey view), seed 3, and its log: the
    session's red_cup_flight (tests/conftest.py), which tests/record exports as its third episode."""
    return str(red_cup_flight(3))


@pytest.fixture(scope="module")
def flight_dataset(tmp_path_factory, mission_log):
    out = tmp_path_factory.mktemp("flight") / "data"
    r = runner.invoke(app, ["vla", "dataset", "--from-logs", mission_log, "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "0 logs skipped" in r.stdout
    return out


def test_flight_frames_are_the_logged_frames_labelled_by_the_truth(flight_dataset, mission_log):
    data = load(flight_dataset)
    log = open_log(mission_log)
    truth = {round(g["frame_t"], 3): g for _, g in log.messages["/truth/grasp"]}
    rgb = {round(t, 3): img for t, img in log.messages["/camera/rgb_grasp"]}
    episodes = data["episodes"]
    assert {e["kind"] for e in episodes} == {"flight"} and all(e["named"] == "red_cup" for e in episodes)
    assert set(data["prompts"]) == {"red cup"}  # the phrase the mission gave its grasp policy
    frame_t = [t for e in episodes for t in e["frame_t"]]
    band = data["info"]["dronevla"]["boundary_band_m"]
    eligible = [t for t, g in truth.items()
                if t in rgb and g["label"] == "red_cup" and not 0 <= g["margin_m"] < band]  # fmt: skip
    assert len(frame_t) == len(data["labels"]) == len(eligible) >= 10  # no frame lost on the way
    for k, t in enumerate(frame_t):
        g = truth[round(t, 3)]
        assert data["margin_m"][k] == pytest.approx(g["margin_m"], abs=1e-6)
        assert data["labels"][k] == int(g["margin_m"] >= band)
        assert not 0.0 <= g["margin_m"] < band  # the rendered dataset's rule: the band is left out
    # A frame is exactly what the policy saw: the lossless image through the model's preprocessing.
    k = len(frame_t) - 1
    assert np.array_equal(data["images"][k], to_model_image(rgb[round(frame_t[k], 3)].decode()))
    assert data["info"]["dronevla"]["scene_seeds"] == [3]
    card = (flight_dataset / "README.md").read_text()
    assert "simulated flights" in card and "--from-logs" in card


def test_two_datasets_load_as_one_with_episodes_renumbered(flight_dataset, tiny_dataset):
    a, b = load(tiny_dataset), load(flight_dataset)
    both = load_many([tiny_dataset, flight_dataset])
    n_a = len(a["labels"])
    assert len(both["labels"]) == n_a + len(b["labels"]) == len(both["images"]) == len(both["kind"])
    assert np.array_equal(both["images"][n_a], b["images"][0])
    assert both["episode_index"][n_a] == len(a["episodes"])  # the second set's episodes follow the first's
    assert [e["episode_index"] for e in both["episodes"]] == list(range(len(both["episodes"])))
    assert set(both["kind"]) == set(a["kind"]) | {"flight"}
    assert set(both["info"]["dronevla"]["scene_seeds"]) == set(a["info"]["dronevla"]["scene_seeds"]) | {3}


def test_training_on_rendered_and_flight_frames_together(flight_dataset, tiny_dataset, tmp_path):
    cfg = tmp_path / "t.yaml"
    cfg.write_text(yaml.safe_dump({"epochs": 1, "batch_size": 8, "max_steps": 3, "val_fraction": 0.0,
                                   "aux_margin_weight": 0.25, "aux_identity_weight": 0.25}))  # fmt: skip
    out = tmp_path / "run"
    r = runner.invoke(app, ["vla", "train", "--data", str(tiny_dataset), "--data", str(flight_dataset),
                            "--out", str(out), "--config", str(cfg)])  # fmt: skip
    assert r.exit_code == 0, r.output
    record = json.loads((out / "train_record.json").read_text())
    # folder names, never this machine's paths (issue 23)
    assert record["dataset"] == [tiny_dataset.name, flight_dataset.name]
    assert 3 in record["scene_seeds"] and len(record["losses"]) == 3
    assert (out / "tinyvla.safetensors").exists()


def test_logs_it_cannot_use_are_skipped_with_the_reason(mission_log, tmp_path):
    p, path = load_platform()
    world = load_world(p, path)
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "a_garbage.mcap").write_bytes(b"not an MCAP file at all")
    with open(mission_log, "rb") as f:
        data = f.read()
    (logs / "b_cut.mcap").write_bytes(data[: len(data) // 4])  # cut before the grasp: a crash mid-flight
    report = from_logs([logs, mission_log, logs / "b_cut.mcap"], tmp_path / "out", world, p)
    assert [s[0] for s in report.skipped] == [str(logs / "a_garbage.mcap"), str(logs / "b_cut.mcap")]
    assert "cut short" in report.skipped[1][1]  # each listed once, with its reason
    assert report.info["dronevla"]["logs"] == [Path(mission_log).name] and report.info["total_episodes"] >= 1
    with pytest.raises(DatasetError, match="none of the 2 logs"):
        from_logs([logs], tmp_path / "out2", world, p)
    assert not (tmp_path / "out2").exists()  # nothing written when nothing is usable
    with pytest.raises(DatasetError, match="already holds a dataset"):
        from_logs([mission_log], tmp_path / "out", world, p)


def test_bad_log_input_is_one_message_and_exit_2(tmp_path):
    (tmp_path / "empty").mkdir()
    out = str(tmp_path / "o")
    r = runner.invoke(app, ["vla", "dataset", "--from-logs", str(tmp_path / "empty"), "--out", out])
    assert r.exit_code == 2 and "no .mcap logs" in r.stderr
    r = runner.invoke(app, ["vla", "dataset", "--from-logs", str(tmp_path / "nope.mcap"), "--out", out])
    assert r.exit_code == 2 and "no such file" in r.stderr
    with pytest.raises(DatasetError, match="no dataset folder"):
        load_many([])


def test_the_same_out_twice_is_refused_before_any_log_is_read(flight_dataset, tmp_path):
    r = runner.invoke(app, ["vla", "dataset", "--from-logs", str(tmp_path), "--out", str(flight_dataset)])
    assert r.exit_code == 2 and "already holds a dataset" in r.stderr


def test_datasets_labelled_differently_are_not_merged(tiny_dataset, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(tiny_dataset, other)
    info = json.loads((other / "meta" / "info.json").read_text())
    info["dronevla"]["boundary_band_m"] = 0.02
    (other / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="different boundary bands"):
        load_many([tiny_dataset, other])


class _Image:
    def __init__(self, value: int):
        self.value = value

    def decode(self) -> np.ndarray:
        return np.full((240, 320, 3), self.value, np.uint8)


def test_attempts_split_at_gaps_and_frames_of_another_object_are_left_out():
    msgs = [(t, {"label": "red_cup", "margin_m": m}) for t, m in [(1.0, -0.05), (1.07, -0.01), (1.13, 0.02)]]
    msgs += [(3.0, {"label": "red_cup", "margin_m": -0.04}), (3.07, {"label": "apple", "margin_m": 0.02}),
             (3.13, {"label": "red_cup", "margin_m": 0.005})]  # fmt: skip
    runs = split_attempts(msgs)
    assert [len(r) for r in runs] == [3, 3]  # 1.87 s apart: a back-off and a second try
    images = {time_key(t): _Image(k) for k, (t, _) in enumerate(msgs)}
    first = label_frames(runs[0], images, "red_cup", 0.01)
    assert [f["action"] for f in first] == [0, 0, 1] and [f["frame_t"] for f in first] == [1.0, 1.07, 1.13]
    assert first[2]["timestamp"] == pytest.approx(0.13)
    second = label_frames(runs[1], images, "red_cup", 0.01)
    assert [f["frame_t"] for f in second] == [3.0]  # the apple's frame and the in-band frame are dropped
    assert label_frames(runs[0], {}, "red_cup", 0.01) == []  # no image, no frame


def test_decode_png_round_trips_a_flight_frame(flight_dataset):
    import pyarrow.parquet as pq

    from dronevla_cli.vla.dataset import IMAGE_KEY

    t = pq.read_table(flight_dataset / "data" / "chunk-000" / "file-000.parquet").to_pydict()
    img = decode_png(t[IMAGE_KEY][0]["bytes"])
    assert img.shape == (224, 224, 3) and img.dtype == np.uint8
    assert "truth.along_m" not in t  # a flight has no straight approach line
    assert np.isnan(load(flight_dataset)["along_m"]).all()
