"""What the simulated world truly holds, for tests of missions whose world model names tracks ("red_cup#3")."""

from __future__ import annotations

import numpy as np

from dronevla_cli.record.reader import read_log


def located_target(log_path: str) -> str:
    """The simulated object the mission located as its target (the log's /truth/target)."""
    truth = read_log(log_path).json("/truth/target")
    return truth[0][1]["label"] if truth else ""


def object_nearest(sim, p_world) -> str:
    """The simulated object nearest a world position (a track's estimate)."""
    p = np.asarray(p_world, dtype=float)
    return min(sim.object_names, key=lambda n: float(np.linalg.norm(np.asarray(sim.object_position(n)) - p)))
