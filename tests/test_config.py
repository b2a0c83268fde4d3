"""Config, world and mission files: the shipped ones load; bad ones report file:line and field."""

from pathlib import Path

import pytest

from dronevla_cli.config import (
    ConfigError,
    MissionSpec,
    Rates,
    load_mission,
    load_platform,
    load_world,
    load_yaml_model,
)
from dronevla_cli.resources import MISSIONS_DIR


def test_shipped_files_load():
    platform, path = load_platform()
    world = load_world(platform, path)
    assert 15 <= len(world.objects) <= 20
    assert world.room.size_m == (6.0, 6.0)
    assert platform.rates.perception_hz == 15
    assert 20 <= platform.rates.control_hz <= 50
    for name in ("fetch_and_handover", "fetch_to_dropzone", "survey"):
        m = load_mission(MISSIONS_DIR / f"{name}.yaml")
        assert m.name == name
    m = load_mission(MISSIONS_DIR / "fetch_and_handover.yaml")
    assert m.handover.distance_m == 0.7 and m.handover.chest_height_m == 1.15
    assert m.safety.clearance_m == 1.0


def test_misspelt_key_wrong_type_negative_timeout_each_reported_with_line(tmp_path: Path):
    f = tmp_path / "m.yaml"
    f.write_text(
        "name: m\naltitudes:\n  survey_m: high\nsafety:\n  clearence_m: 1.0\ntimeouts_s:\n  grasp: -3\n"
    )
    with pytest.raises(ConfigError) as exc:
        load_mission(f)
    problems = exc.value.problems
    assert len(problems) == 3
    assert f"{f}:3: altitudes.survey_m:" in problems[0]
    assert f"{f}:5: safety.clearence_m: unknown key" in problems[1]
    assert f"{f}:7: timeouts_s.grasp: Input should be greater than 0" in problems[2]


def test_broken_yaml_and_missing_file(tmp_path: Path):
    f = tmp_path / "b.yaml"
    f.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match=r"b\.yaml:\d+: \(yaml\): not valid YAML"):
        load_mission(f)
    with pytest.raises(ConfigError, match="file not found"):
        load_mission(tmp_path / "nope.yaml")
    f.write_text("- just\n- a list\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_mission(f)


def test_phases_must_be_ordered_and_complete(tmp_path: Path):
    f = tmp_path / "p.yaml"
    f.write_text("name: p\nphases: [preflight, survey, takeoff, land]\n")
    with pytest.raises(ConfigError, match="in that order"):
        load_mission(f)
    f.write_text("name: p\ntask: survey\nphases: [preflight, takeoff, survey]\n")
    with pytest.raises(ConfigError, match="'land'"):
        load_mission(f)


def test_physics_rate_must_be_whole_multiple_of_control_rate():
    with pytest.raises(ValueError, match="whole multiple"):
        Rates(control_hz=30, physics_hz=500)
    assert Rates(control_hz=50, physics_hz=500).physics_hz == 500


def test_state_timeouts_fall_back_to_their_phase():
    t = MissionSpec(name="x").timeouts_s
    assert t.for_state("approach_align") == t.approach
    assert t.for_state("handover_release") == t.handover_release
    assert t.for_state("return_transit") == t.return_
    with pytest.raises(KeyError):
        t.for_state("nonsense")


def test_world_rejects_duplicate_names_and_bad_sizes(tmp_path: Path):
    from dronevla_cli.config import WorldSpec

    f = tmp_path / "w.yaml"
    f.write_text(
        "objects:\n  - {name: a, category: cup, size_m: [0.03, 0.1]}\n  - {name: a, category: cup, size_m: [0.03]}\n"
    )
    with pytest.raises(ConfigError) as exc:
        load_yaml_model(f, WorldSpec)
    text = str(exc.value)
    assert "objects.1" in text and "needs 2 size_m values" in text


def test_realism_profiles_shipped_and_refused(tmp_path: Path):
    from dronevla_cli.config import PlatformConfig, with_realism

    platform, _ = load_platform()
    assert platform.realism.names()[:3] == ["ideal", "paper", "harsh"]
    assert platform.realism.profile == "paper"  # the shipped default: the paper's indoor setting
    paper = platform.realism.get("paper")
    assert not paper.estimation.is_ideal and not paper.dynamics.is_ideal  # each block filled in
    assert platform.realism.get("ideal").estimation.is_ideal and platform.realism.get("ideal").dynamics.is_ideal
    assert with_realism(platform, "harsh").realism.active()[0] == "harsh"
    with pytest.raises(ValueError, match="unknown realism profile 'calm'; choose one of: ideal, paper, harsh"):
        with_realism(platform, "calm")
    f = tmp_path / "p.yaml"
    f.write_text("realism:\n  profile: calm\n  profiles:\n    ideal: {}\n")
    with pytest.raises(ConfigError) as exc:
        load_yaml_model(f, PlatformConfig)
    assert f"{f}:3: realism.profiles:" in exc.value.problems[0]
    assert "the 'ideal' profile is built in" in exc.value.problems[0]
    f.write_text("realism:\n  profile: calm\n")
    with pytest.raises(ConfigError, match="unknown realism profile 'calm'; the config has: ideal"):
        load_yaml_model(f, PlatformConfig)
