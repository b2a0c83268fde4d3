"""The project's grid search against pyastar2d (C++) and python-pathfinding, path costs checked by networkx.

    python benchmarks/bench_astar.py            # from the repository root; about 1-2 min on 2 cores
    python benchmarks/bench_astar.py --json     # one JSON list of rows
    python benchmarks/bench_astar.py --sizes 100,300   # quick

Needs the ``bench`` extra (``pip install -e '.[bench]'``). Each row is one grid, corner to corner:
empty, 20% random obstacles, two walls (the detour case), at each size, plus the paper's room at
5 / 2 / 1 cm. Times are medians of ``--repeats`` runs of the search alone (grids built beforehand);
the project's two kernels and pyastar2d are timed in rounds that run each once in turn, so a load that
comes and goes on a shared machine falls on all three alike:

- ``project_ms``: ``planning.astar.astar`` (jump point search, numba), ``project_astar_ms`` its plain
  A* kernel: our cost model (8-connected, 1 / sqrt(2), no corner cutting, octile heuristic). Each
  call does everything a plan of a new grid needs (padding the grid, the search, tracing the path);
  only the search's scratch arrays are kept between calls of one grid size, as a mission's replans
  keep them, and ``project_cold_ms`` times the call that makes them (the first plan of a size);
- ``pyastar2d_ms``: pyastar2d's C++ A*, the speed reference. It is not the same problem: it prices a
  diagonal like an axial step and cuts corners, so its path cost differs (``pyastar2d_cost``);
- ``pathfinding_ms``: python-pathfinding's ``AStarFinder`` with our rules (``only_when_no_obstacle``,
  octile), median of ``--pf-repeats``; its cost must equal ours;
- ``cost_networkx``: ``networkx.astar_path_length`` on the graph built by ``grid_graph`` below, on grids
  up to ``--networkx-max-cells``; ``cost_equal`` says whether the project's (both kernels),
  python-pathfinding's and (where checked) networkx's costs all agree.

Times are the calling thread's CPU time by default (``--clock cpu``: each search runs on one thread,
and on a shared machine other processes inflate wall time far more than CPU time); ``--clock wall``
measures elapsed time. Ratios in the same run: ``vs_pyastar2d`` = project / pyastar2d time (the goal:
at most 2), ``pathfinding_speedup`` = python-pathfinding / project time (the goal: at least 10).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from pathlib import Path as FsPath

import numpy as np

sys.path.insert(0, str(FsPath(__file__).resolve().parents[1]))

from dronevla_cli.planning import astar as astar_module  # noqa: E402
from dronevla_cli.planning import astar_jit  # noqa: E402
from dronevla_cli.planning.astar import astar, path_cost  # noqa: E402
from dronevla_cli.planning.planner import build_room_grid  # noqa: E402

ROOM = (-3.0, 3.0, -3.0, 3.0)
TABLE = ((0.0, 0.0), (1.2, 0.8), 0.3, 0.35)  # centre, size, yaw, inflation
PERSON = ((1.5, 1.0), 0.75)  # centre, body radius + safety margin
ROOM_START, ROOM_GOAL = (-2.5, -2.5, 0.2), (2.5, 2.5, 1.0)
KINDS = ("empty", "20%", "two walls")


def synthetic(kind: str, n: int, seed: int = 0) -> np.ndarray:
    """An n x n grid: ``empty``, ``20%`` random obstacles (``seed``) or ``two walls``; corners kept free."""
    occ = np.zeros((n, n), dtype=bool)
    if kind == "20%":
        occ = np.random.default_rng(seed).random((n, n)) < 0.2
    elif kind == "two walls":
        occ[n // 3, : int(0.8 * n)] = True  # open at the top
        occ[2 * n // 3, int(0.2 * n) :] = True  # open at the bottom
    occ[0, 0] = occ[n - 1, n - 1] = False
    return occ


def grid_graph(occ: np.ndarray):
    """Graph of the free cells: 8-connected, weights 1 / sqrt(2), no diagonal past occupancy."""
    import networkx as nx

    free = ~occ
    nx_, ny = occ.shape
    ids = np.arange(nx_ * ny).reshape(nx_, ny)
    edges = []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = free[max(0, -dx) : nx_ - max(0, dx), max(0, -dy) : ny - max(0, dy)]
        b = free[max(0, dx) : nx_ + min(0, dx), max(0, dy) : ny + min(0, dy)]
        ok = a & b
        ia = ids[max(0, -dx) : nx_ - max(0, dx), max(0, -dy) : ny - max(0, dy)]
        ib = ids[max(0, dx) : nx_ + min(0, dx), max(0, dy) : ny + min(0, dy)]
        if dx and dy:  # both axial cells beside the diagonal must be free
            side_x = free[max(0, dx) : nx_ + min(0, dx), max(0, -dy) : ny - max(0, dy)]
            side_y = free[max(0, -dx) : nx_ - max(0, dx), max(0, dy) : ny + min(0, dy)]
            ok &= side_x & side_y
        w = math.sqrt(2.0) if dx and dy else 1.0
        edges.extend(zip(ia[ok].tolist(), ib[ok].tolist(), [w] * int(ok.sum()), strict=True))
    graph = nx.Graph()
    graph.add_nodes_from(ids[free].tolist())
    graph.add_weighted_edges_from(edges)
    return graph


def networkx_cost(occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float | None:
    """Shortest path cost by networkx's A* (octile heuristic) on ``grid_graph(occ)``; None if unreachable."""
    import networkx as nx

    ny = occ.shape[1]

    def octile(a: int, b: int) -> float:
        dx, dy = abs(a // ny - b // ny), abs(a % ny - b % ny)
        return dx + dy + (math.sqrt(2.0) - 2.0) * min(dx, dy)

    s, g = start[0] * ny + start[1], goal[0] * ny + goal[1]
    try:
        return float(nx.astar_path_length(grid_graph(occ), s, g, heuristic=octile))
    except nx.NetworkXNoPath:
        return None


CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}
CLOCK = CLOCKS["cpu"]  # set by --clock


