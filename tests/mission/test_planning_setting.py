"""The planner's grid resolution and search are mission settings: used by the mission, bad values refused."""

from pathlib import Path
from types import SimpleNamespace

import pytest

from dronevla_cli.config import ConfigError, MissionSpec, load_mission, load_platform, load_world
from dronevla_cli.mission.phases.base import room_grid
from dronevla_cli.planning.planner import GridPlanner


def _grid(planning: dict):
    platform, path = load_platform()
    world = load_world(platform, path)
    ctx = SimpleNamespace(mission=MissionSpec(name="x", planning=planning), world=world, platform=platform,
                          beliefs=SimpleNamespace(wm=SimpleNamespace(person=None, people=[])))  # fmt: skip
    return room_grid(ctx)


def test_the_default_grid_is_the_papers_5_cm_and_a_mission_may_choose_another():
    assert MissionSpec(name="x").planning.grid_resolution_m == 0.05
    assert _grid({}).shape == (120, 120)  # the 6 m room at 5 cm
    fine = _grid({"grid_resolution_m": 0.02})
    assert fine.resolution == 0.02 and fine.shape == (300, 300)


def test_a_resolution_out_of_range_or_an_unknown_search_is_reported_with_its_line(tmp_path: Path):
    f = tmp_path / "m.yaml"
    f.write_text("name: m\nplanning:\n  grid_resolution_m: 0.001\n")
    with pytest.raises(ConfigError, match=r"m.yaml:3.*grid_resolution_m"):
        load_mission(f)
    f.write_text("name: m\nplanning: {search: dijkstra}\n")
    with pytest.raises(ConfigError, match="search"):
        load_mission(f)
    with pytest.raises(ValueError, match="unknown search"):
        GridPlanner(search="dijkstra")
