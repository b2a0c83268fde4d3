"""Scripted behaviour of the simulated world: the person reaches for an object presented to them.

This is the world's side of the handover, not the mission's: the person raises a hand when a
drone holds an object steadily in front of them at about arm's length, follows the object with
the hand, and lowers it once they hold the object or the drone moves away.
"""

from __future__ import annotations

import math

import numpy as np

from dronevla_cli.config import HandoverSpec


class HandoverActor:
    """Drives the simulated person's arm from what the drone is doing."""

    def __init__(self, sim, handover: HandoverSpec, patience_s: float = 0.5, max_angle_deg: float = 50.0,
                 willing: bool = True):  # fmt: skip
        self.sim = sim
        self.handover = handover
        self.patience_s = patience_s
        self.max_angle = math.radians(max_angle_deg)
        self.willing = willing  # False: a person who never takes the object (fault injection)
        self._presenting_since: float | None = None
        self.reaching = False

    def presenting(self) -> bool:
        """A drone holding an object, nearly still, in front of the person within reach."""
        sim = self.sim
        if sim.held_object() is None:
            return False
        p, v = sim.drone_state()[:2]
        person = np.asarray(sim.person_position(), dtype=float)
        offset = np.asarray(p[:2]) - person
        dist = float(np.linalg.norm(offset))
        if dist > self.handover.distance_m + 0.3 or float(np.linalg.norm(v)) > 0.15:
            return False
        facing = sim.person_yaw()
        angle = abs(math.atan2(math.sin(math.atan2(offset[1], offset[0]) - facing),
                               math.cos(math.atan2(offset[1], offset[0]) - facing)))  # fmt: skip
        return angle <= self.max_angle

    def update(self, t: float) -> None:
        sim = self.sim
        if not self.willing:
            return
        if self.presenting():
            if self._presenting_since is None:
                self._presenting_since = t
            if t - self._presenting_since >= self.patience_s:
                sim.person_raise_hand(np.asarray(sim.object_position(sim.held_object()), dtype=float))
                self.reaching = True
            return
        self._presenting_since = None
        if self.reaching and sim.held_object() is None:
            # The person took the object (or the drone left): the arm comes back down.
            sim.person_lower_hand()
            self.reaching = False
