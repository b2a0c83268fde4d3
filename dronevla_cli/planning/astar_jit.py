"""The compiled kernels behind ``planning.astar``: A* and jump point search, both compiled by numba.

Both search a flat, padded grid: ``blocked`` is the occupancy with one ring of occupied cells around it,
raveled row-major with row width ``w``, so no move needs a bounds check. Moves cost 1 (axial) and
sqrt(2) (diagonal); a diagonal needs both axial cells it passes between free (no corner cutting). The
heuristic is the octile distance, exact on an empty grid, so it is admissible and consistent.

Jump point search (Harabor & Grastien 2011; the no-corner-cutting rules of their 2014 paper) expands
only "jump points" and scans straight and diagonal runs between them without touching the open list.
On a uniform-cost 8-connected grid it returns paths of the same (optimal) cost as A*.

Jump point search keeps its open list in a bucket queue and may expand a jump point again when a
cheaper label arrives (see ``BUCKET_WIDTH``); it stops when no label left can improve the goal's cost,
so its cost is still the optimum. Plain A* keeps the binary heap.

Both kernels are compiled once and cached on disk (``cache=True``); ``warm_up()`` compiles or loads them
before a mission's control loop starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
    # Indexed as unsigned (every index here is >= 0 on the padded grid): numba then drops its negative-index
    # fix-up from each read, and jump point search on 1000 x 1000 with 20% obstacles took 13% less time.
    u = np.uint64
    steps = 0
    while True:
        n += d
        steps += 1
        # One branch a step, on one expression for every reason to stop (blocked, the goal, a forced
        # neighbour): on a random grid each of the separate tests it replaces went either way at random;
        # the bucket search on 1000 x 1000 with 20% obstacles took 7% less time (long empty runs, as
        # between the two walls, lose the first test's early exit: 1.65 ms against 1.52).
        stop = (
            blocked[u(n)]
            | (n == goal)
            | ((not blocked[u(n + side)]) & blocked[u(n - d + side)])
            | ((not blocked[u(n - side)]) & blocked[u(n - d - side)])
        )
        if stop:
            return -1 if blocked[u(n)] else steps


@njit(cache=True, inline="always")
def _forced_side(blocked, cur, d, side):
    """Whether the neighbour ``cur + side`` of a jump point reached along axial offset ``d`` is forced:
    free, while the cell behind it is blocked (without corner cutting it is reached best through ``cur``).
    One expression, no branch: numba then keeps no reference count on ``blocked`` for the call."""
    return (not blocked[np.uint64(cur + side)]) & blocked[np.uint64(cur - d + side)]


@njit(cache=True, inline="always")
def _fill_dirs(dirs, dr, dc, forced_lo, forced_hi):
    """Fill ``dirs`` (k x 2) with the directions to scan from a jump point reached moving (dr, dc); returns k.

    ``forced_lo`` / ``forced_hi`` (only read after an axial move): whether the neighbour on the side of
    offset -1 / +1 across the move is forced (``_forced_side``). The caller reads the grid for them, so
    this takes no grid: a helper reading ``blocked`` here cost numba a reference count on it every
    expansion (atomic adds; 2-7% of the bucket search in two comparisons, 5% of the heap search).
    """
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
    dirs[0, 0], dirs[0, 1] = dr, dc
    k = 1
    for s, forced in ((-1, forced_lo), (1, forced_hi)):  # forced neighbours and the diagonal past each
        if forced:
            sr, sc = (0, s) if dr != 0 else (s, 0)
            dirs[k, 0], dirs[k, 1] = sr, sc
            dirs[k + 1, 0], dirs[k + 1, 1] = dr + sr, dc + sc
            k += 2
    return k


@njit(cache=True, inline="always")
def _heap_relax(state, g, parent, arrival, heap, size, cur, jp, ng, code, h):
    """Open ``jp`` at cost ``ng`` from ``cur`` unless it already has as good a cost; returns the heap size."""
    if state[jp] == _CLOSED or (state[jp] == _OPEN and ng >= g[jp]):
        return size
    state[jp] = _OPEN
    g[jp] = ng
    parent[jp] = cur
    arrival[jp] = code
    return _heap_push(heap, size, ng + h, h, jp)


@njit(cache=True, inline="always")
def _heap_open_straight(blocked, state, g, parent, arrival, heap, size, cur, dr, dc, w, g_cur, goal):
    """The jump point (if any) of the straight scan from ``cur`` along (dr, dc), opened; the heap's size."""
    d = dr * w + dc
    m = _scan_straight(blocked, cur, d, w if dr == 0 else 1, goal)
    if m > 0:
        h = _octile(cur // w + m * dr - goal // w, cur % w + m * dc - goal % w)
        size = _heap_relax(
            state, g, parent, arrival, heap, size, cur, cur + m * d, g_cur + m, 3 * (dr + 1) + (dc + 1), h
        )
    return size


@njit(cache=True, inline="always")
def _heap_open_diagonal(blocked, state, g, parent, arrival, heap, size, cur, dr, dc, w, g_cur, goal):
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
            return _heap_relax(
                state, g, parent, arrival, heap, size, cur, n, g_n, 3 * (dr + 1) + (dc + 1), 0.0
            )
        m = _scan_straight(blocked, n, a, 1, goal)
        if m > 0:
            h = _octile(nr + m * dr - g_row, nc - g_col)
            size = _heap_relax(
                state, g, parent, arrival, heap, size, cur, n + m * a, g_n + m, 3 * (dr + 1) + 1, h
            )
        m = _scan_straight(blocked, n, b, w, goal)
        if m > 0:
            h = _octile(nr - g_row, nc + m * dc - g_col)
            size = _heap_relax(
                state, g, parent, arrival, heap, size, cur, n + m * b, g_n + m, 3 + (dc + 1), h
            )
    return size


@njit(cache=True)
def jps_heap_flat(blocked, w, start, goal):
    """Jump point search with a binary heap (the planner's below ``BUCKET_MIN_CELLS``); returns the
    parent array over jump points and expansions (-1: no path).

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
        dr, dc = code // 3 - 1, code % 3 - 1
        d, side = dr * w + dc, 1 if dr != 0 else w  # as in ``_jps``
        n_dirs = _fill_dirs(
            dirs, dr, dc, _forced_side(blocked, cur, d, -side), _forced_side(blocked, cur, d, side)
        )
        for i in range(n_dirs):
            dr, dc = dirs[i, 0], dirs[i, 1]
            if dr == 0 or dc == 0:
                size = _heap_open_straight(
                    blocked, state, g, parent, arrival, heap, size, cur, dr, dc, w, g_cur, goal
                )
            else:
                size = _heap_open_diagonal(
                    blocked, state, g, parent, arrival, heap, size, cur, dr, dc, w, g_cur, goal
                )
    return parent, -1


# Jump point search's open list is a bucket queue, not a heap: bucket ``b`` holds the entries with
# f in [b * delta, (b + 1) * delta), a LIFO list threaded through the entry arrays, in a ring of
# buckets long enough that no two live entries share a slot. A push and a pop are O(1), where the heap
# paid a sift over ~16 levels of a 30,000-entry heap: on 1000 x 1000 with 20% obstacles the search
# took half the time (27-31 ms against 60-65 in one run, the same paths).
#
# Within a bucket the order is not f's, so a jump point can be expanded before its best cost is known;
# it is then expanded again when a better one arrives (a label-correcting search: an entry whose g is
# above its cell's current g is stale and skipped). The search stops once the lowest bucket's floor
# reaches the goal's cost: every label left has f >= that, so none can improve it, and the cost is the
# optimum A* finds. With delta = 1/8 of a cell the re-expansions cost 0.7% (104,408 against 103,668).
#
# An entry is (g, key) with key = 16 * cell + the move that reached the cell (``3 * (dr + 1) + (dc +
# 1)``): the move rides in the queue, not in a per-cell array, which saved a cache miss per expansion.
BUCKET_WIDTH = 0.125  # cells of f per bucket (1/2 and 1/16 measured the same within noise)
# Grids smaller than this keep the heap search (``jps_heap_flat``): its order of expansion keeps the
# paths the seeded missions fly (5 cm cells) exactly, where the bucket queue's order picks another of
# two paths of equal cost now and then (seed 1's changed). Speed does not set it: at room scale both
# take about 0.1 ms, and on 300 x 300 with 20% obstacles the bucket queue took 2.4 ms, the heap 4.5.
BUCKET_MIN_CELLS = 250_000


@njit(cache=True)
def _bucket_ring(n_cells, w, delta):
    """Buckets in the ring (a power of two): more than the widest spread of f among live entries.

    A successor's f exceeds its parent's by at most twice the jump's cost (octile is consistent), a
    jump costs less than rows + columns, and the parent's f is within a bucket of the lowest."""
    n = 1
    while n * delta < 2.0 * (n_cells // w + w) + 4.0 * delta:
        n *= 2
    return n


@njit(cache=True, inline="always")
def _push(q_head, q_next, q_ent, n_ent, b_low, mask, f, g, key):
    """Append (g, key) to the bucket of ``f`` (never one below ``b_low``, the lowest still open:
    rounding may put a successor's f a hair under its parent's); returns the entry count."""
    u = np.uint64  # unsigned indices (all >= 0): no negative-index fix-up on each access, as in the scans
    b = max(int(f * (1.0 / BUCKET_WIDTH)), b_low)
    q_ent[u(n_ent), 0], q_ent[u(n_ent), 1] = g, key
    q_next[u(n_ent)] = q_head[u(b & mask)]
    q_head[u(b & mask)] = n_ent
    return n_ent + 1


@njit(cache=True, inline="always")
def _relax(labelled, g, parent, q_head, q_next, q_ent, n_ent, b_low, mask, cur, jp, ng, code, h):
    """Label ``jp`` with cost ``ng`` from ``cur`` unless it already has as good a one; the entry count.

    ``labelled`` is a bitset (one bit a cell, 128 kB at 1000 x 1000, cleared every search): most labels
    go to cells not labelled yet, and this test stays in cache where a 2-byte stamp per cell (2 MB) did
    not; 8% of the search's time."""
    u = np.uint64
    word, bit = u(jp >> 6), u(1) << u(jp & 63)
    if (labelled[word] & bit) and ng >= g[u(jp)]:
        return n_ent
    labelled[word] |= bit
    g[u(jp)], parent[u(jp)] = ng, cur
    return _push(q_head, q_next, q_ent, n_ent, b_low, mask, ng + h, ng, 16 * jp + code)


def _room(n_cells: int, w: int) -> int:
    """Most labels one expansion makes: 8 scans, two jump points per step of a diagonal run."""
    return 8 * (n_cells // w + w) + 8


@njit(cache=True)
def _jps_start(w, start, goal, labelled, g, parent, q_head, q_ent, q_next, st):
    """Open the search at ``start``: the queue holds only it; ``st`` gets the loop's state."""
    q_head[:] = -1
    labelled[:] = 0
    labelled[start >> 6] |= np.uint64(1) << np.uint64(start & 63)
    g[start], parent[start] = 0.0, -1
    h0 = _octile(start // w - goal // w, start % w - goal % w)
    b_low = int(h0 * (1.0 / BUCKET_WIDTH))
    key = 16 * start + 4  # 4: the move (0, 0), every direction
    n_ent = _push(q_head, q_next, q_ent, 0, b_low, q_head.shape[0] - 1, h0, 0.0, key)
    st[0], st[1], st[2], st[3], st[4] = b_low, n_ent, 1, 0, np.inf


@njit(cache=True)
def _jps(blocked, w, goal, labelled, g, parent, q_head, q_ent, q_next, room, st):
    """Run jump point search from the state ``st`` (lowest bucket, entries, live entries, expansions,
    the goal's cost) until it ends (returns False) or the entry arrays need more room (True: the caller
    grows them and calls again). No array is replaced in the loop: that made numba count references
    to them on every label, 30% of the search's time.

    Diagonal runs are not pushed as nodes of their own: each diagonal cell's two axial scans are
    run on the spot and what they find is labelled straight from ``cur`` (Harabor & Grastien 2014's
    pruning of intermediate nodes). An edge ``parent -> node`` is therefore diagonal steps first, then
    axial ones; ``trace_path`` walks it that way. The open list is the bucket queue above; expansions
    count a jump point expanded again with a better cost. The diagonal runs are written out in this
    loop, and it reads the grid for the forced neighbours itself (``_forced_side``) before
    ``_fill_dirs``: a helper that did both made numba count references to the grid and the directions
    every expansion (``NRT_incref`` in the compiled loop; now only at its entry and exits).
    """
    u = np.uint64  # every index below is >= 0: unsigned ones spare numba's negative-index fix-up
    mask, dirs = q_head.shape[0] - 1, np.empty((8, 2), dtype=np.int64)
    g_row, g_col = goal // w, goal % w
    b_low, n_ent, live, expanded, g_goal = int(st[0]), int(st[1]), int(st[2]), int(st[3]), st[4]
    while live > 0:
        e = q_head[u(b_low & mask)]
        if e < 0:
            b_low += 1
            continue
        if b_low * BUCKET_WIDTH >= g_goal:  # no label left can improve the goal's cost
            break
        q_head[u(b_low & mask)] = q_next[u(e)]
        live -= 1
        g_cur, key = q_ent[u(e), 0], int(q_ent[u(e), 1])
        cur, code = key >> 4, key & 15
        if g_cur > g[u(cur)]:
            continue  # stale: a better label came later
        if cur == goal:
            g_goal = g_cur
            continue
        if n_ent + room > q_ent.shape[0]:  # put the entry back and ask for room
            q_next[e], q_head[b_low & mask] = q_head[b_low & mask], e
            st[0], st[1], st[2], st[3], st[4] = b_low, n_ent, live + 1, expanded, g_goal
            return True
        expanded += 1
        before, r, c = n_ent, cur // w, cur % w
        dr, dc = code // 3 - 1, code % 3 - 1
        # ``side``: across an axial move; after a diagonal one or at the start the two flags are read (in
        # bounds) and ignored, which keeps this branch-free
        d, side = dr * w + dc, 1 if dr != 0 else w
        n_dirs = _fill_dirs(
            dirs, dr, dc, _forced_side(blocked, cur, d, -side), _forced_side(blocked, cur, d, side)
        )
        for i in range(n_dirs):
            dr, dc = dirs[u(i), 0], dirs[u(i), 1]
            a, b = dr * w, dc
            if dr == 0 or dc == 0:  # a straight scan
                m = _scan_straight(blocked, cur, a + b, w if dr == 0 else 1, goal)
                if m > 0:
                    h = _octile(r + m * dr - g_row, c + m * dc - g_col)
                    n_ent = _relax(labelled, g, parent, q_head, q_next, q_ent, n_ent, b_low, mask,
                                   cur, cur + m * (a + b), g_cur + m, 3 * (dr + 1) + (dc + 1), h)  # fmt: skip
                continue
            n, k = cur, 0  # a diagonal run: each cell's two axial scans
            # the next diagonal cell and both cells the step passes between free (no corner cutting)
            while not (blocked[u(n + a)] | blocked[u(n + b)] | blocked[u(n + a + b)]):
                n, k = n + a + b, k + 1
                g_n, n_row, n_col = g_cur + k * SQRT2, r + k * dr, c + k * dc
                if n == goal:
                    n_ent = _relax(labelled, g, parent, q_head, q_next, q_ent, n_ent, b_low, mask,
                                   cur, n, g_n, 3 * (dr + 1) + (dc + 1), 0.0)  # fmt: skip
                    break
                m = _scan_straight(blocked, n, a, 1, goal)
                if m > 0:
                    h = _octile(n_row + m * dr - g_row, n_col - g_col)
                    n_ent = _relax(labelled, g, parent, q_head, q_next, q_ent, n_ent, b_low, mask,
                                   cur, n + m * a, g_n + m, 3 * (dr + 1) + 1, h)  # fmt: skip
                m = _scan_straight(blocked, n, b, w, goal)
                if m > 0:
                    h = _octile(n_row - g_row, n_col + m * dc - g_col)
                    n_ent = _relax(labelled, g, parent, q_head, q_next, q_ent, n_ent, b_low, mask,
                                   cur, n + m * b, g_n + m, 3 + (dc + 1), h)  # fmt: skip
        live += n_ent - before
    st[0], st[1], st[2], st[3], st[4] = b_low, n_ent, live, expanded, g_goal
    return False


@dataclass
class Workspace:
    """The arrays one jump point search works in, for grids of ``n_cells`` (padded) cells in rows of ``w``.

    A workspace may serve search after search on grids of that size (``planning.astar`` keeps one per
    thread), so a plan does not fault in fresh pages for 13 MB of arrays (1000 x 1000). Only the
    ``labelled`` bitset and the bucket heads are cleared per search; ``g`` and ``parent`` are read only
    where ``labelled`` says this search wrote them. The entry arrays grow when a search needs more room.
    """

    labelled: np.ndarray  # one bit a cell: labelled by this search
    g: np.ndarray  # the best cost found to each labelled cell
    parent: np.ndarray  # the jump point it was reached from
    q_head: np.ndarray  # the newest entry of each bucket in the ring, -1: an empty bucket
    q_ent: np.ndarray  # entries: (g, 16 * cell + move)
    q_next: np.ndarray  # the entry below each one in its bucket


def new_workspace(n_cells: int, w: int) -> Workspace:
    """A fresh ``Workspace`` for grids of ``n_cells`` padded cells in rows of ``w``."""
    return Workspace(
        labelled=np.zeros((n_cells >> 6) + 1, dtype=np.uint64),
        g=np.empty(n_cells),
        parent=np.empty(n_cells, dtype=np.int32),
        q_head=np.empty(_bucket_ring(n_cells, w, BUCKET_WIDTH), dtype=np.int32),
        q_ent=np.empty((1 << 14, 2)),
        q_next=np.empty(1 << 14, dtype=np.int32),
    )


def jps_flat(blocked, w, start, goal, work: Workspace | None = None):
    """Jump point search; returns the parent array over jump points and expansions (-1: no path).

    ``work``: a ``new_workspace`` of this grid size to search in (default: a fresh one); the parent
    array returned is its own, valid until its next search.
    """
    if work is None:
        work = new_workspace(blocked.shape[0], w)
    st = np.empty(5)
    _jps_start(w, start, goal, work.labelled, work.g, work.parent, work.q_head, work.q_ent, work.q_next, st)
    room = _room(blocked.shape[0], w)
    while _jps(blocked, w, goal, work.labelled, work.g, work.parent, work.q_head, work.q_ent, work.q_next,
               room, st):  # fmt: skip
        n_ent = int(st[1])
        grown = np.empty((2 * work.q_ent.shape[0] + room, 2))
        grown[:n_ent] = work.q_ent[:n_ent]
        links = np.empty(grown.shape[0], dtype=np.int32)
        links[:n_ent] = work.q_next[:n_ent]
        work.q_ent, work.q_next = grown, links
    return work.parent, (int(st[3]) if st[4] < np.inf else -1)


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
    for kernel in (astar_flat, jps_heap_flat, jps_flat):
        parent, _ = kernel(blocked, 5, 6, 18)
        trace_path(parent, 5, 6, 18)
