"""Real dry-run logs shared by the exporter tests (geometric policy, a single survey view: a few s each).
They are tests/conftest.py's red_cup_flight, one flight per seed per session."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def flight_log(red_cup_flight) -> Path:
    """One mission (seed 0) and its MCAP log."""
    return red_cup_flight(0)


@pytest.fixture(scope="session")
def flight_logs(red_cup_flight) -> list[Path]:
    """Three missions (seeds 0, 1, 3) and their logs, in one folder."""
    return [red_cup_flight(seed) for seed in (0, 1, 3)]
