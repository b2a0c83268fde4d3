"""Replay from the log alone: metrics with known answers, real logs, bad files, logs list, reprocess."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.record import recorder as recorder_module
from dronevla_cli.record.catalog import list_logs
from dronevla_cli.record.recorder import McapRecorder
from dronevla_cli.record.replay import ReplayError, analyse, metrics_from_log, open_log
from dronevla_cli.record.reprocess import ReprocessError, logged_policy, reprocess_detector, reprocess_policy

runner = CliRunner()
MISSION_META = {"handover": {"distance_m": 0.7, "chest_height_m": 1.15}}


def _synthetic_log(path: Path, offset_m: float = 0.1, handover_bearing_deg: float = 0.0) -> Path:
    """A mission flying a 4 m straight leg at a known offset from its plan, 0.3 m behind its reference,
    its estimate 0.02 m ahead of the truth, with known truths; it releases 0.8 m from the person at
    `handover_bearing_deg` round them from their facing, facing them."""
    with McapRecorder(path, {"prompt": "bring me the red cup", "seed": 5, "backend": "sim",
                             "mission": MISSION_META}) as rec:  # fmt: skip
        rec.log("/mission/state", {"from": None, "to": "approach_transit", "event": "start"}, 0.0)
        rec.log("/planning/path", {"leg": "home_to_object", "waypoints": [[0, 0, 1], [4, 0, 1]]}, 0.0)
        rec.log("/mission/event", {"kind": "target_located", "p_world": [1.0, 1.0, 1.0]}, 0.0)
        rec.log("/truth/target", {"label": "red_cup", "p_world": [1.0, 1.0, 1.05]}, 0.0)
        for k in range(41):
            t = 0.1 * k
            x = 0.1 * k
            rec.log("/vehicle/setpoint", {"mode": "position", "p_world": [x + 0.3, 0.0, 1.0]}, t)
            rec.log("/vehicle/telemetry", {"p_world": [x + 0.02, offset_m, 1.0], "state": "approach_transit",
                                           "leg": "home_to_object", "landed": False}, t)  # fmt: skip
            rec.log("/truth/vehicle", {"p_world": [x, offset_m, 1.0], "yaw": 0.0}, t)
            rec.log("/truth/person", {"p_xy": [2.0, 2.0], "yaw": 0.0}, t)
        t = 4.2
        rec.log("/mission/state", {"from": "approach_transit", "to": "handover_release", "event": "next"}, t)
        rec.log("/mission/event", {"kind": "gripper", "command": "close"}, t)
        rec.log("/mission/event", {"kind": "collision", "other": "table"}, t)
        # The person at the origin facing +x: the ideal handover point is (0.7, 0, 1.15), facing pi.
        # The estimate says 0.85; the vehicle truly is at 0.8, which the handover error is measured on.
        rec.log("/mission/event", {"kind": "released", "where": "person", "p_world": [0.85, 0.0, 1.15],
                                   "yaw": math.pi}, t)  # fmt: skip
        b = math.radians(handover_bearing_deg)
        rec.log("/truth/handover", {"p_xy": [0.0, 0.0], "yaw": 0.0,
                                    "drone_p_world": [0.8 * math.cos(b), 0.8 * math.sin(b), 1.15],
                                    "drone_yaw": b + math.pi}, t)  # fmt: skip
        rec.log("/vehicle/telemetry", {"p_world": [0.8, 0.0, 1.15], "state": "handover_release", "leg": None,
                                       "landed": False}, t)  # fmt: skip
        rec.log("/truth/person", {"p_xy": [0.0, 0.0], "yaw": 0.0}, t)
    return path


def test_metrics_on_a_synthetic_log_have_the_known_answers(tmp_path):
    m = metrics_from_log(open_log(_synthetic_log(tmp_path / "s.mcap", offset_m=0.1)))
    # The paper's way: the true position against the reference at the same instant.
    assert m["tracking_error_max_m"] == pytest.approx(math.hypot(0.3, 0.1), abs=1e-12)
    assert m["tracking_error_mean_m"] == pytest.approx(math.hypot(0.3, 0.1), abs=1e-12)
    assert m["tracking_samples"] == 41
    # Cross-track: the true position to the path, wherever along it.
    assert m["cross_track_error_max_m"] == pytest.approx(0.1, abs=1e-12)
    assert m["cross_track_error_mean_m"] == pytest.approx(0.1, abs=1e-12)
    assert m["cross_track_error_rmse_m"] == pytest.approx(0.1, abs=1e-12)
    assert m["cross_track_samples"] == 41
    # In flight: the 41 leg ticks at 0.02 m, the release tick has no vehicle truth.
    assert m["state_estimation_error_m"] == pytest.approx(0.02, abs=1e-12)
    assert m["state_estimation_error_max_m"] == pytest.approx(0.02, abs=1e-12)
    assert m["min_human_clearance_m"] == pytest.approx(math.hypot(0.0, 2.0 - 0.1))  # at x = 2
    assert m["min_human_clearance_handover_m"] == pytest.approx(0.8)
    assert m["localization_error_m"] == pytest.approx(0.05)
    assert m["handover_error_m"] == pytest.approx(0.1)
    assert m["handover_yaw_error_deg"] == pytest.approx(0.0, abs=1e-9)
    assert m["handover_bearing_deg"] == pytest.approx(0.0, abs=1e-9)
    assert m["handover_error_at_bearing_m"] == pytest.approx(0.1)
    assert m["collisions"] == 1 and m["grasp_attempts"] == 1
    m2 = metrics_from_log(open_log(_synthetic_log(tmp_path / "s2.mcap", offset_m=0.25)))
    assert m2["cross_track_error_max_m"] == pytest.approx(0.25, abs=1e-12)
    assert m2["tracking_error_max_m"] == pytest.approx(math.hypot(0.3, 0.25), abs=1e-12)


@pytest.fixture(scope="module")
def mission_run(tmp_path_factory, quick_mission):
    """One real dry-run (single survey view to keep it short) and its `run --json` output. In the ideal
    world: re-running the oracle on the logged frames reproduces it exactly only there (under `paper` its
    boxes arrive late, from an earlier frame, and its misses read full-resolution depth the log lacks)."""
    tmp = tmp_path_factory.mktemp("replay")
    r = runner.invoke(app, ["run", "bring me the red cup", "--seed", "0", "--json", "--mission", str(quick_mission),
                            "--log-dir", str(tmp / "logs"), "--realism", "ideal"])  # fmt: skip
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


def test_replay_json_gives_the_runs_metrics_exactly(mission_run):
    r = runner.invoke(app, ["replay", mission_run["log"], "--json"])
    assert r.exit_code == 0, r.output
    replayed = json.loads(r.stdout)
    assert replayed["metrics"] == mission_run["metrics"]
    for key in ("outcome", "success", "seed", "prompt", "target", "sim_time_s", "final_state"):
        assert replayed[key] == mission_run[key]
    states = [s["state"] for s in replayed["timeline"]]
    assert states[0] == "preflight" and states[-1] == "done" and "handover_present" in states
    assert replayed["truncated"] is False
    assert replayed["gaps"] == {}  # every message a real run writes has the shape replay reads


def test_replay_report_plot_and_video(mission_run, tmp_path):
    png, mp4 = tmp_path / "fig.png", tmp_path / "onboard.mp4"
    r = runner.invoke(app, ["replay", mission_run["log"], "--plot", str(png), "--video", str(mp4)])
    assert r.exit_code == 0, r.output
    assert "state timeline" in r.stdout and "grasp_servo" in r.stdout and "0.164" in r.stdout
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] > 1000
    cap = cv2.VideoCapture(str(mp4))
    assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) > 100
    ok, frame = cap.read()
    assert ok and frame.shape[:2] == (240, 320)


def test_reprocess_with_the_recording_detector_agrees_on_every_frame(mission_run):
    log = open_log(mission_run["log"])
    det = reprocess_detector(log, "oracle")
    assert det.compared > 50 and det.agreed == det.compared and not det.differences
    pol = reprocess_policy(log, logged_policy(log))
    assert pol.compared > 5 and pol.agreed == pol.compared
    with pytest.raises(ReprocessError, match="Grounding DINO"):
        reprocess_detector(log, "grounding-dino")
    with pytest.raises(ReprocessError, match="unknown detector"):
        reprocess_detector(log, "yolo")


def test_reprocess_finds_frames_a_different_detector_sees_differently(mission_run):
    log = open_log(mission_run["log"])
    log.metadata["platform"]["realism"] = {"profile": "worse",  # a worse detector
                                           "profiles": {"worse": {"detection": {"miss_rate": 0.5}}}}
    det = reprocess_detector(log, "oracle")
    assert 0 < det.agreed < det.compared and det.differences


def test_truncated_log_is_reported_up_to_where_it_ends(mission_run, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = Path(mission_run["log"]).read_bytes()
    cut.write_bytes(data[: len(data) // 3])
    a = analyse(open_log(cut))
    assert a.truncated and a.error and a.summary["outcome"] == "incomplete"
    assert 0 < a.end_t < mission_run["sim_time_s"]
    r = runner.invoke(app, ["replay", str(cut)])
    assert r.exit_code == 0
    assert "truncated log" in r.stdout and f"t = {a.end_t:.2f} s" in r.stdout


@pytest.mark.parametrize(
    ("content", "message"),
    [(None, "no such file"), (b"", "empty file"), (b"this is not mcap at all", "not an MCAP file")],
)
def test_missing_and_corrupt_logs_exit_2_with_one_message(tmp_path, content, message):
    path = tmp_path / "x.mcap"
    if content is not None:
        path.write_bytes(content)
    r = runner.invoke(app, ["replay", str(path)])
    assert r.exit_code == 2 and message in r.stderr and "Traceback" not in r.output


def test_a_newer_log_format_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(recorder_module, "FORMAT", "dronevla-mcap/9")
    path = tmp_path / "new.mcap"
    with McapRecorder(path, {"prompt": "x"}) as rec:
        rec.log("/mission/event", {"kind": "x"}, 0.0)
    with pytest.raises(ReplayError, match="newer dronevla"):
        open_log(path)


def test_logs_list_shows_good_logs_and_says_why_a_broken_one_is(mission_run, tmp_path):
    folder = tmp_path / "logs"
    folder.mkdir()
    src = Path(mission_run["log"]).read_bytes()
    (folder / "a.mcap").write_bytes(src)
    _synthetic_log(folder / "b.mcap")
    (folder / "cut.mcap").write_bytes(src[: len(src) // 4])
    (folder / "junk.mcap").write_bytes(b"garbage")
    entries = {e.path.name: e for e in list_logs(folder)}
    assert entries["a.mcap"].status == "ok" and entries["a.mcap"].outcome == "delivered"
    assert entries["a.mcap"].prompt == "bring me the red cup" and entries["a.mcap"].duration_s > 10
    assert entries["b.mcap"].status == "ok"
    assert entries["cut.mcap"].status == "truncated"
    assert entries["junk.mcap"].status == "broken" and "not an MCAP file" in entries["junk.mcap"].reason
    r = runner.invoke(app, ["logs", "list", "--dir", str(folder)])
    assert r.exit_code == 0 and "junk.mcap" in r.stdout and "broken" in r.stdout
    r = runner.invoke(app, ["logs", "list", "--dir", str(folder), "--json"])
    assert len(json.loads(r.stdout)) == 4
    assert runner.invoke(app, ["logs", "list", "--dir", str(tmp_path / "nope")]).exit_code == 2


def test_replay_of_a_folder_says_to_use_logs_list(tmp_path):
    r = runner.invoke(app, ["replay", str(tmp_path)])
    assert r.exit_code == 2 and "logs list" in r.stderr


def test_a_handover_at_a_bearing_round_the_person_is_scored_at_that_bearing_too(tmp_path):
    # Seeds 7018 and 7024: a wall in front of the person, the drone handed over 30 degrees round them; the
    # paper's error (against the pose straight in front) counts the choice as a 0.4 m miss.
    m = metrics_from_log(open_log(_synthetic_log(tmp_path / "b.mcap", handover_bearing_deg=30.0)))
    assert m["handover_bearing_deg"] == pytest.approx(30.0)
    assert m["handover_error_at_bearing_m"] == pytest.approx(0.1)
    assert m["handover_yaw_error_at_bearing_deg"] == pytest.approx(0.0, abs=1e-9)
    # Against straight in front: the chord from (0.7, 0) to 0.8 m at 30 degrees, and the 30 degrees turned.
    assert m["handover_error_m"] == pytest.approx(math.hypot(0.8 * math.cos(math.pi / 6) - 0.7, 0.4))
    assert m["handover_yaw_error_deg"] == pytest.approx(30.0)
