"""The real ArduCopter SITL firmware: ../shared/sitl/arducopter beside the repository, or
$DRONEVLA_ARDUPILOT_SITL. These tests fly it; they need it and fail (never skip) without it."""

from __future__ import annotations

import pytest

from dronevla_cli.config import load_mission, load_platform, load_world
from dronevla_cli.resources import MISSIONS_DIR
from dronevla_cli.sim.ardupilot_sitl import find_sitl_binary


@pytest.fixture(scope="session")
def sitl_binary():
    return find_sitl_binary(None)


@pytest.fixture(scope="session")
def airframe():
    """(platform, world, mission): the default config and the fetch mission."""
    platform, platform_file = load_platform(None)
    world = load_world(platform, platform_file, None)
    return platform, world, load_mission(MISSIONS_DIR / "fetch_and_handover.yaml")
