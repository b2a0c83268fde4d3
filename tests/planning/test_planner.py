"""GridPlanner end to end: clearance around people, smoothing safety, projection, failures, replanning."""

import math
import time

import numpy as np
import pytest

from dronevla_cli.planning.astar import astar
from dronevla_cli.planning.grid import OccupancyGrid
from dronevla_cli.planning.planner import GridPlanner, PlanningError, build_room_grid, path_to_setpoints
from dronevla_cli.planning.smoothing import smooth_line_of_sight

ROOM = (-3.0, 3.0, -3.0, 3.0)
TABLE = ((0.0, 0.0), (1.2, 0.8), 0.3, 0.35)  # centre, size, yaw, inflation
PERSON = ((1.5, 1.0), 0.75)  # centre, body radius + safety margin


def dense_points(polyline_xy: np.ndarray, step_m: float) -> np.ndarray:
    """Points every <= step_m along a polyline (independent of the grid's own traversal)."""
    out = [polyline_xy[:1]]
    for p, q in zip(polyline_xy[:-1], polyline_xy[1:], strict=False):
        n = max(2, int(math.ceil(np.linalg.norm(q - p) / step_m)) + 1)
        out.append(p + np.linspace(0.0, 1.0, n)[:, None] * (q - p))
    return np.vstack(out)


def sampled_cells_free(grid: OccupancyGrid, polyline_xy: np.ndarray) -> bool:
    """Dense sampling check: every sample's cell (by floor) is inside the grid and free."""
    pts = dense_points(polyline_xy, grid.resolution / 50.0)
    idx = np.floor((pts - grid.origin_xy) / grid.resolution).astype(int)
    nx, ny = grid.shape
    if idx.min() < 0 or idx[:, 0].max() >= nx or idx[:, 1].max() >= ny:
        return False
    return not grid.occ[idx[:, 0], idx[:, 1]].any()


def test_room_plan_basics():
    grid = build_room_grid(ROOM, 0.05, 0.3, table=TABLE, people=[PERSON])
    path = GridPlanner().plan(grid, (-2.5, -2.5, 0.1), (2.5, 2.5, 0.9), altitude_m=1.2, leg="home_object")
    assert path.leg == "home_object"
    wp = path.waypoints
    assert wp.shape[1] == 3 and np.all(wp[:, 2] == 1.2)
    np.testing.assert_allclose(wp[0, :2], [-2.5, -2.5])  # the real start
    np.testing.assert_allclose(wp[-1, :2], [2.5, 2.5])  # the real goal (it is free)
    assert path.cost_m == pytest.approx(path.length_m)
    assert len(wp) < 10  # smoothing removed the staircase
    assert sampled_cells_free(grid, wp[:, :2])
    # Smoothed is never longer than the raw grid path it came from.
    raw = GridPlanner(smooth=False).plan(grid, (-2.5, -2.5, 0.1), (2.5, 2.5, 0.9), 1.2, "home_object")
    assert path.cost_m <= raw.cost_m + 1e-9 and len(raw.waypoints) > len(wp)


@pytest.mark.parametrize("resolution", [0.05, 0.1])
def test_clearance_around_the_person(resolution):
    rng = np.random.default_rng(3)
    person_xy, radius_m = np.array([0.3, -0.2]), 0.8  # body radius + safety margin
    grid = build_room_grid(ROOM, resolution, 0.2, people=[(person_xy, radius_m)])
    planner = GridPlanner()
    bound = radius_m - resolution * math.sqrt(2.0) / 2.0
    for _ in range(12):
        # Start and goal on opposite sides, so the straight line crosses the person.
        ang = rng.uniform(0.0, 2.0 * math.pi)
        d = np.array([math.cos(ang), math.sin(ang)])
        start = person_xy - rng.uniform(1.2, 2.2) * d + rng.normal(0.0, 0.2, 2)
        goal = person_xy + rng.uniform(1.2, 2.2) * d + rng.normal(0.0, 0.2, 2)
        start, goal = np.clip(start, -2.7, 2.7), np.clip(goal, -2.7, 2.7)
        path = planner.plan(grid, [*start, 0.0], [*goal, 0.0], 1.0, "object_human")
        samples = dense_points(path.waypoints[:, :2], resolution / 20.0)
        assert np.linalg.norm(samples - person_xy, axis=1).min() >= bound - 1e-9


