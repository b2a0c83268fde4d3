"""The human-aware global planner: room grid, A*, line-of-sight smoothing, setpoints at altitude.

    grid = build_room_grid((-3, 3, -3, 3), 0.05, wall_margin_m=0.3,
                           table=((0.0, 0.0), (1.2, 0.8), 0.0, 0.35), people=[((2.0, 0.5), 0.75)])
    path = GridPlanner().plan(grid, start_xyz, goal_xyz, altitude_m=1.2, leg="home_object")

Planning is in the horizontal plane; every waypoint flies at the altitude the mission gives.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from dronevla_cli.planning.astar import METHODS, astar
from dronevla_cli.planning.grid import OccupancyGrid
from dronevla_cli.planning.smoothing import smooth_line_of_sight
from dronevla_cli.types import Path, Setpoint


class PlanningError(Exception):
    """No safe path for one leg of the mission: ``leg`` names it, ``reason`` says why."""

    def __init__(self, leg: str, reason: str) -> None:
        super().__init__(f"cannot plan leg '{leg}': {reason}")
        self.leg = leg
        self.reason = reason


def build_room_grid(
    bounds: Sequence[float],
    resolution: float = 0.05,
    wall_margin_m: float = 0.0,
    table: tuple[Sequence[float], Sequence[float], float, float] | None = None,
    people: Iterable[tuple[Sequence[float], float]] = (),
) -> OccupancyGrid:
    """The room's occupancy grid: walls, the table and each person.

    ``bounds = (x_min, x_max, y_min, y_max)`` m; ``table = (center_xy, size_xy, yaw_rad, inflate_m)``;
    ``people = [(center_xy, radius_m), ...]`` where ``radius_m`` is the body radius plus the safety
    margin (the caller owns both numbers).
    """
    grid = OccupancyGrid(bounds, resolution)
    if wall_margin_m > 0.0:
        grid.add_border(wall_margin_m)
    if table is not None:
        center_xy, size_xy, yaw_rad, inflate_m = table
        grid.add_rectangle(center_xy, size_xy, yaw_rad, inflate_m)
    for center_xy, radius_m in people:
        grid.add_circle(center_xy, radius_m)
    return grid


def _fmt(xy: np.ndarray) -> str:
    return f"({xy[0]:.2f}, {xy[1]:.2f})"


class GridPlanner:
    """A* on the occupancy grid, then line-of-sight smoothing (paper, "Motion planning with human awareness").

    ``max_snap_m`` bounds how far a start or goal that lies inside an obstacle may be moved to the
    nearest free cell; farther than that and the leg fails instead of silently going somewhere else
    (``None``: no bound). ``smooth=False`` keeps every grid cell (for debugging and comparisons).
    ``search`` is ``"jps"`` (jump point search) or ``"astar"``: paths of equal cost, JPS faster.
    """

    def __init__(self, max_snap_m: float | None = 1.5, smooth: bool = True, search: str = "jps") -> None:
        if search not in METHODS:
            raise ValueError(f"unknown search {search!r}; choose one of {', '.join(METHODS)}")
        self.max_snap_m = max_snap_m
        self.smooth = smooth
        self.search = search

    def _snap(self, grid: OccupancyGrid, xy: np.ndarray, what: str, leg: str) -> tuple[tuple[int, int], bool]:
        """The free cell to search from for ``xy`` and whether ``xy`` itself may be used as a waypoint.

        ``xy`` is usable only when no cell its closed neighbourhood touches is occupied (the point may
        sit exactly on the edge of an occupied cell); otherwise the search starts from the nearest
        free cell and the leg goes through that cell's centre.
        """
        cell = grid.world_to_cell(xy)
        if grid.is_free(cell) and grid.segment_is_free(xy, xy):
            return cell, True
        try:
            free = grid.nearest_free(cell)
        except ValueError:
            reason = f"the {what} {_fmt(xy)} is blocked and the grid has no free cell"
            raise PlanningError(leg, reason) from None
        snap_m = float(np.linalg.norm(grid.cell_to_world(free) - xy))
        if self.max_snap_m is not None and snap_m > self.max_snap_m:
            raise PlanningError(
                leg,
                f"the {what} {_fmt(xy)} is inside an obstacle and the nearest free cell is {snap_m:.2f} m "
                f"away (more than max_snap_m={self.max_snap_m:.2f} m)",
            )
        return free, False

    def plan(
        self,
        grid: OccupancyGrid,
        start_xyz: Sequence[float],
        goal_xyz: Sequence[float],
        altitude_m: float,
        leg: str,
    ) -> Path:
        """A smoothed collision-free path from ``start_xyz`` to ``goal_xyz`` at ``altitude_m``.

        Start and goal are projected to the nearest free cells. The polyline begins at the real start
        xy and ends at the real goal xy when that point is free, else at the projected goal cell's
        centre; every waypoint has ``z = altitude_m`` (the start's own z is ignored: the mission
        climbs or descends to the leg's altitude first). ``Path.cost_m`` is the smoothed length.
        Raises ``PlanningError`` when a projection fails or no path exists.
        """
        start_xy = np.asarray(start_xyz, dtype=float)[:2]
        goal_xy = np.asarray(goal_xyz, dtype=float)[:2]
        start_cell, start_ok = self._snap(grid, start_xy, "start", leg)
        goal_cell, goal_ok = self._snap(grid, goal_xy, "goal", leg)
        cells = astar(grid.occ, start_cell, goal_cell, method=self.search)
        if cells is None:
            raise PlanningError(
                leg,
                f"no collision-free path from {_fmt(start_xy)} to {_fmt(goal_xy)}: the goal is walled off "
                "from the start (obstacles, people and wall margins block every route)",
            )
        pts = grid.cells_to_world(cells)
        # A usable real endpoint lies in its (free) end cell, so swapping it for the cell centre keeps
        # the first and last segments inside free cells; a projected one is joined by an escape step.
        if start_ok:
            pts[0] = start_xy
        else:
            pts = np.vstack([start_xy, pts])
        if goal_ok:
            if len(cells) == 1 and start_ok:
                pts = np.vstack([pts, goal_xy])
            else:
                pts[-1] = goal_xy
        if self.smooth:
            # The escape step out of an obstacle is not smoothable: keep it and smooth what follows.
            head = 0 if start_ok else 1
            pts = np.vstack([pts[:head], smooth_line_of_sight(grid, pts[head:])])
        pts = _dedupe(pts)
        waypoints = np.column_stack([pts, np.full(len(pts), float(altitude_m))])
        length_m = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        return Path(leg=leg, waypoints=waypoints, cost_m=length_m)

    def replan(
        self,
        grid: OccupancyGrid,
        current_xyz: Sequence[float],
        goal_xyz: Sequence[float],
        altitude_m: float,
        leg: str,
        previous: Path | None = None,
    ) -> Path:
        """Plan again from where the drone is now on an updated grid (e.g. the person moved).

        When ``previous`` is given, still ends at ``goal_xyz`` and the rest of it (from the point nearest
        ``current_xyz`` on) is collision-free on the new grid, that remainder is returned, starting at
        ``current_xyz``: the drone keeps its course instead of jittering between equal-cost routes.
        Otherwise this is ``plan`` from ``current_xyz`` on the new grid.
        """
        if previous is not None:
            kept = _remaining_if_free(grid, previous, current_xyz, goal_xyz, altitude_m, leg)
            if kept is not None:
                return kept
        return self.plan(grid, current_xyz, goal_xyz, altitude_m, leg)


def _dedupe(pts: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicate points (e.g. a start that sits on a cell centre); the ends stay exact."""
    keep = [pts[0]]
    for p in pts[1:]:
        if np.linalg.norm(p - keep[-1]) > 1e-9:
            keep.append(p)
        elif len(keep) > 1:
            keep[-1] = p
    return np.asarray(keep)


def _remaining_if_free(
    grid: OccupancyGrid,
    previous: Path,
    current_xyz: Sequence[float],
    goal_xyz: Sequence[float],
    altitude_m: float,
    leg: str,
) -> Path | None:
    """``previous`` from the point nearest ``current_xyz`` onwards, if it is still valid, else ``None``."""
    wp = np.asarray(previous.waypoints, dtype=float)
    if len(wp) < 2:
        return None
    xy = wp[:, :2]
    cur = np.asarray(current_xyz, dtype=float)[:2]
    goal = np.asarray(goal_xyz, dtype=float)[:2]
    # The old path may end at a projected goal cell: accept it when it is within one cell of the goal.
    if np.linalg.norm(xy[-1] - goal) > grid.resolution * math.sqrt(2.0):
        return None
    a, b = xy[:-1], xy[1:]
    ab = b - a
    ab_len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    t = np.clip(np.einsum("ij,ij->i", cur - a, ab) / ab_len2, 0.0, 1.0)
    seg = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - cur, axis=1)))
    rest = np.vstack([cur, xy[seg + 1 :]])
    rest = _dedupe(rest)
    if len(rest) < 2:  # already at the goal: let plan() decide what a one-point leg looks like
        return None
    for p, q in zip(rest[:-1], rest[1:], strict=False):
        if not grid.segment_is_free(p, q):
            return None
    waypoints = np.column_stack([rest, np.full(len(rest), float(altitude_m))])
    length_m = float(np.sum(np.linalg.norm(np.diff(rest, axis=0), axis=1)))
    return Path(leg=leg, waypoints=waypoints, cost_m=length_m)


def path_to_setpoints(path: Path, yaw_rad: float | None = None) -> list[Setpoint]:
    """Position setpoints for each waypoint of ``path`` after the first (the drone is already there).

    With ``yaw_rad=None`` each setpoint faces along the segment that leads to it (ENU yaw, from +x
    counter-clockwise); otherwise every setpoint holds ``yaw_rad``.
    """
    wp = np.asarray(path.waypoints, dtype=float)
    out: list[Setpoint] = []
    for p, q in zip(wp[:-1], wp[1:], strict=False):
        heading = math.atan2(q[1] - p[1], q[0] - p[0]) if yaw_rad is None else float(yaw_rad)
        out.append(Setpoint(p_world=q.copy(), yaw_rad=heading))
    return out
