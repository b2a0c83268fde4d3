"""Worlds, platform configs and missions that cannot exist or fly are refused before anything flies:
exit 2, one `file:line: field: message` each, no log written. Faults injected one at a time into the
shipped files."""

import copy

import pytest
import yaml
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import PlatformConfig, load_yaml_model
from dronevla_cli.feasibility import THRUST_MARGIN, platform_problems, world_problems
from dronevla_cli.resources import default_config_path, shipped_mission, shipped_world

runner = CliRunner()
LAB = yaml.safe_load(shipped_world("lab").read_text())
PLATFORM = yaml.safe_load(default_config_path().read_text())
MISSION = yaml.safe_load(shipped_mission("fetch_and_handover").read_text())


def _set(doc: dict, path: str, value) -> dict:
    doc = copy.deepcopy(doc)
    *head, last = path.split(".")
    node = doc
    for key in head:
        node = node[int(key)] if isinstance(node, list) else node[key]
    node[int(last) if isinstance(node, list) else last] = value
    return doc


NAN, INF = float("nan"), float("inf")
WORLDS = {  # field changed in the lab world -> (value, field named in the error)
    "home nan (was a segfault)": ("home_m", [NAN, NAN], "home_m"),
    "room nan": ("room.size_m", [NAN, NAN], "room.size_m"),
    "room tiny": ("room.size_m", [0.1, 0.1], "room.size_m"),
    "room negative": ("room.size_m", [-6, -6], "room.size_m"),
    "room low": ("room.height_m", 0.5, "room.height_m"),
    "object size nan": ("objects.0.size_m", [NAN, 0.1], "objects.0.size_m"),
    "object wider than the table": ("objects.0.size_m", [1.0, 0.1], "objects.0.size_m"),
    "object too wide to grasp": ("objects.0.size_m", [0.2, 0.1], "objects.0.size_m"),
    "500 kg cup": ("objects.0.mass_kg", 500, "objects.0.mass_kg"),
    "heavy cup": ("objects.0.mass_kg", 20, "objects.0.mass_kg"),
    "rgba out of range": ("objects.0.rgba", [5, -1, 0.5, 1], "objects.0.rgba.0"),
    "yaw inf": ("person.yaw_deg", INF, "person.yaw_deg"),
    "home outside": ("home_m", [5.0, 5.0], "home_m"),
    "home under the table": ("home_m", [0.0, 0.0], "home_m"),
    "table at the ceiling": ("table.height_m", 2.9, "table.height_m"),
    "table outside": ("table.center_m", [2.8, 0.0], "table.center_m"),
    "dropzone outside": ("places.dropzone", [9.0, 0.0], "places.dropzone"),
}
PLATFORMS = {
    "100 kg vehicle": ("vehicle.mass_kg", 100, "vehicle.mass_kg"),
    "0.01 N motors": ("vehicle.max_thrust_per_motor_n", 0.01, "vehicle.max_thrust_per_motor_n"),
    "5 m body": ("vehicle.body_radius_m", 5.0, "vehicle.body_radius_m"),
    "depth range backwards": ("camera.depth_range_m", [6.0, 0.1], "camera.depth_range_m"),
    "gripper behind": ("gripper.offset_m", [-1.0, 0.0, -0.06], "gripper.offset_m"),
    "gripper far out (found by the fuzz test)": ("gripper.offset_m", [0.4, 0.0, -0.06], "gripper.offset_m"),
    "gripper far below": ("gripper.offset_m", [0.24, 0.0, -0.4], "gripper.offset_m"),
}
MISSIONS = {
    "geofence bigger than the room": ("safety.geofence_margin_m", 3.5, "safety.geofence_margin_m"),
    "home outside the fence": ("safety.geofence_margin_m", 1.5, "safety.geofence_margin_m"),
    # 3 m room: the fence's top is 2.5 m; the fence would clamp a 2.6 m survey down in flight
    "altitude above the fence's top": ("altitudes.survey_m", 2.6, "altitudes.survey_m"),
    "timeout inf": ("timeouts_s.survey", INF, "timeouts_s.survey"),
    "speed inf": ("speeds.cruise_m_s", INF, "speeds.cruise_m_s"),
    "clearance inf": ("safety.clearance_m", INF, "safety.clearance_m"),
}


def _run(tmp_path, *args):
    logs = tmp_path / "logs"
    r = runner.invoke(app, ["run", "bring me the red cup", "--json", "--log-dir", str(logs), *args])
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    assert not logs.exists() or not any(logs.iterdir()), "something flew"
    return r.stderr


@pytest.mark.parametrize("case", list(WORLDS))
def test_impossible_worlds_are_refused(tmp_path, case):
    path, value, field = WORLDS[case]
    f = tmp_path / "w.yaml"
    f.write_text(yaml.safe_dump(_set(LAB, path, value)))
    err = _run(tmp_path, "--world", str(f))
    assert f"{f}:" in err and f": {field}" in err, err


@pytest.mark.parametrize("case", list(PLATFORMS))
def test_impossible_platforms_are_refused(tmp_path, case):
    path, value, field = PLATFORMS[case]
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(_set(PLATFORM, path, value)))
    (tmp_path / "worlds").mkdir()
    (tmp_path / "worlds" / "lab.yaml").write_text(shipped_world("lab").read_text())
    err = _run(tmp_path, "--config", str(f))
    assert f"{f}:" in err and f": {field}" in err, err


@pytest.mark.parametrize("case", list(MISSIONS))
def test_impossible_missions_are_refused(tmp_path, case):
    path, value, field = MISSIONS[case]
    f = tmp_path / "m.yaml"
    f.write_text(yaml.safe_dump(_set(MISSION, path, value)))
    err = _run(tmp_path, "--mission", str(f))
    assert f"{f}:" in err and f": {field}" in err, err


def test_the_error_points_at_the_line(tmp_path):
    f = tmp_path / "w.yaml"
    text = shipped_world("lab").read_text().replace("home_m: [-2.2, -2.2]", "home_m: [-9, -2.2]")
    f.write_text(text)
    line = text.splitlines().index("home_m: [-9, -2.2]") + 1
    assert f"{f}:{line}: home_m: [-9.0, -2.2] is not inside the room" in _run(tmp_path, "--world", str(f))


def test_the_thrust_rule_is_at_the_margin():
    """Exactly at THRUST_MARGIN x weight flies; a gram more of vehicle does not."""
    p = PlatformConfig()
    limit_kg = 4 * p.vehicle.max_thrust_per_motor_n / (THRUST_MARGIN * 9.81)
    ok = p.model_copy(update={"vehicle": p.vehicle.model_copy(update={"mass_kg": limit_kg - 1e-6})})
    heavy = p.model_copy(update={"vehicle": p.vehicle.model_copy(update={"mass_kg": limit_kg + 1e-3})})
    assert list(platform_problems(ok)) == []
    assert [f for f, _ in platform_problems(heavy)] == [("vehicle", "max_thrust_per_motor_n")]


def test_the_shipped_files_pass():
    from dronevla_cli.config import WorldSpec

    world = load_yaml_model(shipped_world("lab"), WorldSpec)
    assert list(world_problems(world, PlatformConfig())) == []


def test_validate_checks_a_mission_against_the_world(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("name: x\nsafety: {geofence_margin_m: 3.5}\n")
    r = runner.invoke(app, ["missions", "validate", str(f), "survey"])
    assert r.exit_code == 2 and f"{f}:2: safety.geofence_margin_m:" in r.stderr and "'survey'" in r.stdout
