"""A* on an 8-connected occupancy grid (the paper's global planner), compiled by numba.

Moves cost 1 (axial) and sqrt(2) (diagonal), in cells; the heuristic is the octile distance in
grid-index space (the exact cost on an empty grid), which never overestimates the remaining cost and
is consistent, so the first time the goal is popped its cost is optimal. The default search is jump
point search, which on this uniform-cost grid finds a path of the same cost while expanding far fewer
cells; ``method="astar"`` runs plain A* (``astar_jit`` holds the kernels). On grids of at least
``astar_jit.BUCKET_MIN_CELLS`` cells jump point search keeps its open list in a bucket queue (about
twice as fast at 1000 x 1000), below that in a binary heap (so the paths seeded missions fly stay
exactly those they flew).

A diagonal move is allowed only when both axial cells it passes between are free: stepping from
``(i, j)`` to ``(i+1, j+1)`` needs ``(i+1, j)`` and ``(i, j+1)`` free. Otherwise the straight segment
between the two cell centres would cross the shared corner of an occupied cell, so the path would
touch an obstacle (and a drone flying it would graze one). With this rule every segment between
consecutive path cells passes only through free cells (``OccupancyGrid.segment_is_free`` holds).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence

import numpy as np

from dronevla_cli.planning import astar_jit

SQRT2 = math.sqrt(2.0)
METHODS = ("jps", "astar")
# One jump point search workspace per thread, for the last grid size it searched (a mission replans
# on one grid): its arrays are reused, not faulted in afresh every plan (``astar_jit.new_workspace``).
_WORK = threading.local()


def _workspace(n_cells: int, w: int) -> astar_jit.Workspace:
    key = (n_cells, w)
    if getattr(_WORK, "key", None) != key:
        _WORK.key, _WORK.work = key, astar_jit.new_workspace(n_cells, w)
    return _WORK.work


def astar(
    occ: np.ndarray, start_cell: Sequence[int], goal_cell: Sequence[int], method: str = "jps"
) -> list[tuple[int, int]] | None:
    """Shortest 8-connected path of cells from ``start_cell`` to ``goal_cell`` on ``occ`` (``[ix, iy]``).

    Returns the cells from start to goal inclusive (each a neighbour of the last), or ``None`` when the
    goal is unreachable or the start or goal cell is itself occupied. Raises ``ValueError`` for a cell
    outside the grid or an unknown ``method`` (``"jps"``, the default, or ``"astar"``).
    """
    if method not in METHODS:
        raise ValueError(f"unknown search method {method!r}; choose one of {', '.join(METHODS)}")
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

    # Flat indices into a copy padded with one ring of occupied cells: no bounds checks in the kernels.
    w = ny + 2
    blocked = np.pad(occ, 1, constant_values=True).ravel()
    start = (sx + 1) * w + (sy + 1)
    goal = (gx + 1) * w + (gy + 1)
    if method == "jps" and blocked.size >= astar_jit.BUCKET_MIN_CELLS:
        parent, expanded = astar_jit.jps_flat(blocked, w, start, goal, _workspace(blocked.size, w))
    elif method == "jps":
        parent, expanded = astar_jit.jps_heap_flat(blocked, w, start, goal)
    else:
        parent, expanded = astar_jit.astar_flat(blocked, w, start, goal)
    if expanded < 0:
        return None
    # tolist() first: iterating the numpy rows themselves costs more than the search on a small grid.
    return list(map(tuple, astar_jit.trace_path(parent, w, start, goal).tolist()))


def path_cost(cells: Sequence[Sequence[int]]) -> float:
    """Length of a cell path in cells (1 per axial step, sqrt(2) per diagonal step); 0 for <= 1 cell."""
    c = np.asarray(cells, dtype=float).reshape(-1, 2)
    if len(c) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(c, axis=0).T)))