def random_world(rng: np.random.Generator, resolution: float) -> OccupancyGrid:
    grid = OccupancyGrid((0.0, 4.0, 0.0, 3.0), resolution)
    grid.add_border(0.1)
    for _ in range(rng.integers(3, 9)):
        grid.add_circle(rng.uniform([0.3, 0.3], [3.7, 2.7]), rng.uniform(0.1, 0.4))
    for _ in range(rng.integers(0, 3)):
        center, size = rng.uniform([0.5, 0.5], [3.5, 2.5]), rng.uniform(0.2, 1.2, 2)
        grid.add_rectangle(center, size, rng.uniform(0.0, 3.2), 0.05)
    return grid


def test_smoothing_never_cuts_through_obstacles():
    rng = np.random.default_rng(11)
    checked = 0
    for k in range(40):
        grid = random_world(rng, 0.1 if k % 2 else 0.05)
        free = np.argwhere(~grid.occ)
        s, g = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), 2, replace=False))
        cells = astar(grid.occ, s, g)
        if cells is None:
            continue
        pts = grid.cells_to_world(cells)
        smooth = smooth_line_of_sight(grid, pts)
        np.testing.assert_allclose(smooth[0], pts[0])
        np.testing.assert_allclose(smooth[-1], pts[-1])
        assert len(smooth) <= len(pts)
        for p, q in zip(smooth[:-1], smooth[1:], strict=False):
            assert sampled_cells_free(grid, np.array([p, q])), (k, p, q)
        checked += 1
    assert checked >= 30


def test_planner_on_random_worlds_stays_in_free_cells():
    rng = np.random.default_rng(5)
    planner = GridPlanner(max_snap_m=None)
    for _ in range(15):
        grid = random_world(rng, 0.05)
        start, goal = rng.uniform([0.2, 0.2], [3.8, 2.8], size=(2, 2))
        try:
            path = planner.plan(grid, [*start, 0.0], [*goal, 0.0], 1.5, "leg")
        except PlanningError as err:
            assert "no collision-free path" in str(err)
            continue
        xy = path.waypoints[:, :2]
        np.testing.assert_allclose(xy[0], start)
        start_free = grid.segment_is_free(start, start)
        # After the (possible) escape step out of an obstacle, every point lies in free cells.
        assert sampled_cells_free(grid, xy if start_free else xy[1:])


def test_start_and_goal_inside_obstacles_are_projected():
    table = ((0.0, 0.0), (1.2, 0.8), 0.0, 0.3)
    person_xy, radius_m = (2.0, 1.5), 0.7
    grid = build_room_grid(ROOM, 0.05, 0.3, table=table, people=[(person_xy, radius_m)])
    start = np.array([0.1, 0.2, 1.0])  # on the table
    goal = np.array([*person_xy, 1.0])  # the person's own position
    path = GridPlanner().plan(grid, start, goal, 1.2, "object_human")
    xy = path.waypoints[:, :2]
    np.testing.assert_allclose(xy[0], start[:2])  # begins at the real start ...
    expected_start = grid.cell_to_world(grid.nearest_free(grid.world_to_cell(start)))
    np.testing.assert_allclose(xy[1], expected_start)  # ... then the nearest free cell
    expected_goal = grid.cell_to_world(grid.nearest_free(grid.world_to_cell(goal)))
    np.testing.assert_allclose(xy[-1], expected_goal)  # ends at the projected goal cell centre
    assert grid.is_free(grid.world_to_cell(xy[-1]))
    dist_goal = np.linalg.norm(xy[-1] - person_xy)
    assert radius_m < dist_goal <= radius_m + 0.05 * math.sqrt(2)
    assert sampled_cells_free(grid, xy[1:])


def test_walled_off_goal_raises_planning_error():
    grid = build_room_grid(ROOM, 0.05, 0.2)
    grid.add_rectangle((0.0, 0.0), (0.2, 6.0), 0.0, 0.0)  # a wall across the whole room
    with pytest.raises(PlanningError) as err:
        GridPlanner().plan(grid, (-2.0, 0.0, 1.0), (2.0, 0.0, 1.0), 1.0, "human_home")
    assert err.value.leg == "human_home"
    assert "human_home" in str(err.value) and "no collision-free path" in str(err.value)