def median_ms(fn, repeats: int) -> tuple[float, object]:
    """Median time of ``repeats`` calls of ``fn`` (ms, on ``CLOCK``) and the last call's result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = CLOCK()
        out = fn()
        times.append(CLOCK() - t0)
    return statistics.median(times) * 1e3, out


def interleaved_medians_ms(fns, repeats: int) -> list[tuple[float, object]]:
    """``median_ms`` of each of ``fns``, timed in ``repeats`` rounds that call each once in turn: a load
    that comes and goes on a shared machine then falls on every search alike, not on one search's block
    of runs, so the ratios of these medians compare like with like."""
    times: list[list[float]] = [[] for _ in fns]
    outs: list[object] = [None] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = CLOCK()
            outs[i] = fn()
            times[i].append(CLOCK() - t0)
    return [(statistics.median(t) * 1e3, out) for t, out in zip(times, outs, strict=True)]


def jps_kernel(blocked: np.ndarray):
    """The jump point search ``astar`` runs on a padded grid of this size (heap below BUCKET_MIN_CELLS)."""
    return astar_jit.jps_flat if blocked.size >= astar_jit.BUCKET_MIN_CELLS else astar_jit.jps_heap_flat


def cold_astar(occ: np.ndarray, start, goal):
    """``astar`` as the first plan of its grid size in a thread: the search's workspace made afresh."""
    astar_module._WORK.key = None
    return astar(occ, start, goal)


def pyastar2d_search(occ: np.ndarray, start, goal):
    import pyastar2d

    weights = np.where(occ, np.inf, 1.0).astype(np.float32)  # inf: impassable; every free step costs 1

    def run():
        return pyastar2d.astar_path(weights, tuple(start), tuple(goal), allow_diagonal=True)

    return run


def pathfinding_search(occ: np.ndarray, start, goal):
    from pathfinding.core.diagonal_movement import DiagonalMovement
    from pathfinding.core.grid import Grid
    from pathfinding.finder.a_star import AStarFinder

    grid = Grid(matrix=(~occ).T.astype(int).tolist())  # its matrix is [y][x]; ours is [ix, iy]
    finder = AStarFinder(diagonal_movement=DiagonalMovement.only_when_no_obstacle)

    def run():
        grid.cleanup()
        path, _ = finder.find_path(grid.node(*start), grid.node(*goal), grid)
        return [(node.x, node.y) for node in path]

    return run


