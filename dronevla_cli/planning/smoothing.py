"""Line-of-sight smoothing of a grid path: drop waypoints a straight, collision-free segment can skip."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dronevla_cli.planning.grid import OccupancyGrid


def smooth_line_of_sight(
    grid: OccupancyGrid, points_xy: Sequence[Sequence[float]] | np.ndarray
) -> np.ndarray:
    """Greedy farthest-visible-waypoint smoothing of a world polyline ``(N, 2)``; returns ``(M, 2)``, M <= N.

    From the current anchor (starting at the first point) the next kept waypoint is the farthest later
    point whose segment from the anchor is free by ``grid.segment_is_free`` (a conservative supercover
    test, so a kept segment never touches an occupied cell). The first and last points are always
    kept. Where not even the next point is visible from the anchor (an input segment that was already
    blocked, e.g. the escape step out of an obstacle) that point is kept as it is: smoothing only
    removes waypoints, it never invents a detour.
    """
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    n = len(pts)
    if n <= 2:
        return pts.copy()
    keep = [0]
    i = 0
    while i < n - 1:
        # Try the far end first: in a room most anchors see the goal or a late waypoint directly.
        j = n - 1
        while j > i + 1 and not grid.segment_is_free(pts[i], pts[j]):
            j -= 1
        keep.append(j)
        i = j
    return pts[keep]
