"""A* and jump point search: optimal against Dijkstra and networkx; paths never touch an obstacle."""

import heapq
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from dronevla_cli.planning import astar_jit
from dronevla_cli.planning.astar import astar, path_cost
from dronevla_cli.planning.grid import OccupancyGrid

MOVES = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0)]


def dijkstra_cost(occ: np.ndarray, start, goal) -> float | None:
    """Independent reference: plain Dijkstra, same move rules (no corner cutting), dict-based."""
    nx, ny = occ.shape

    def free(c):
        return 0 <= c[0] < nx and 0 <= c[1] < ny and not occ[c]

    if not free(start) or not free(goal):
        return None
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, c = heapq.heappop(heap)
        if c in done:
            continue
        if c == goal:
            return d
        done.add(c)
        for dx, dy in MOVES:
            n = (c[0] + dx, c[1] + dy)
            if not free(n):
                continue
            if dx and dy and not (free((c[0] + dx, c[1])) and free((c[0], c[1] + dy))):
                continue
            nd = d + (math.sqrt(2.0) if dx and dy else 1.0)
            if nd < dist.get(n, math.inf):
                dist[n] = nd
                heapq.heappush(heap, (nd, n))
    return None


def assert_valid_path(occ: np.ndarray, path, start, goal):
    assert path[0] == tuple(start) and path[-1] == tuple(goal)
    for c in path:
        assert not occ[c], f"path cell {c} is occupied"
    for (ax, ay), (bx, by) in zip(path[:-1], path[1:], strict=False):
        dx, dy = bx - ax, by - ay
        assert max(abs(dx), abs(dy)) == 1, "consecutive cells must be 8-neighbours"
        if dx and dy:  # no corner cutting
            assert not occ[ax + dx, ay] and not occ[ax, ay + dy]


def test_matches_dijkstra_on_random_grids():
    rng = np.random.default_rng(20240611)
    n_none = n_found = 0
    for _ in range(80):
        nx, ny = rng.integers(4, 16, size=2)
        occ = rng.random((nx, ny)) < rng.uniform(0.0, 0.5)
        free = np.argwhere(~occ)
        if len(free) < 2:
            continue
        start, goal = (tuple(int(v) for v in free[k]) for k in rng.choice(len(free), 2, replace=False))
        path = astar(occ, start, goal)
        ref = dijkstra_cost(occ, start, goal)
        if ref is None:
            assert path is None
            n_none += 1
            continue
        assert path is not None
        assert_valid_path(occ, path, start, goal)
        assert path_cost(path) == pytest.approx(ref, abs=1e-9)
        n_found += 1
    assert n_found >= 50 and n_none >= 3  # both outcomes really exercised


def test_matches_dijkstra_on_room_with_obstacles():
    grid = OccupancyGrid((0.0, 3.0, 0.0, 3.0), 0.1)
    grid.add_border(0.1)
    grid.add_circle((1.5, 1.6), 0.5)
    grid.add_rectangle((0.7, 0.8), (0.6, 0.3), 0.4, 0.05)
    start, goal = grid.world_to_cell((0.3, 0.3)), grid.world_to_cell((2.6, 2.7))
    path = astar(grid.occ, start, goal)
    assert_valid_path(grid.occ, path, start, goal)
    assert path_cost(path) == pytest.approx(dijkstra_cost(grid.occ, start, goal), abs=1e-9)
    # Every segment between consecutive cell centres passes only through free cells.
    pts = grid.cells_to_world(path)
    assert all(grid.segment_is_free(p, q) for p, q in zip(pts[:-1], pts[1:], strict=False))


def test_unit_and_diagonal_costs():
    occ = np.zeros((6, 6), dtype=bool)
    assert path_cost(astar(occ, (0, 0), (5, 0))) == pytest.approx(5.0)
    assert path_cost(astar(occ, (0, 0), (5, 5))) == pytest.approx(5 * math.sqrt(2))
    assert path_cost(astar(occ, (0, 0), (5, 2))) == pytest.approx(3 + 2 * math.sqrt(2))
    assert astar(occ, (2, 3), (2, 3)) == [(2, 3)]
    assert path_cost([(2, 3)]) == 0.0


def test_no_corner_cutting():
    occ = np.zeros((2, 2), dtype=bool)
    occ[1, 0] = occ[0, 1] = True
    assert astar(occ, (0, 0), (1, 1)) is None
    occ[0, 1] = False  # one side open: still no diagonal past the occupied corner, go round
    assert astar(occ, (0, 0), (1, 1)) == [(0, 0), (0, 1), (1, 1)]


def test_blocked_or_walled_off_returns_none():
    occ = np.zeros((7, 7), dtype=bool)
    occ[3, :] = True  # a full wall
    assert astar(occ, (0, 0), (6, 6)) is None
    occ[3, 3] = False
    path = astar(occ, (0, 0), (6, 6))
    assert (3, 3) in path
    assert astar(occ, (3, 0), (6, 6)) is None  # start occupied
    assert astar(occ, (0, 0), (3, 6)) is None  # goal occupied


def test_cells_outside_the_grid_raise():
    occ = np.zeros((3, 3), dtype=bool)
    with pytest.raises(ValueError, match="start"):
        astar(occ, (-1, 0), (2, 2))
    with pytest.raises(ValueError, match="goal"):
        astar(occ, (0, 0), (3, 2))


# --- the compiled searches against networkx on the benchmark's own grids -------------------------------


_BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_astar.py"
_spec = importlib.util.spec_from_file_location("bench_astar", _BENCH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


@pytest.mark.parametrize("kind", bench.KINDS)
def test_costs_equal_networkx_on_the_benchmark_grids(kind):
    rng = np.random.default_rng(7)
    for seed in range(2):
        occ = bench.synthetic(kind, 100, seed=seed)
        free = np.argwhere(~occ)
        picks = [rng.choice(len(free), 2, replace=False) for _ in range(2)]
        pairs = [((0, 0), (99, 99))] + [(tuple(free[a].tolist()), tuple(free[b].tolist())) for a, b in picks]
        for start, goal in pairs:
            ref = bench.networkx_cost(occ, start, goal)
            for method in ("jps", "astar"):
                path = astar(occ, start, goal, method=method)
                if ref is None:
                    assert path is None
                    continue
                assert_valid_path(occ, path, start, goal)
                assert path_cost(path) == pytest.approx(ref, abs=1e-9), (kind, seed, start, goal, method)


def test_jump_point_search_expands_far_fewer_cells_than_astar():
    occ = bench.synthetic("two walls", 300)
    w = occ.shape[1] + 2
    blocked = np.pad(occ, 1, constant_values=True).ravel()
    start, goal = w + 1, 300 * w + 300
    jps = astar_jit.jps_flat(blocked, w, start, goal)[1]
    plain = astar_jit.astar_flat(blocked, w, start, goal)[1]
    assert 0 < jps <= 10 and plain > 10_000  # measured: 5 and 68,835


def test_a_wall_with_a_one_cell_gap_is_passed_only_through_the_gap():
    # JPS's forced-neighbour rules are what find the gap; a missed rule shows as no path or a detour.
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, :] = True
    occ[10, 13] = False
    for method in ("jps", "astar"):
        path = astar(occ, (0, 0), (19, 0), method=method)
        assert (10, 13) in path
        assert path_cost(path) == pytest.approx(bench.networkx_cost(occ, (0, 0), (19, 0)))


def test_unknown_method_is_refused():
    with pytest.raises(ValueError, match="unknown search method"):
        astar(np.zeros((3, 3), dtype=bool), (0, 0), (2, 2), method="dijkstra")


def test_bucket_queue_search_costs_equal_the_heap_searches_on_dense_random_grids():
    # Jump point search's bucket queue (``jps_flat``, the planner's on large grids) expands some jump
    # points again when a cheaper label arrives late; the heap searches (plain A*, each cell closed once,
    # and the heap's jump point search) are the references, on grids dense enough for many equal-f
    # labels and late improvements.
    rng = np.random.default_rng(22)
    n_paths = 0
    for density in (0.2, 0.3, 0.35):
        for _ in range(4):
            occ = rng.random((120, 90)) < density
            free = np.argwhere(~occ)
            (sx, sy), (gx, gy) = (free[k] for k in rng.choice(len(free), 2, replace=False))
            w = 92
            blocked = np.pad(occ, 1, constant_values=True).ravel()
            start, goal = (sx + 1) * w + sy + 1, (gx + 1) * w + gy + 1
            costs = []
            for kernel in (astar_jit.jps_flat, astar_jit.jps_heap_flat, astar_jit.astar_flat):
                parent, expanded = kernel(blocked, w, start, goal)
                if expanded < 0:
                    costs.append(None)
                    continue
                path = [tuple(c) for c in astar_jit.trace_path(parent, w, start, goal).tolist()]
                assert_valid_path(occ, path, (sx, sy), (gx, gy))
                costs.append(path_cost(path))
            assert (costs[0] is None) == (costs[1] is None) == (costs[2] is None)
            if costs[0] is not None:
                n_paths += 1
                assert costs[0] == pytest.approx(costs[2], abs=1e-9) == pytest.approx(costs[1], abs=1e-9)
    assert n_paths >= 6
    # A grid whose search outgrows the workspace's first entry arrays: it stops, they grow, it resumes.
    occ = bench.synthetic("20%", 400, seed=3)
    w = 402
    blocked = np.pad(occ, 1, constant_values=True).ravel()
    work = astar_jit.new_workspace(blocked.size, w)
    first_room = work.q_ent.shape[0]
    parent, _ = astar_jit.jps_flat(blocked, w, w + 1, 400 * w + 400, work)
    assert work.q_ent.shape[0] > first_room
    plain, _ = astar_jit.astar_flat(blocked, w, w + 1, 400 * w + 400)
    costs = [path_cost(astar_jit.trace_path(p, w, w + 1, 400 * w + 400)) for p in (parent, plain)]
    assert costs[0] == pytest.approx(costs[1], abs=1e-9)


def test_a_reused_workspace_searches_as_a_fresh_one_across_grids():
    # A workspace keeps ``g`` and ``parent`` from search to search and clears only its ``labelled``
    # bitset: grids of one size searched in turn must not leak one search's labels into the next.
    rng = np.random.default_rng(5)
    grids = [rng.random((60, 40)) < 0.3 for _ in range(3)]
    w = 42
    work = astar_jit.new_workspace(62 * w, w)
    for _ in range(2):
        for occ in grids:
            occ[0, 0] = occ[59, 39] = False
            blocked = np.pad(occ, 1, constant_values=True).ravel()
            start, goal = w + 1, 60 * w + 40
            fresh_parent, fresh_expanded = astar_jit.jps_flat(blocked, w, start, goal)
            parent, expanded = astar_jit.jps_flat(blocked, w, start, goal, work)
            assert expanded == fresh_expanded
            if expanded >= 0:
                np.testing.assert_array_equal(
                    astar_jit.trace_path(parent, w, start, goal),
                    astar_jit.trace_path(fresh_parent, w, start, goal),
                )
