"""OccupancyGrid: geometry, rasterising by cell centres, projection, the supercover segment test."""

import math

import numpy as np
import pytest

from dronevla_cli.planning.grid import OccupancyGrid


def occupied(grid: OccupancyGrid) -> set[tuple[int, int]]:
    return {(int(i), int(j)) for i, j in np.argwhere(grid.occ)}


def unit_grid() -> OccupancyGrid:
    """A 1 m x 1 m room at 0.1 m: cell (i, j) has its centre at (0.05 + 0.1 i, 0.05 + 0.1 j)."""
    return OccupancyGrid((0.0, 1.0, 0.0, 1.0), 0.1)


def test_shape_and_cell_centres():
    grid = OccupancyGrid((-3.0, 3.0, -3.0, 3.0), 0.05)
    assert grid.shape == (120, 120)
    np.testing.assert_allclose(grid.cell_to_world((0, 0)), [-2.975, -2.975])
    np.testing.assert_allclose(grid.cell_to_world((119, 119)), [2.975, 2.975])
    assert grid.world_to_cell((-2.975, -2.975)) == (0, 0)
    assert grid.world_to_cell((0.0, 0.0)) == (60, 60)  # the lower-left corner of cell (60, 60)
    assert grid.world_to_cell((0.049, -0.001)) == (60, 59)
    # Outside the room: clamped to the nearest edge cell.
    assert grid.world_to_cell((-10.0, 10.0)) == (0, 119)
    for cell in [(0, 0), (17, 99), (119, 3)]:
        assert grid.world_to_cell(grid.cell_to_world(cell)) == cell
    np.testing.assert_allclose(grid.cells_to_world([(0, 0), (1, 2)]), [[-2.975, -2.975], [-2.925, -2.875]])


def test_bad_grid_arguments():
    with pytest.raises(ValueError):
        OccupancyGrid((1.0, 0.0, 0.0, 1.0), 0.1)
    with pytest.raises(ValueError):
        OccupancyGrid((0.0, 1.0, 0.0, 1.0), 0.0)


def test_circle_marks_cells_whose_centres_are_inside():
    grid = unit_grid()
    grid.add_circle((0.5, 0.5), 0.15)  # the four centres at 0.0707 m; the next ring is at 0.158 m
    assert occupied(grid) == {(4, 4), (4, 5), (5, 4), (5, 5)}
    grid.add_circle((0.5, 0.5), 0.16)  # now the ring at 0.158 m joins
    assert occupied(grid) == {(4, 4), (4, 5), (5, 4), (5, 5), (3, 4), (3, 5), (6, 4), (6, 5),
                              (4, 3), (5, 3), (4, 6), (5, 6)}  # fmt: skip

    plus = unit_grid()
    plus.add_circle((0.25, 0.75), 0.11)  # centred on cell (2, 7): its 4 axial neighbours at 0.1 m
    assert occupied(plus) == {(2, 7), (1, 7), (3, 7), (2, 6), (2, 8)}


def test_circle_clipped_at_the_room_edge():
    grid = unit_grid()
    grid.add_circle((0.0, 0.0), 0.1)  # only (0, 0) has its centre (0.05, 0.05) within 0.1 m
    assert occupied(grid) == {(0, 0)}
    grid.add_circle((5.0, 5.0), 0.5)  # entirely outside: nothing
    assert occupied(grid) == {(0, 0)}


def test_rectangle_axis_aligned_and_rotated():
    grid = unit_grid()
    grid.add_rectangle((0.5, 0.5), (0.4, 0.2), 0.0, 0.0)  # |x - 0.5| <= 0.2, |y - 0.5| <= 0.1
    assert occupied(grid) == {(i, j) for i in range(3, 7) for j in range(4, 6)}

    turned = unit_grid()
    turned.add_rectangle((0.5, 0.5), (0.4, 0.2), math.pi / 2, 0.0)
    assert occupied(turned) == {(i, j) for i in range(4, 6) for j in range(3, 7)}


def test_rectangle_inflation_has_rounded_corners():
    grid = unit_grid()
    # Grown by 0.06 m: |u| <= 0.26 -> ix 2..7, |v| <= 0.16 -> iy 3..6, but the four corner centres
    # are 0.0707 m from the table's corners (> 0.06), so they stay free.
    grid.add_rectangle((0.5, 0.5), (0.4, 0.2), 0.0, 0.06)
    block = {(i, j) for i in range(2, 8) for j in range(3, 7)}
    assert occupied(grid) == block - {(2, 3), (7, 3), (2, 6), (7, 6)}


