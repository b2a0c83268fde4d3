"""A uniform 2-D occupancy grid of the room, in the world (ENU) horizontal plane.

Cell ``(ix, iy)`` covers ``[x_min + ix*res, x_min + (ix+1)*res) x [y_min + iy*res, y_min + (iy+1)*res)``
and stands for its centre. Obstacles are rasterised by cell centres, as in the paper: a cell is
occupied when its centre lies inside the (inflated) obstacle. ``occ`` is indexed ``[ix, iy]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

# Slack, in cells, that makes the segment traversal count near-touches as touches: float rounding
# must never let a segment slip through the shared corner of two occupied cells.
_TOUCH_EPS = 1e-9


class OccupancyGrid:
    """A boolean occupancy grid over ``bounds = (x_min, x_max, y_min, y_max)`` metres.

    ``resolution`` is the cell size in metres; when it does not divide the room the last row/column
    sticks out past ``x_max`` / ``y_max`` (``add_border`` still walls the room itself off).
    """

    def __init__(self, bounds: Sequence[float], resolution: float = 0.05) -> None:
        x_min, x_max, y_min, y_max = (float(b) for b in bounds)
        if not (x_max > x_min and y_max > y_min):
            raise ValueError(f"grid bounds must satisfy x_min < x_max and y_min < y_max, got {bounds}")
        if not resolution > 0.0:
            raise ValueError(f"grid resolution must be positive, got {resolution}")
        self.bounds = (x_min, x_max, y_min, y_max)
        self.resolution = float(resolution)
        # The small slack keeps e.g. 6.0 / 0.05 = 119.99999 from growing a spurious extra column.
        nx = max(1, math.ceil((x_max - x_min) / self.resolution - 1e-6))
        ny = max(1, math.ceil((y_max - y_min) / self.resolution - 1e-6))
        self.occ = np.zeros((nx, ny), dtype=bool)

    # --- geometry -------------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """``(nx, ny)``: number of cells along x and y."""
        return self.occ.shape  # type: ignore[return-value]

    @property
    def origin_xy(self) -> np.ndarray:
        """World position of the grid's lower-left corner (not a cell centre)."""
        return np.array([self.bounds[0], self.bounds[2]])

    def in_bounds(self, cell: Sequence[int]) -> bool:
        """True if ``cell`` indexes the grid."""
        ix, iy = int(cell[0]), int(cell[1])
        return 0 <= ix < self.occ.shape[0] and 0 <= iy < self.occ.shape[1]

    def world_to_cell(self, xy: Sequence[float]) -> tuple[int, int]:
        """The cell containing world point ``xy``; points outside the room map to the nearest edge cell."""
        g = (np.asarray(xy, dtype=float)[:2] - self.origin_xy) / self.resolution
        ix = min(max(math.floor(g[0]), 0), self.occ.shape[0] - 1)
        iy = min(max(math.floor(g[1]), 0), self.occ.shape[1] - 1)
        return (ix, iy)

    def cell_to_world(self, cell: Sequence[int]) -> np.ndarray:
        """World xy of the centre of ``cell``."""
        return self.origin_xy + (np.asarray(cell, dtype=float)[:2] + 0.5) * self.resolution

    def cells_to_world(self, cells: Sequence[Sequence[int]] | np.ndarray) -> np.ndarray:
        """World xy ``(N, 2)`` of the centres of ``cells`` ``(N, 2)``."""
        c = np.asarray(cells, dtype=float).reshape(-1, 2)
        return self.origin_xy + (c + 0.5) * self.resolution

    def _centres(self, ix0: int, ix1: int, iy0: int, iy1: int) -> tuple[np.ndarray, np.ndarray]:
        """World x (column) and y (row) centre coordinates of the cell block ``[ix0, ix1) x [iy0, iy1)``."""
        res = self.resolution
        xs = self.bounds[0] + (np.arange(ix0, ix1) + 0.5) * res
        ys = self.bounds[2] + (np.arange(iy0, iy1) + 0.5) * res
        return xs[:, None], ys[None, :]

    def _window(self, center_xy: np.ndarray, half_extent_m: float) -> tuple[int, int, int, int] | None:
        """Index block ``(ix0, ix1, iy0, iy1)`` that can hold centres within ``half_extent_m`` of a point."""
        lo = np.floor((center_xy - half_extent_m - self.origin_xy) / self.resolution).astype(int) - 1
        hi = np.ceil((center_xy + half_extent_m - self.origin_xy) / self.resolution).astype(int) + 1
        ix0, iy0 = max(lo[0], 0), max(lo[1], 0)
        ix1, iy1 = min(hi[0], self.occ.shape[0]), min(hi[1], self.occ.shape[1])
        if ix0 >= ix1 or iy0 >= iy1:
            return None
        return ix0, ix1, iy0, iy1

    # --- rasterising obstacles ----------------------------------------------------------------------

    def add_circle(self, center_xy: Sequence[float], radius_m: float) -> None:
        """Occupy every cell whose centre lies within ``radius_m`` of ``center_xy`` (boundary included)."""
        c = np.asarray(center_xy, dtype=float)[:2]
        win = self._window(c, float(radius_m))
        if win is None or radius_m < 0.0:
            return
        ix0, ix1, iy0, iy1 = win
        xs, ys = self._centres(ix0, ix1, iy0, iy1)
        self.occ[ix0:ix1, iy0:iy1] |= (xs - c[0]) ** 2 + (ys - c[1]) ** 2 <= radius_m**2

    def add_rectangle(
        self,
        center_xy: Sequence[float],
        size_xy: Sequence[float],
        yaw_rad: float = 0.0,
        inflate_m: float = 0.0,
    ) -> None:
        """Occupy every cell whose centre lies inside the rectangle grown by ``inflate_m``.

        The rectangle has full side lengths ``size_xy`` along its own axes, turned by ``yaw_rad``
        (counter-clockwise, ENU). The inflation is the true Minkowski sum with a disc of radius
        ``inflate_m`` (rounded corners), so every point of the inflated shape is at most ``inflate_m``
        from the table and every free centre keeps that distance.
        """
        c = np.asarray(center_xy, dtype=float)[:2]
        hx, hy = 0.5 * float(size_xy[0]), 0.5 * float(size_xy[1])
        inflate_m = max(float(inflate_m), 0.0)
        win = self._window(c, math.hypot(hx, hy) + inflate_m)
        if win is None:
            return
        ix0, ix1, iy0, iy1 = win
        xs, ys = self._centres(ix0, ix1, iy0, iy1)
        dx, dy = xs - c[0], ys - c[1]
        cos_y, sin_y = math.cos(yaw_rad), math.sin(yaw_rad)
        # Centres in the rectangle's own frame (rotate the world offset by -yaw).
        u = np.abs(cos_y * dx + sin_y * dy)
        v = np.abs(-sin_y * dx + cos_y * dy)
        ex, ey = np.maximum(u - hx, 0.0), np.maximum(v - hy, 0.0)
        self.occ[ix0:ix1, iy0:iy1] |= ex**2 + ey**2 <= inflate_m**2

    def add_border(self, margin_m: float) -> None:
        """Occupy every cell whose centre is nearer than ``margin_m`` to the room's walls (or beyond them)."""
        x_min, x_max, y_min, y_max = self.bounds
        xs, ys = self._centres(0, self.occ.shape[0], 0, self.occ.shape[1])
        dist_x = np.minimum(xs - x_min, x_max - xs)
        dist_y = np.minimum(ys - y_min, y_max - ys)
        self.occ |= (dist_x < margin_m) | (dist_y < margin_m)

    # --- queries ------------------------------------------------------------------------------------

    def is_free(self, cell: Sequence[int]) -> bool:
        """True if ``cell`` is inside the grid and not occupied."""
        return self.in_bounds(cell) and not bool(self.occ[int(cell[0]), int(cell[1])])

    def nearest_free(self, cell: Sequence[int]) -> tuple[int, int]:
        """The free cell nearest to ``cell`` (Euclidean in index space; ties go to the lowest index).

        Raises ``ValueError`` if the grid has no free cell at all.
        """
        if self.is_free(cell):
            return (int(cell[0]), int(cell[1]))
        free = np.argwhere(~self.occ)
        if free.size == 0:
            raise ValueError("the occupancy grid has no free cell")
        d2 = np.sum((free - np.asarray(cell, dtype=float)[:2]) ** 2, axis=1)
        ix, iy = free[int(np.argmin(d2))]
        return (int(ix), int(iy))

    def segment_cells(self, p0_xy: Sequence[float], p1_xy: Sequence[float]) -> np.ndarray:
        """Every cell ``(K, 2)`` whose closed square the segment ``p0 -> p1`` touches (a supercover).

        Passing exactly through a corner or along a cell edge counts every cell sharing it, so the
        traversal is conservative. Cells may lie outside the grid (the caller decides what that means).
        """
        a = (np.asarray(p0_xy, dtype=float)[:2] - self.origin_xy) / self.resolution
        b = (np.asarray(p1_xy, dtype=float)[:2] - self.origin_xy) / self.resolution
        # March along the longer axis so each column holds only a few cells.
        swap = abs(b[1] - a[1]) > abs(b[0] - a[0])
        if swap:
            a, b = a[::-1], b[::-1]
        (x0, y0), (x1, y1) = a, b
        xlo, xhi = min(x0, x1), max(x0, x1)
        cols = np.arange(math.ceil(xlo - 1.0 - _TOUCH_EPS), math.floor(xhi + _TOUCH_EPS) + 1)
        if xhi - xlo > 0.0:
            # The part of the segment over column i spans x in [max(i, xlo), min(i + 1, xhi)].
            slope = (y1 - y0) / (x1 - x0)
            ya = y0 + slope * (np.maximum(cols, xlo) - x0)
            yb = y0 + slope * (np.minimum(cols + 1.0, xhi) - x0)
            ylo, yhi = np.minimum(ya, yb), np.maximum(ya, yb)
        else:  # a single point (the longer axis has zero extent)
            ylo = np.full(cols.shape, min(y0, y1))
            yhi = np.full(cols.shape, max(y0, y1))
        jlo = np.ceil(ylo - 1.0 - _TOUCH_EPS).astype(np.int64)
        jhi = np.floor(yhi + _TOUCH_EPS).astype(np.int64)
        counts = np.maximum(jhi - jlo + 1, 0)
        ii = np.repeat(cols, counts)
        starts = np.repeat(np.cumsum(counts) - counts, counts)
        jj = np.repeat(jlo, counts) + (np.arange(ii.size) - starts)
        cells = np.stack([jj, ii], axis=1) if swap else np.stack([ii, jj], axis=1)
        return cells.astype(np.int64)

    def segment_is_free(self, p0_xy: Sequence[float], p1_xy: Sequence[float]) -> bool:
        """True if every cell the segment touches (see ``segment_cells``) is inside the grid and free.

        Same cells as ``segment_cells``, checked without building the cell list: smoothing calls this
        hundreds of times per plan, so it is kept to a handful of small numpy operations.
        """
        ox, oy, res = self.bounds[0], self.bounds[2], self.resolution
        x0, y0 = (float(p0_xy[0]) - ox) / res, (float(p0_xy[1]) - oy) / res
        x1, y1 = (float(p1_xy[0]) - ox) / res, (float(p1_xy[1]) - oy) / res
        occ = self.occ
        if abs(y1 - y0) > abs(x1 - x0):  # march along the longer axis: at most 3 cells per column
            x0, y0, x1, y1 = y0, x0, y1, x1
            occ = occ.T
        n_cols, n_rows = occ.shape
        xlo, xhi = min(x0, x1), max(x0, x1)
        i0, i1 = math.ceil(xlo - 1.0 - _TOUCH_EPS), math.floor(xhi + _TOUCH_EPS)
        j0 = math.ceil(min(y0, y1) - 1.0 - _TOUCH_EPS)
        j1 = math.floor(max(y0, y1) + _TOUCH_EPS)
        if i0 < 0 or j0 < 0 or i1 >= n_cols or j1 >= n_rows:
            return False
        if xhi - xlo <= 0.0:  # a single point
            return not bool(occ[i0 : i1 + 1, j0 : j1 + 1].any())
        cols = np.arange(i0, i1 + 1)
        slope = (y1 - y0) / (x1 - x0)
        ya = y0 + slope * (np.maximum(cols, xlo) - x0)
        yb = y0 + slope * (np.minimum(cols + 1.0, xhi) - x0)
        jlo = np.ceil(np.minimum(ya, yb) - (1.0 + _TOUCH_EPS)).astype(np.intp)
        jhi = np.floor(np.maximum(ya, yb) + _TOUCH_EPS).astype(np.intp)
        # |slope| <= 1, so a column's y-span is at most one cell: jhi - jlo <= 2.
        # Float rounding may push an end column a hair past the bounds checked above.
        np.clip(jlo, 0, n_rows - 1, out=jlo)
        np.minimum(jhi, n_rows - 1, out=jhi)
        if occ[cols, jlo].any():
            return False
        for k in (1, 2):
            j = jlo + k
            m = j <= jhi
            if m.any() and occ[cols[m], j[m]].any():
                return False
        return True

    def copy(self) -> OccupancyGrid:
        """An independent copy (the occupancy array is duplicated)."""
        new = OccupancyGrid.__new__(OccupancyGrid)
        new.bounds = self.bounds
        new.resolution = self.resolution
        new.occ = self.occ.copy()
        return new

    def __repr__(self) -> str:
        nx, ny = self.occ.shape
        return (
            f"OccupancyGrid(bounds={self.bounds}, resolution={self.resolution}, shape=({nx}, {ny}), "
            f"occupied={int(self.occ.sum())})"
        )
