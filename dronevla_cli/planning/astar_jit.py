"""The compiled kernels behind ``planning.astar``: A* and jump point search, both compiled by numba.

Both search a flat, padded grid: ``blocked`` is the occupancy with one ring of occupied cells around it,
raveled row-major with row width ``w``, so no move needs a bounds check. Moves cost 1 (axial) and
sqrt(2) (diagonal); a diagonal needs both axial cells it passes between free (no corner cutting). The
heuristic is the octile distance, exact on an empty grid, so it is admissible and consistent.

Jump point search (Harabor & Grastien 2011; the no-corner-cutting rules of their 2014 paper) expands
only "jump points" and scans straight and diagonal runs between them without touching the open list.
On a uniform-cost 8-connected grid it returns paths of the same (optimal) cost as A*.

Both kernels are compiled once and cached on disk (``cache=True``); ``warm_up()`` compiles or loads them
before a mission's control loop starts.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)
_D = SQRT2 - 2.0  # octile: max + (sqrt2 - 1) * min == (dx + dy) + (sqrt2 - 2) * min
_NEW, _OPEN, _CLOSED = 0, 1, 2


@njit(cache=True, inline="always")
def _octile(dr: int, dc: int) -> float:
    """Octile distance of a (rows, columns) displacement: the cost of the shortest path on an empty grid."""
    dr, dc = abs(dr), abs(dc)
    return dr + dc + _D * min(dr, dc)


# The open list is a binary min-heap of rows (f, h, node) in one (capacity, 3) float64 array: one cache
# line per entry (three parallel arrays cost three), which made the search about 1.5x faster. Node
# indices are exact in a float64 up to 2**53. Ties on f go to the smaller h (the deeper node).
# The heap grows only in the search loop, before an expansion, by as much as one expansion can push
# (``_heap_room``): helpers that may return a new array made numba keep and release references on
# every push, and the jump point search took 25% longer (55 ms against 43 on 1000 x 1000, 20%).


@njit(cache=True, inline="always")
def _heap_push(heap, size, f, h, node):
    """Push (f, h, node) into ``heap`` (the caller keeps room for it); returns the new size."""
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if heap[p, 0] < f or (heap[p, 0] == f and heap[p, 1] <= h):
            break
        heap[i, 0], heap[i, 1], heap[i, 2] = heap[p, 0], heap[p, 1], heap[p, 2]
        i = p
    heap[i, 0], heap[i, 1], heap[i, 2] = f, h, node
    return size + 1


@njit(cache=True)
def _heap_room(heap, size, room):
    """``heap``, or a copy twice as long, so that ``room`` more entries fit after ``size``."""
    if size + room <= heap.shape[0]:
        return heap
    grown = np.empty((2 * heap.shape[0] + room, 3))
    grown[:size] = heap[:size]
    return grown


@njit(cache=True, inline="always")
def _heap_pop(heap, size):
    """Pop the smallest (f, h) entry; returns its node and the new size."""
    top = int(heap[0, 2])
    size -= 1
    f, h, node = heap[size, 0], heap[size, 1], heap[size, 2]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and (
            heap[c + 1, 0] < heap[c, 0] or (heap[c + 1, 0] == heap[c, 0] and heap[c + 1, 1] < heap[c, 1])
        ):
            c += 1
        if f < heap[c, 0] or (f == heap[c, 0] and h <= heap[c, 1]):
            break
        heap[i, 0], heap[i, 1], heap[i, 2] = heap[c, 0], heap[c, 1], heap[c, 2]
        i = c
    if size > 0:
        heap[i, 0], heap[i, 1], heap[i, 2] = f, h, node
    return top, size


@njit(cache=True)
def astar_flat(blocked, w, start, goal):
    """A* with the octile heuristic; returns parents (valid along the path) and expansions (-1: no path)."""
    n_cells = blocked.shape[0]
    # Only ``state`` is zeroed: g and parent are read only where state says they were written, which
    # keeps a large grid from paying for filling (and faulting in) two full-size arrays every plan.
    state = np.zeros(n_cells, dtype=np.uint8)  # _NEW, _OPEN or _CLOSED
    g = np.empty(n_cells)
    parent = np.empty(n_cells, dtype=np.int32)
    parent[start] = -1
    heap = np.empty((1 << 12, 3))
    d_row = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
    d_col = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)
    g_row, g_col = goal // w, goal % w
    g[start] = 0.0
    state[start] = _OPEN
    h0 = _octile(start // w - g_row, start % w - g_col)
    size = _heap_push(heap, 0, h0, h0, start)
    expanded = 0
    while size > 0:
        heap = _heap_room(heap, size, 8)
        cur, size = _heap_pop(heap, size)
        if state[cur] == _CLOSED:
            continue
        if cur == goal:
            return parent, expanded
        state[cur] = _CLOSED
        expanded += 1
        g_cur = g[cur]
        r, c = cur // w, cur % w
        for k in range(8):
            a, b = d_row[k] * w, d_col[k]
            n = cur + a + b
            if blocked[n] or (k >= 4 and (blocked[cur + a] or blocked[cur + b])):  # no corner cutting
                continue
            ng = g_cur + (1.0 if k < 4 else SQRT2)
            if state[n] != _NEW and ng >= g[n]:  # a closed cell's g is already optimal
                continue
            state[n] = _OPEN
            g[n] = ng
            parent[n] = cur
            h = _octile(r + d_row[k] - g_row, c + d_col[k] - g_col)
            size = _heap_push(heap, size, ng + h, h, n)
    return parent, -1


@njit(cache=True, inline="always")
def _scan_straight(blocked, n, d, side, goal):
    """Steps from ``n`` along axial offset ``d`` to the next jump point, or -1; ``side`` is perpendicular.

    A cell is a jump point when a neighbour beside it is free while the cell behind that neighbour
    is blocked: without corner cutting that neighbour can only be reached optimally through this cell.
    """
    steps = 0
    while True:
        n += d
        steps += 1
        if blocked[n]:
            return -1
        if n == goal:
            return steps
        if (not blocked[n + side] and blocked[n - d + side]) or (
            not blocked[n - side] and blocked[n - d - side]
        ):
            return steps


@njit(cache=True, inline="always")
def _successor_dirs(blocked, cur, dr, dc, w, dirs):
    """Fill ``dirs`` (k x 2) with the directions to scan from ``cur``, reached moving (dr, dc); returns k."""
    if dr == 0 and dc == 0:  # the start: every direction
        k = 0
        for r in (-1, 0, 1):
            for c in (-1, 0, 1):
                if r != 0 or c != 0:
                    dirs[k, 0], dirs[k, 1] = r, c
                    k += 1
        return k
    if dr != 0 and dc != 0:  # diagonal: both axial parts and the diagonal itself (natural neighbours)
        dirs[0, 0], dirs[0, 1] = dr, 0
        dirs[1, 0], dirs[1, 1] = 0, dc
        dirs[2, 0], dirs[2, 1] = dr, dc
        return 3
    d = dr * w + dc
    dirs[0, 0], dirs[0, 1] = dr, dc
    k = 1
    for s in (-1, 1):  # forced neighbours: free beside, blocked behind
        sr, sc = (0, s) if dr != 0 else (s, 0)
        side = sr * w + sc
        if not blocked[cur + side] and blocked[cur - d + side]:
            dirs[k, 0], dirs[k, 1] = sr, sc
            dirs[k + 1, 0], dirs[k + 1, 1] = dr + sr, dc + sc
            k += 2
    return k


@njit(cache=True, inline="always")
def _relax(state, g, parent, arrival, heap, size, cur, jp, ng, code, h):
    """Open ``jp`` at cost ``ng`` from ``cur`` unless it already has as good a cost; returns the heap size."""
    if state[jp] == _CLOSED or (state[jp] == _OPEN and ng >= g[jp]):
        return size
    state[jp] = _OPEN
    g[jp] = ng
    parent[jp] = cur
    arrival[jp] = code
    return _heap_push(heap, size, ng + h, h, jp)


@njit(cache=True, inline="always")
def _open_straight(blocked, state, g, parent, arrival, heap, size, cur, dr, dc, w, g_cur, goal):
    """The jump point (if any) of the straight scan from ``cur`` along (dr, dc), opened; the heap's size."""
    d = dr * w + dc
    m = _scan_straight(blocked, cur, d, w if dr == 0 else 1, goal)
    if m > 0:
        h = _octile(cur // w + m * dr - goal // w, cur % w + m * dc - goal % w)
        size = _relax(
            state, g, parent, arrival, heap, size, cur, cur + m * d, g_cur + m, 3 * (dr + 1) + (dc + 1), h
        )
    return size


@njit(cache=True, inline="always")
def _open_diagonal(blocked, state, g, parent, arrival, heap, size, cur, dr, dc, w, g_cur, goal):
    """The diagonal run from ``cur`` along (dr, dc): each cell's two axial scans, their jump points opened
    straight from ``cur`` (and the goal, if the run meets it); the heap's size."""
    r, c, g_row, g_col = cur // w, cur % w, goal // w, goal % w
    a, b = dr * w, dc
    n, k = cur, 0
    while not (blocked[n + a] or blocked[n + b]):  # no corner cutting
        n += a + b
        k += 1
        if blocked[n]:
            break
        nr, nc = r + k * dr, c + k * dc
        g_n = g_cur + k * SQRT2
        if n == goal:
            return _relax(state, g, parent, arrival, heap, size, cur, n, g_n, 3 * (dr + 1) + (dc + 1), 0.0)
        m = _scan_straight(blocked, n, a, 1, goal)
        if m > 0:
            h = _octile(nr + m * dr - g_row, nc - g_col)
            size = _relax(state, g, parent, arrival, heap, size, cur, n + m * a, g_n + m, 3 * (dr + 1) + 1, h)
        m = _scan_straight(blocked, n, b, w, goal)
        if m > 0:
            h = _octile(nr - g_row, nc + m * dc - g_col)
            size = _relax(state, g, parent, arrival, heap, size, cur, n + m * b, g_n + m, 3 + (dc + 1), h)
    return size


@njit(cache=True)
def jps_flat(blocked, w, start, goal):
    """Jump point search; returns the parent array over jump points and expansions (-1: no path).

    Diagonal runs are not pushed as nodes of their own: each diagonal cell's two axial scans are
    run on the spot and what they find is opened straight from ``cur`` (Harabor & Grastien 2014's
    pruning of intermediate nodes). An edge ``parent -> node`` is therefore diagonal steps first, then
    axial ones; ``trace_path`` walks it that way.
    """
    n_cells = blocked.shape[0]
    # Only ``state`` is zeroed: the others are read only where state says they were written.
    state = np.zeros(n_cells, dtype=np.uint8)  # _NEW, _OPEN or _CLOSED
    g = np.empty(n_cells)
    parent = np.empty(n_cells, dtype=np.int32)
    arrival = np.empty(n_cells, dtype=np.int8)  # how a jump point was reached: 3 * (dr + 1) + (dc + 1)
    parent[start] = -1
    arrival[start] = 4  # (0, 0): the start scans every direction
    heap = np.empty((1 << 12, 3))
    dirs = np.empty((8, 2), dtype=np.int64)
    g_row, g_col = goal // w, goal % w
    g[start] = 0.0
    state[start] = _OPEN
    h0 = _octile(start // w - g_row, start % w - g_col)
    size = _heap_push(heap, 0, h0, h0, start)
    # One expansion pushes at most one node per straight scan and two per step of a diagonal run.
    room = 2 * (n_cells // w + w) + 8
    expanded = 0
    while size > 0:
        heap = _heap_room(heap, size, room)
        cur, size = _heap_pop(heap, size)
        if state[cur] == _CLOSED:
            continue
        if cur == goal:
            return parent, expanded
        state[cur] = _CLOSED
        expanded += 1
        g_cur = g[cur]
        code = arrival[cur]
        n_dirs = _successor_dirs(blocked, cur, code // 3 - 1, code % 3 - 1, w, dirs)
        for i in range(n_dirs):
            dr, dc = dirs[i, 0], dirs[i, 1]
            if dr == 0 or dc == 0:
                size = _open_straight(
                    blocked, state, g, parent, arrival, heap, size, cur, dr, dc, w, g_cur, goal
                )
            else:
                size = _open_diagonal(
                    blocked, state, g, parent, arrival, heap, size, cur, dr, dc, w, g_cur, goal
                )
    return parent, -1


@njit(cache=True)
def trace_path(parent, w, start, goal):
    """Cells ``(row, col)`` of the unpadded grid from start to goal, filling in each edge between jump points.

    An edge ``p -> n`` is diagonal steps from ``p`` first, then axial steps: walked backwards from
    ``n``, the axial part comes first.
    """
    n_nodes = 1
    n = goal
    while n != start:
        p = parent[n]
        n_nodes += max(abs(n // w - p // w), abs(n % w - p % w))
        n = p
    out = np.empty((n_nodes, 2), dtype=np.int64)
    i = n_nodes - 1
    n = goal
    out[i, 0], out[i, 1] = n // w - 1, n % w - 1
    while n != start:
        p = parent[n]
        r, c = n // w, n % w
        dr, dc = p // w - r, p % w - c
        sr, sc = (dr > 0) - (dr < 0), (dc > 0) - (dc < 0)
        n_diag = min(abs(dr), abs(dc))
        for k in range(max(abs(dr), abs(dc))):
            if k < max(abs(dr), abs(dc)) - n_diag:  # the axial part
                if abs(dr) > abs(dc):
                    r += sr
                else:
                    c += sc
            else:
                r += sr
                c += sc
            i -= 1
            out[i, 0], out[i, 1] = r - 1, c - 1
        n = p
    return out


def warm_up() -> None:
    """Compile (or load from numba's on-disk cache) both kernels on a tiny grid: no JIT in a control loop."""
    blocked = np.pad(np.zeros((3, 3), dtype=np.bool_), 1, constant_values=True).ravel()
    for kernel in (astar_flat, jps_flat):
        parent, _ = kernel(blocked, 5, 6, 18)
        trace_path(parent, 5, 6, 18)
