"""Planning speed of the grid A* against a plain Dijkstra baseline, on the paper's room and synthetic grids.

    .venv/bin/python benchmarks/bench_astar.py            # from the repository root; ~10-30 s

Prints a markdown table: best-of-N wall time of `astar` alone, of the full `GridPlanner.plan`
(projection + A* + line-of-sight smoothing) where the case is a room, and of a plain Dijkstra with
the same move rules (8-connected, no corner cutting, costs 1 / sqrt(2)) written here as the baseline,
plus the speed-up ratio and a check that both found the same cost.
"""

from __future__ import annotations

import heapq
import math
import sys
import time
from pathlib import Path as FsPath

import numpy as np

sys.path.insert(0, str(FsPath(__file__).resolve().parents[1]))

from dronevla_cli.planning.astar import astar, path_cost  # noqa: E402
from dronevla_cli.planning.planner import GridPlanner, build_room_grid  # noqa: E402

ROOM = (-3.0, 3.0, -3.0, 3.0)
TABLE = ((0.0, 0.0), (1.2, 0.8), 0.3, 0.35)  # centre, size, yaw, inflation
PERSON = ((1.5, 1.0), 0.75)  # centre, body radius + safety margin
ROOM_START, ROOM_GOAL = (-2.5, -2.5, 0.2), (2.5, 2.5, 1.0)


def dijkstra(occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float | None:
    """Baseline: textbook Dijkstra on (ix, iy) tuples with a dict of distances; returns the cost."""
    nx, ny = occ.shape
    free = ~occ
    moves = [(dx, dy, math.sqrt(2.0) if dx and dy else 1.0)
             for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0)]  # fmt: skip
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if (x, y) in done:
            continue
        if (x, y) == goal:
            return d
        done.add((x, y))
        for dx, dy, step in moves:
            n = (x + dx, y + dy)
            if not (0 <= n[0] < nx and 0 <= n[1] < ny) or not free[n]:
                continue
            if dx and dy and not (free[x + dx, y] and free[x, y + dy]):
                continue
            nd = d + step
            if nd < dist.get(n, math.inf):
                dist[n] = nd
                heapq.heappush(heap, (nd, n))
    return None


def best_of(fn, repeats: int) -> tuple[float, object]:
    best, out = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def synthetic(kind: str, n: int) -> np.ndarray:
    occ = np.zeros((n, n), dtype=bool)
    if kind == "20% random":
        occ = np.random.default_rng(0).random((n, n)) < 0.2
    elif kind == "two walls":
        occ[n // 3, : int(0.8 * n)] = True  # open at the top
        occ[2 * n // 3, int(0.2 * n) :] = True  # open at the bottom
    occ[0, 0] = occ[n - 1, n - 1] = False
    return occ


def main() -> None:
    rows = []
    for res in (0.05, 0.025):
        grid = build_room_grid(ROOM, res, 0.3, table=TABLE, people=[PERSON])
        s, g = grid.world_to_cell(ROOM_START), grid.world_to_cell(ROOM_GOAL)
        t_astar, cells = best_of(lambda grid=grid, s=s, g=g: astar(grid.occ, s, g), 5)
        planner = GridPlanner()
        t_plan, _ = best_of(lambda grid=grid, p=planner: p.plan(grid, ROOM_START, ROOM_GOAL, 1.2, "bench"), 5)
        t_dij, ref = best_of(lambda grid=grid, s=s, g=g: dijkstra(grid.occ, s, g), 2)
        name = f"6x6 m room, table + person, {res} m"
        rows.append((name, grid.shape, t_astar, t_plan, t_dij, cells, ref))
    for n in (100, 300):
        for kind in ("empty", "20% random", "two walls"):
            occ = synthetic(kind, n)
            s, g = (0, 0), (n - 1, n - 1)
            t_astar, cells = best_of(lambda occ=occ, s=s, g=g: astar(occ, s, g), 3)
            t_dij, ref = best_of(lambda occ=occ, s=s, g=g: dijkstra(occ, s, g), 1 if n > 100 else 2)
            rows.append((f"{n}x{n} {kind}, corner to corner", occ.shape, t_astar, None, t_dij, cells, ref))

    print("| case | cells | A* ms | plan ms (A* + smoothing) | Dijkstra ms | Dijkstra / A* | same cost |")
    print("|---|---|---|---|---|---|---|")
    for name, shape, t_astar, t_plan, t_dij, cells, ref in rows:
        if cells is None or ref is None:
            same = "both none" if cells is None and ref is None else "MISMATCH"
        else:
            same = "yes" if abs(path_cost(cells) - ref) < 1e-9 else "MISMATCH"
        plan = f"{t_plan * 1e3:.1f}" if t_plan is not None else "-"
        print(
            f"| {name} | {shape[0]}x{shape[1]} | {t_astar * 1e3:.1f} | {plan} | {t_dij * 1e3:.1f} "
            f"| {t_dij / t_astar:.1f}x | {same} |"
        )
    print(f"\nPython {sys.version.split()[0]}, numpy {np.__version__}; best of 5 (rooms) / 3 (A*) runs.")


if __name__ == "__main__":
    main()
