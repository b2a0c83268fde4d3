"""Objects the gripper cannot take are refused with the reason, and no approach is ever flown for them."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import ObjectSpec, load_platform, load_world
from dronevla_cli.control.graspability import refusal_for_query, why_not_graspable
from dronevla_cli.record.reader import read_log

pytestmark = pytest.mark.timeout(180)


def test_too_wide_and_too_heavy_are_measured_against_the_gripper_and_the_thrust():
    platform, path = load_platform(None)
    world = load_world(platform, path, None)
    cup = next(o for o in world.objects if o.name == "red_cup")
    assert why_not_graspable(cup, platform) is None
    # 0.14 m opening less 2 x 0.03 m capture band: 0.08 m is the widest cylinder the fingers take.
    assert why_not_graspable(cup.model_copy(update={"size_m": (0.04, 0.1)}), platform) is None
    wide = why_not_graspable(cup.model_copy(update={"size_m": (0.041, 0.1)}), platform)
    assert wide == ("it is 0.082 m wide: with the capture zone's +-0.030 m the fingers would need 0.142 m, "
                    "they open 0.140 m")  # fmt: skip
    # 24 N of thrust over (1.0 kg + m) g >= 2.0: up to 0.223 kg.
    assert why_not_graspable(cup.model_copy(update={"mass_kg": 0.22}), platform) is None
    heavy = why_not_graspable(cup.model_copy(update={"mass_kg": 0.23}), platform)
    assert heavy.startswith("it weighs 0.23 kg") and "ratio of 1.99" in heavy
    book = ObjectSpec(name="book", category="book", shape="box", size_m=(0.15, 0.04, 0.22), mass_kg=0.12)
    assert why_not_graspable(book, platform) is None  # taken across its 4 cm spine
    assert refusal_for_query("red cup", world, platform) is None
    assert refusal_for_query("plant", world, platform).startswith(
        "cannot fetch the plant: it is marked not graspable"
    )


def test_fetch_the_plant_is_refused_before_take_off(tmp_path):
    r = CliRunner().invoke(
        app, ["run", "fetch the plant", "--seed", "101", "--json", "--log-dir", str(tmp_path)]
    )
    assert r.exit_code == 1, r.output
    out = json.loads(r.stdout)
    assert out["outcome"] == "refused" and out["metrics"]["grasp_attempts"] == 0 and out["sim_time_s"] == 0.0
    assert "marked not graspable" in out["reason"] and "0.120 m wide" in out["reason"]
    assert "0.30 kg" in out["reason"] and not out["invariant_violations"]
    states = [m["to"] for _, m in read_log(out["log"]).json("/mission/state")]
    assert states == ["preflight", "aborted"]  # never armed, never flown


def test_objects_found_by_the_survey_are_refused_before_any_approach(tmp_path, quick_mission):
    # A task queue resolves its objects after the survey: both are refused there, then it returns and lands.
    # The ideal world names objects by instance ("plant"), as the task list below does.
    r = CliRunner().invoke(app, ["run", "bring me the plant and the bowl", "--seed", "101", "--json",
                                 "--mission", str(quick_mission), "--log-dir", str(tmp_path),
                                 "--realism", "ideal"])  # fmt: skip
    assert r.exit_code == 1, r.output
    out = json.loads(r.stdout)
    assert [(t["target"], t["outcome"]) for t in out["tasks"]] == [("plant", "refused"), ("bowl", "refused")]
    assert out["metrics"]["grasp_attempts"] == 0 and not out["invariant_violations"]
    log = read_log(out["log"])
    states = [m["to"] for _, m in log.json("/mission/state")]
    assert "survey_scan" in states and not any(s.startswith(("approach", "grasp")) for s in states)
    assert states[-2:] == ["land", "aborted"]
    refused = [m for _, m in log.json("/mission/event") if m["kind"] == "refused"]
    assert [m["target"] for m in refused] == ["plant", "bowl"] and "0.160 m wide" in refused[1]["reason"]
