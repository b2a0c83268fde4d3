"""Choosing the real detector, pose estimator and camera from the config and the command line."""

import json

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import ConfigError, load_platform
from dronevla_cli.perception.errors import UnavailableError
from dronevla_cli.perception.factory import build_camera, build_pose_estimator, with_sensor_choices
from dronevla_cli.resources import CONFIG_DIR, MISSIONS_DIR

pytestmark = pytest.mark.timeout(60)
runner = CliRunner()


def _run(*args, tmp_path):
    return runner.invoke(app, ["run", "bring me the red cup", "--json", "--log-dir", str(tmp_path), *args])


def test_command_line_choices_override_the_config():
    platform, _ = load_platform()
    p = with_sensor_choices(
        platform,
        detector="grounding-dino",
        detector_model="models/gd",
        pose="mediapipe",
        camera="log:logs/x.mcap",
    )
    assert p.perception.detector.type == "grounding-dino" and p.perception.detector.model == "models/gd"
    assert p.perception.pose_estimator.type == "mediapipe"
    assert (p.camera.type, p.camera.log) == ("log", "logs/x.mcap")
    # One config class per detector: the oracle's settings go, grounding-dino's come with its defaults.
    gd_keys = {"type", "model", "box_threshold", "text_threshold", "device", "max_hz"}
    assert set(p.perception.detector.model_dump()) == gd_keys
    assert p.perception.detector.box_threshold == 0.35
    with pytest.raises(ValueError, match="^--pose: Input should be 'sim' or 'mediapipe'$"):
        with_sensor_choices(platform, pose="openpose")


def test_the_yaml_config_selects_them_and_a_bad_choice_names_its_line(tmp_path):
    good = tmp_path / "real.yaml"
    good.write_text(
        "perception:\n  detector: {type: grounding-dino, model: models/gd, box_threshold: 0.4}\n"
        "  pose_estimator: {type: mediapipe}\ncamera: {type: realsense, fps: 15}\n"
    )
    p, _ = load_platform(good)
    assert (p.perception.detector.type, p.perception.detector.box_threshold, p.camera.fps) == (
        "grounding-dino",
        0.4,
        15,
    )
    bad = tmp_path / "bad.yaml"
    bad.write_text("perception:\n  detector:\n    type: yolo\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:3: perception.detector.type: Input should be"):
        load_platform(bad)


def test_cli_refuses_what_the_sim_backend_cannot_do(tmp_path):
    r = _run("--camera", "realsense", tmp_path=tmp_path)
    assert r.exit_code == 2 and "needs a real vehicle backend" in r.stderr
    refused = json.loads(r.stdout)  # --json: exactly one object, also when the run is refused
    assert refused["outcome"] == "refused" and refused["exit_code"] == 2
    r = _run("--camera", "log", tmp_path=tmp_path)
    assert r.exit_code == 2 and "--camera log:logs/<mission>.mcap" in r.stderr
    r = _run("--detector", "yolo", tmp_path=tmp_path)
    assert r.exit_code == 2 and "--detector: Input should be 'oracle' or 'grounding-dino'" in r.stderr


def test_cli_says_where_to_put_a_missing_model(tmp_path):
    r = _run("--detector", "grounding-dino", "--detector-model", str(tmp_path / "gd"), tmp_path=tmp_path)
    assert r.exit_code == 2
    assert (
        "does not exist" in r.stderr
        and "huggingface-cli download IDEA-Research/grounding-dino-tiny" in r.stderr
    )
    assert not list(tmp_path.glob("*.mcap"))  # nothing half-written
    r = _run("--pose", "mediapipe", "--pose-model", str(tmp_path / "p.task"), tmp_path=tmp_path)
    assert r.exit_code == 2 and "--pose-model models/pose_landmarker_full.task" in r.stderr


def test_real_cameras_are_built_from_the_config_or_say_why_not(tmp_path):
    platform, _ = load_platform()
    with pytest.raises(UnavailableError, match="RealSense|librealsense"):
        build_camera(with_sensor_choices(platform, camera="realsense").camera, None, None)
    with pytest.raises(UnavailableError, match="not an MCAP file"):
        (tmp_path / "x.mcap").write_text("hello")
        build_camera(with_sensor_choices(platform, camera=f"log:{tmp_path / 'x.mcap'}").camera, None, None)
    with pytest.raises(UnavailableError, match="built with the simulation"):
        build_pose_estimator(platform.perception.pose_estimator)


@pytest.mark.timeout(240)  # about 5 s on an idle machine; the shared CI box is not always idle
def test_a_dry_run_flies_with_grounding_dino_and_logs_its_latency(tiny_model, tmp_path):
    import yaml

    from dronevla_cli.mission.launch import launch
    from dronevla_cli.record.reader import read_log

    platform = yaml.safe_load((CONFIG_DIR / "default.yaml").read_text())
    world = yaml.safe_load((CONFIG_DIR / "worlds" / "lab.yaml").read_text())
    world["objects"] = world["objects"][:3]  # a short inventory prompt: one model pass per frame
    (tmp_path / "world.yaml").write_text(yaml.safe_dump(world))
    platform["world"] = str(tmp_path / "world.yaml")
    platform["rates"]["perception_hz"] = 1  # few frames: the random model takes ~0.1 s on each
    config = tmp_path / "platform.yaml"
    config.write_text(yaml.safe_dump(platform))
    survey = yaml.safe_load((MISSIONS_DIR / "survey.yaml").read_text())
    survey["survey_views"] = 1
    mission = tmp_path / "survey.yaml"
    mission.write_text(yaml.safe_dump(survey))
    r = launch(
        "survey the table",
        seed=0,
        config_path=config,
        mission_path=mission,
        log_dir=tmp_path,
        sensors={"detector": "grounding-dino", "detector_model": str(tiny_model)},
    )
    assert r.outcome != "failed" and r.final_state in ("done", "aborted")  # ended safely on the ground
    log = read_log(r.log)
    timing = log.json("/perception/detector")
    frames = {round(t, 6) for t, _ in log.json("/camera/info")}
    assert len(timing) >= 5
    assert all(m["latency_ms"] > 0 and "n" in m and round(m["frame_t"], 6) in frames for _, m in timing)
    assert log.metadata["platform"]["perception"]["detector"]["type"] == "grounding-dino"
    names = {o["name"] for o in log.metadata["world"]["objects"]}
    labels = {d["label"] for _, m in log.json("/perception/detections") for d in m["detections"]}
    assert labels and labels <= names  # the world's names, through query matching
