"""The planner's grid resolution and search are mission settings: used by the mission, bad values refused."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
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


def test_a_leg_with_no_path_hovers_and_tries_again_before_it_gives_up():
    """Seed 179: a way between the person who asks and a bystander shut for one view (their estimates
    jitter) and the delivery aborted at once; now the leg hovers, plans again every 0.5 s, and gives up
    with the reason after 5 s (first at the planning margin, then at the tight one, then beside the table at
    both: `test_plan_beside_table.py`)."""
    from dronevla_cli.mission.phases.transit import PLAN_RETRY_S, LegFollower
    from dronevla_cli.planning.planner import PlanningError

    platform, path = load_platform()
    world = load_world(platform, path)
    calls, events, holds = [], [], []

    def plan(grid, start, goal, alt, leg):
        calls.append(grid)
        raise PlanningError(leg, "the goal is walled off")

    ctx = SimpleNamespace(mission=MissionSpec(name="x"), world=world, platform=platform, t=0.0,
                          p=np.array([-1.3, -0.3, 1.3]), nearest_person=lambda: None,
                          beliefs=SimpleNamespace(wm=SimpleNamespace(person=None, people=[], bystanders=[])),
                          parts=SimpleNamespace(planner=SimpleNamespace(plan=plan)),
                          log=SimpleNamespace(event=lambda kind, **kw: events.append(kind)),
                          model=SimpleNamespace(reason=""), entry=SimpleNamespace(hold=None),
                          hold_here=lambda yaw=None: holds.append(ctx.t))  # fmt: skip
    leg = LegFollower(ctx)
    out = None
    while ctx.t < PLAN_RETRY_S + 1.0 and out is None:
        out = leg.tick("object_to_person", np.array([1.8, -2.2]))
        ctx.t = round(ctx.t + 0.02, 2)
    assert out == "abort" and ctx.t == pytest.approx(PLAN_RETRY_S + 0.02)
    assert len(calls) == 4 * 11  # every 0.5 s over 5 s: the planning margin, the tight one, both by the table
    assert events.count("planning_failed") == 11 and len(holds) == 250
    assert ctx.model.reason.startswith("no safe path for the object_to_person leg")