def test_rectangle_rotated_45_degrees_against_a_per_cell_loop():
    grid = OccupancyGrid((-1.0, 1.0, -1.0, 1.0), 0.05)
    c, size, yaw, inflate = np.array([0.1, -0.2]), (0.8, 0.3), math.radians(45.0), 0.1
    grid.add_rectangle(c, size, yaw, inflate)
    expected = set()
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            x, y = grid.cell_to_world((i, j)) - c
            u = x * math.cos(yaw) + y * math.sin(yaw)
            v = -x * math.sin(yaw) + y * math.cos(yaw)
            d = math.hypot(max(abs(u) - size[0] / 2, 0.0), max(abs(v) - size[1] / 2, 0.0))
            if d <= inflate:
                expected.add((i, j))
    assert occupied(grid) == expected and len(expected) > 100


def test_border_walls_off_the_room():
    grid = unit_grid()
    grid.add_border(0.12)  # the outer ring of centres (0.05 m from a wall)
    ring = {(i, j) for i in range(10) for j in range(10) if min(i, j) == 0 or max(i, j) == 9}
    assert occupied(grid) == ring
    grid.add_border(0.2)  # centres at 0.05 and 0.15 m: two rings
    assert int(grid.occ.sum()) == 100 - 36


def test_is_free_and_nearest_free():
    grid = unit_grid()
    grid.occ[2:7, 2:7] = True
    assert grid.is_free((0, 0)) and not grid.is_free((4, 4)) and not grid.is_free((-1, 0))
    assert not grid.is_free((10, 0))
    assert grid.nearest_free((3, 3)) in {(1, 3), (3, 1)}
    assert grid.nearest_free((4, 4)) in {(1, 4), (4, 1), (7, 4), (4, 7)}
    assert grid.nearest_free((6, 5)) == (7, 5)
    assert grid.nearest_free((0, 9)) == (0, 9)
    grid.occ[:] = True
    with pytest.raises(ValueError):
        grid.nearest_free((0, 0))


def test_copy_is_independent():
    grid = unit_grid()
    other = grid.copy()
    other.add_circle((0.5, 0.5), 0.3)
    assert not grid.occ.any() and other.occ.any()
    assert other.bounds == grid.bounds and other.resolution == grid.resolution


def _touches(seg_a, seg_b, lo, hi, eps=1e-7) -> bool:
    """Liang-Barsky: does the closed segment meet the closed box [lo, hi] (grown by eps)?"""
    t0, t1 = 0.0, 1.0
    d = seg_b - seg_a
    for k in range(2):
        if abs(d[k]) < 1e-15:
            if seg_a[k] < lo[k] - eps or seg_a[k] > hi[k] + eps:
                return False
            continue
        ta, tb = (lo[k] - eps - seg_a[k]) / d[k], (hi[k] + eps - seg_a[k]) / d[k]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
        if t0 > t1:
            return False
    return True


def brute_force_cells(grid: OccupancyGrid, p0, p1) -> set[tuple[int, int]]:
    """Every in-grid cell whose closed square the segment touches, by testing each cell."""
    a, b = np.asarray(p0, float), np.asarray(p1, float)
    out = set()
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            lo = grid.origin_xy + np.array([i, j]) * grid.resolution
            if _touches(a, b, lo, lo + grid.resolution, eps=1e-7 * grid.resolution):
                out.add((i, j))
    return out


def test_segment_is_a_supercover_against_brute_force():
    rng = np.random.default_rng(7)
    grid = OccupancyGrid((-0.4, 0.4, -0.3, 0.5), 0.05)  # 16 x 16
    grid.occ[:] = rng.random(grid.shape) < 0.12
    for k in range(300):
        if k % 3 == 0:  # cell centres: exact diagonals through corners, runs along rows
            c = rng.integers(0, 16, size=(2, 2))
            p0, p1 = grid.cell_to_world(c[0]), grid.cell_to_world(c[1])
        else:
            p0, p1 = rng.uniform([-0.39, -0.29], [0.39, 0.49], size=(2, 2))
        cells = {(int(i), int(j)) for i, j in grid.segment_cells(p0, p1)}
        expected = brute_force_cells(grid, p0, p1)
        assert cells == expected, (p0, p1)
        assert grid.segment_is_free(p0, p1) == (not any(grid.occ[c] for c in expected)), (p0, p1)


def test_segment_through_a_shared_corner_is_blocked():
    grid = unit_grid()
    grid.occ[1, 0] = grid.occ[0, 1] = True
    # (0, 0) -> (1, 1) centres: the segment passes exactly through the corner the occupied cells share.
    assert not grid.segment_is_free(grid.cell_to_world((0, 0)), grid.cell_to_world((1, 1)))
    # A point on the edge of an occupied cell touches it.
    assert not grid.segment_is_free((0.1, 0.05), (0.1, 0.05))
    assert grid.segment_is_free((0.05, 0.05), (0.05, 0.05))
    # Leaving the grid is never free.
    assert not grid.segment_is_free((0.5, 0.5), (1.5, 0.5))
    # Free long diagonal away from the two cells.
    assert grid.segment_is_free(grid.cell_to_world((2, 2)), grid.cell_to_world((9, 9)))
