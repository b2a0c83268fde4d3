"""Shipped files found inside the package, `dronevla init`, and where logs go."""

from pathlib import Path

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import load_mission, load_platform, load_world
from dronevla_cli.mission.runner import safe_file_stem
from dronevla_cli.resources import (
    LOG_DIR_ENV,
    MISSIONS_DIR,
    RESOURCES_DIR,
    copy_shipped,
    default_config_path,
    resolve_log_dir,
    resolve_mission,
    shipped_mission_names,
)

runner = CliRunner()


def test_shipped_files_live_inside_the_package():
    import dronevla_cli

    assert RESOURCES_DIR.parent == Path(dronevla_cli.__file__).parent
    platform, path = load_platform()
    assert path == default_config_path() and load_world(platform, path).objects
    assert shipped_mission_names() == ["fetch_and_handover", "fetch_to_dropzone", "survey"]


def test_a_mission_by_name_or_readme_path_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve_mission("survey") == MISSIONS_DIR / "survey.yaml"
    assert resolve_mission("missions/survey.yaml") == MISSIONS_DIR / "survey.yaml"
    assert load_mission("survey").task == "survey"
    # A user's own file of that name wins over the shipped one.
    own = tmp_path / "missions" / "survey.yaml"
    own.parent.mkdir()
    own.write_text((MISSIONS_DIR / "survey.yaml").read_text().replace("name: survey", "name: mine"))
    assert load_mission("missions/survey.yaml").name == "mine"
    # Paths that climb out are never looked up among the shipped files.
    assert resolve_mission("../missions/survey.yaml") == Path("../missions/survey.yaml")


def test_log_dir_order(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(LOG_DIR_ENV, raising=False)
    cfg = tmp_path / "cfg" / "platform.yaml"
    assert resolve_log_dir(None, None, cfg) == tmp_path / "logs"
    assert resolve_log_dir(None, "flights", cfg) == tmp_path / "cfg" / "flights"
    assert resolve_log_dir("x", "flights", cfg) == Path("x")
    monkeypatch.setenv(LOG_DIR_ENV, str(tmp_path / "env"))
    assert resolve_log_dir(None, "flights", cfg) == tmp_path / "env"


def test_init_copies_and_never_overwrites(tmp_path):
    r = runner.invoke(app, ["init", str(tmp_path / "mine")])
    assert r.exit_code == 0, r.output
    mine = tmp_path / "mine"
    copied = sorted(p.relative_to(mine).as_posix() for p in mine.rglob("*") if p.is_file())
    assert "config/default.yaml" in copied and "config/worlds/lab.yaml" in copied
    assert "missions/fetch_and_handover.yaml" in copied and "missions/mission.schema.json" in copied
    assert "config/worlds/unseen.yaml" in copied  # the held-out world (issue 23)
    assert "config/vla/train_student.yaml" in copied  # the distilled student's recipe (issue 22)
    assert "config/vla/train_student_stage2.yaml" in copied
    assert "config/vla/train_unseen_minilm.yaml" in copied  # issue 23's fine-tune: tried, not shipped
    assert len(copied) == 18  # stage 6 (train_stage6.yaml): tried, not shipped, its recipe kept
    edited = tmp_path / "mine" / "config" / "default.yaml"
    edited.write_text("backend: sim\n")
    r = runner.invoke(app, ["init", str(tmp_path / "mine")])
    assert r.exit_code == 2 and "already exists" in r.stderr and "not overwriting" in r.stderr
    assert edited.read_text() == "backend: sim\n"
    # The copies work by path: their world is found beside the copied config.
    platform, path = load_platform(tmp_path / "mine" / "config" / "default.yaml")
    assert load_world(platform, path).objects


def test_init_into_an_unwritable_place_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(Exception, match="cannot write"):
        copy_shipped(blocker)
    r = runner.invoke(app, ["init", str(blocker)])
    assert r.exit_code == 2 and "cannot write" in r.stderr and "Traceback" not in r.output


@pytest.mark.parametrize(
    "name, stem",
    [("fetch", "fetch"), ("../../../etc/x", "etc-x"), ("a/b\\c", "a-b-c"), ("..", "mission"), ("", "mission"),
     ("x" * 300, "x" * 64), ("so..dots", "so.dots")],
)  # fmt: skip
def test_log_names_are_one_safe_file_name(name, stem):
    assert safe_file_stem(name) == stem