def bench_grid(name: str, occ: np.ndarray, start, goal, args) -> dict:
    """One row: the four searches on ``occ`` from ``start`` to ``goal``."""
    project_cold_ms, _ = median_ms(lambda: cold_astar(occ, start, goal), args.repeats)
    (project_ms, cells), (astar_ms, cells_a), (py2d_ms, py2d_path) = interleaved_medians_ms(
        [
            lambda: astar(occ, start, goal),
            lambda: astar(occ, start, goal, method="astar"),
            pyastar2d_search(occ, start, goal),
        ],
        args.repeats,
    )
    w = occ.shape[1] + 2
    blocked = np.pad(occ, 1, constant_values=True).ravel()
    s_flat, g_flat = (start[0] + 1) * w + start[1] + 1, (goal[0] + 1) * w + goal[1] + 1
    pf_ms, pf_path = median_ms(pathfinding_search(occ, start, goal), args.pf_repeats)
    cost = path_cost(cells) if cells else None
    costs = [cost, path_cost(cells_a) if cells_a else None, path_cost(pf_path) if pf_path else None]
    check_nx = occ.size <= args.networkx_max_cells
    nx_cost = networkx_cost(occ, start, goal) if check_nx else None
    if check_nx:
        costs.append(nx_cost)
    equal = all((c is None) == (cost is None) and (c is None or abs(c - cost) < 1e-6) for c in costs)
    return {
        "grid": name,
        "cells": f"{occ.shape[0]}x{occ.shape[1]}",
        "clock": args.clock,
        "project_ms": round(project_ms, 3),
        "project_cold_ms": round(project_cold_ms, 3),
        "project_astar_ms": round(astar_ms, 3),
        "pyastar2d_ms": round(py2d_ms, 3),
        "pathfinding_ms": round(pf_ms, 2),
        "vs_pyastar2d": round(project_ms / py2d_ms, 2),
        "pathfinding_speedup": round(pf_ms / project_ms, 1),
        "expanded_jps": int(jps_kernel(blocked)(blocked, w, s_flat, g_flat)[1]),
        "expanded_astar": int(astar_jit.astar_flat(blocked, w, s_flat, g_flat)[1]),
        "cost": round(cost, 6) if cost is not None else None,
        "cost_networkx": round(nx_cost, 6) if nx_cost is not None else None,
        "pyastar2d_cost": round(path_cost(py2d_path), 6) if py2d_path is not None else None,
        "networkx_checked": check_nx,
        "cost_equal": equal,
    }


def rows(args) -> list[dict]:
    out = []
    for res in args.room_resolutions:
        grid = build_room_grid(ROOM, res, 0.3, table=TABLE, people=[PERSON])
        s, g = grid.world_to_cell(ROOM_START), grid.world_to_cell(ROOM_GOAL)
        out.append(bench_grid(f"room {res * 100:g} cm", grid.occ, s, g, args))
    for n in args.sizes:
        for kind in KINDS:
            occ = synthetic(kind, n)
            out.append(bench_grid(f"{n}x{n} {kind}", occ, (0, 0), (n - 1, n - 1), args))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON list of rows")
    parser.add_argument("--sizes", default="100,300,1000", help="comma-separated grid sizes")
    parser.add_argument("--repeats", type=int, default=5, help="runs per timing of the fast searches")
    parser.add_argument("--pf-repeats", type=int, default=1, help="runs per python-pathfinding timing")
    parser.add_argument(
        "--clock", choices=sorted(CLOCKS), default="cpu",
        help="cpu: the calling thread's CPU time (what a free core takes; every search here runs on one "
             "thread), wall: elapsed time, which other processes on a shared machine inflate",
    )  # fmt: skip
    parser.add_argument(
        "--networkx-max-cells", type=int, default=300 * 300,
        help="check costs with networkx on grids up to this many cells (its graph of 1000x1000 takes GBs)",
    )  # fmt: skip
    args = parser.parse_args()
    try:
        args.sizes = [int(v) for v in args.sizes.split(",") if v]
    except ValueError:
        parser.error(f"--sizes must be comma-separated integers, got {args.sizes!r}")
    args.room_resolutions = (0.05, 0.02, 0.01)
    global CLOCK
    CLOCK = CLOCKS[args.clock]
    t0 = time.perf_counter()
    astar_jit.warm_up()
    compile_s = time.perf_counter() - t0
    table = rows(args)
    if args.json:
        print(json.dumps(table, indent=1))
        return
    cols = (
        "grid", "project_ms", "project_cold_ms", "project_astar_ms", "pyastar2d_ms", "pathfinding_ms",
        "vs_pyastar2d", "pathfinding_speedup", "expanded_jps", "expanded_astar", "cost", "cost_networkx",
        "cost_equal",
    )  # fmt: skip
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for row in table:
        print("| " + " | ".join(str(row[c]) for c in cols) + " |")
    print(
        f"\n{platform.processor() or platform.machine()}, Python {sys.version.split()[0]}; medians of "
        f"{args.repeats} (python-pathfinding {args.pf_repeats}), {args.clock} time; numba load/compile "
        f"{compile_s:.1f} s."
    )


if __name__ == "__main__":
    main()
