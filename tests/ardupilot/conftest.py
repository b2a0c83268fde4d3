"""The real ArduCopter SITL firmware: ../shared/sitl/arducopter beside the repository, or
$DRONEVLA_ARDUPILOT_SITL. These tests fly it; they need it and fail (never skip) without it."""

from __future__ import annotations

import pytest

from dronevla_cli.sim.ardupilot_sitl import find_sitl_binary


@pytest.fixture(scope="session")
def sitl_binary():
    return find_sitl_binary(None)


@pytest.fixture(scope="module")
def airframe(specs):
    """(platform, world, mission): the default config and the fetch mission (tests/conftest.py's specs)."""
    return specs
