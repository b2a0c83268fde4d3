"""A* on an 8-connected occupancy grid (the paper's global planner).

Moves cost 1 (axial) and sqrt(2) (diagonal), in cells; the heuristic is the Euclidean distance in
grid-index space, which never overestimates the remaining cost and is consistent, so the first time
the goal is popped its cost is optimal.

A diagonal move is allowed only when both axial cells it passes between are free: stepping from
``(i, j)`` to ``(i+1, j+1)`` needs ``(i+1, j)`` and ``(i, j+1)`` free. Otherwise the straight segment
between the two cell centres would cross the shared corner of an occupied cell, so the path would
touch an obstacle (and a drone flying it would graze one). With this rule every segment between
consecutive path cells passes only through free cells (``OccupancyGrid.segment_is_free`` holds).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np

SQRT2 = math.sqrt(2.0)


def astar(
    occ: np.ndarray, start_cell: Sequence[int], goal_cell: Sequence[int]
) -> list[tuple[int, int]] | None:
    """Shortest 8-connected path of cells from ``start_cell`` to ``goal_cell`` on ``occ`` (``[ix, iy]``).

    Returns the cells from start to goal inclusive, or ``None`` when the goal is unreachable or the
    start or goal cell is itself occupied. Raises ``ValueError`` for a cell outside the grid.
    """
    occ = np.asarray(occ, dtype=bool)
    if occ.ndim != 2:
        raise ValueError(f"occupancy must be a 2-D array, got shape {occ.shape}")
    nx, ny = occ.shape
    sx, sy = int(start_cell[0]), int(start_cell[1])
    gx, gy = int(goal_cell[0]), int(goal_cell[1])
    for name, (cx, cy) in (("start", (sx, sy)), ("goal", (gx, gy))):
        if not (0 <= cx < nx and 0 <= cy < ny):
            raise ValueError(f"{name} cell {(cx, cy)} is outside the {nx}x{ny} grid")
    if occ[sx, sy] or occ[gx, gy]:
        return None
    if (sx, sy) == (gx, gy):
        return [(sx, sy)]

    # Flat indices into a copy padded with one ring of occupied cells: no bounds checks in the loop.
    w = ny + 2
    blocked = np.pad(occ, 1, constant_values=True).ravel().tobytes()
    n_cells = (nx + 2) * w
    start = (sx + 1) * w + (sy + 1)
    goal = (gx + 1) * w + (gy + 1)
    goal_row, goal_col = gx + 1, gy + 1

    # Heuristic for every cell at once (numpy) rather than a hypot per push in the loop.
    rows, cols = np.divmod(np.arange(n_cells), w)
    h_of = np.hypot(rows - goal_row, cols - goal_col).tolist()
    g = [math.inf] * n_cells
    parent = [-1] * n_cells
    closed = bytearray(n_cells)
    axial = (w, -w, 1, -1)
    # (offset, the two axial offsets it passes between)
    diagonal = ((w + 1, w, 1), (w - 1, w, -1), (-w + 1, -w, 1), (-w - 1, -w, -1))
    push, pop = heapq.heappush, heapq.heappop

    g[start] = 0.0
    h0 = h_of[start]
    # Ties on f go to the smaller h (the deeper node): far fewer expansions on open floors.
    heap: list[tuple[float, float, int]] = [(h0, h0, start)]
    while heap:
        _, _, cur = pop(heap)
        if closed[cur]:
            continue
        if cur == goal:
            break
        closed[cur] = 1
        g_cur = g[cur]
        ng = g_cur + 1.0
        for d in axial:
            n = cur + d
            # A closed cell already has its optimal g (consistent heuristic), so ng >= g[n] skips it too.
            if blocked[n] or ng >= g[n]:
                continue
            g[n] = ng
            parent[n] = cur
            h = h_of[n]
            push(heap, (ng + h, h, n))
        ng = g_cur + SQRT2
        for d, a, b in diagonal:
            n = cur + d
            if blocked[n] or ng >= g[n] or blocked[cur + a] or blocked[cur + b]:
                continue
            g[n] = ng
            parent[n] = cur
            h = h_of[n]
            push(heap, (ng + h, h, n))
    else:
        return None

    path: list[tuple[int, int]] = []
    n = goal
    while n != -1:
        path.append((n // w - 1, n % w - 1))
        n = parent[n]
    path.reverse()
    return path


def path_cost(cells: Sequence[Sequence[int]]) -> float:
    """Length of a cell path in cells (1 per axial step, sqrt(2) per diagonal step); 0 for <= 1 cell."""
    c = np.asarray(cells, dtype=float).reshape(-1, 2)
    if len(c) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(c, axis=0).T)))