def test_goal_too_deep_in_an_obstacle_raises():
    grid = build_room_grid(ROOM, 0.05, 0.2, table=((0.0, 0.0), (3.0, 3.0), 0.0, 0.2))
    with pytest.raises(PlanningError, match="inside an obstacle"):
        GridPlanner(max_snap_m=1.0).plan(grid, (-2.5, -2.5, 1.0), (0.0, 0.0, 1.0), 1.0, "home_object")
    full = OccupancyGrid(ROOM, 0.1)
    full.occ[:] = True
    with pytest.raises(PlanningError, match="no free cell"):
        GridPlanner().plan(full, (0.0, 0.0, 1.0), (1.0, 1.0, 1.0), 1.0, "home_object")


def test_start_and_goal_in_the_same_cell():
    grid = build_room_grid(ROOM, 0.05, 0.2)
    path = GridPlanner().plan(grid, (1.01, 1.01, 0.0), (1.02, 1.03, 0.0), 2.0, "leg")
    np.testing.assert_allclose(path.waypoints, [[1.01, 1.01, 2.0], [1.02, 1.03, 2.0]])


def test_replan_after_the_person_moves():
    planner = GridPlanner()
    start, goal = (-2.0, 0.0, 1.0), (2.0, 0.0, 1.0)
    grid = build_room_grid(ROOM, 0.05, 0.2, people=[((0.0, 2.0), 0.7)])
    first = planner.plan(grid, start, goal, 1.0, "object_human")
    assert len(first.waypoints) == 2  # straight line, person well away

    # The person steps onto the line: the old path is no longer free, a new one goes round them.
    moved = build_room_grid(ROOM, 0.05, 0.2, people=[((0.0, 0.0), 0.7)])
    current = (-1.0, 0.0, 1.0)
    new = planner.replan(moved, current, goal, 1.0, "object_human", previous=first)
    np.testing.assert_allclose(new.waypoints[0, :2], current[:2])
    assert len(new.waypoints) > 2
    clearance_m = np.linalg.norm(dense_points(new.waypoints[:, :2], 0.005), axis=1).min()
    assert clearance_m >= 0.7 - 0.05 * math.sqrt(2) / 2

    # The person moves somewhere harmless: the rest of the previous path is kept as it is.
    away = build_room_grid(ROOM, 0.05, 0.2, people=[((-2.0, -2.0), 0.7)])
    kept = planner.replan(away, (0.0, 1.0, 1.0), goal, 1.0, "object_human", previous=new)
    np.testing.assert_allclose(kept.waypoints[0, :2], [0.0, 1.0])
    remainder = new.waypoints[-len(kept.waypoints) + 1 :]
    np.testing.assert_allclose(kept.waypoints[1:], remainder)
    # Without a previous path, replan is a fresh plan from the current position.
    fresh = planner.replan(away, (0.0, 1.0, 1.0), goal, 1.0, "object_human")
    assert len(fresh.waypoints) == 2


def test_setpoints_follow_the_path():
    path = GridPlanner().plan(build_room_grid(ROOM, 0.05, 0.2), (0.0, 0.0, 0.0), (1.0, 1.0, 0.0), 1.5, "leg")
    sps = path_to_setpoints(path)
    assert len(sps) == len(path.waypoints) - 1
    np.testing.assert_allclose(sps[-1].p_world, [1.0, 1.0, 1.5])
    assert sps[-1].yaw_rad == pytest.approx(math.pi / 4)
    assert path_to_setpoints(path, yaw_rad=0.5)[0].yaw_rad == 0.5


def test_six_metre_room_plans_well_under_100_ms():
    grid = build_room_grid(ROOM, 0.05, 0.3, table=TABLE, people=[PERSON])
    planner = GridPlanner()
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        planner.plan(grid, (-2.5, -2.5, 0.0), (2.5, 2.5, 0.0), 1.2, "home_object")
        best = min(best, time.perf_counter() - t0)
    assert best < 0.1, f"planning took {best * 1e3:.1f} ms"
