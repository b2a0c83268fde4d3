"""Where every component reads the time: sim time in the simulator, monotonic wall time for real flights.

    from dronevla_cli.clock import SimClock, WallClock
    clock = SimClock(sim)            # sleep_until(t) advances the simulation to t
    clock = WallClock()              # now() counts seconds from creation; sleep_until sleeps
    t = clock.now(); clock.sleep_until(t + 0.02)

This module is the one place that reads wall time for flight control; nothing else calls time.time().
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Seconds since the mission's start, and a way to wait for a later time."""

    def now(self) -> float: ...

    def sleep_until(self, t: float) -> None: ...


class SteppedSim(Protocol):
    """What a SimClock needs of the simulation (sim/simulation.py's Simulation): its time and a step."""

    @property
    def t(self) -> float: ...

    def advance_to(self, t: float) -> None: ...


class SimClock:
    """Sim time of a Simulation; `sleep_until` steps the physics to `t` (faster than real time)."""

    def __init__(self, sim: SteppedSim):
        self._sim = sim

    def now(self) -> float:
        return self._sim.t

    def sleep_until(self, t: float) -> None:
        self._sim.advance_to(t)


class WallClock:
    """Monotonic wall time from the clock's creation; `sleep_until` sleeps (at once if `t` has passed)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def sleep_until(self, t: float) -> None:
        remaining = t - self.now()
        if remaining > 0.0:
            time.sleep(remaining)
