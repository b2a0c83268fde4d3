"""The MAVSDK venv for the tests in this folder (tests/mavsdk/mavsdk_venv.py says why it is separate)."""

from __future__ import annotations

import pytest

from tests.mavsdk.mavsdk_venv import VENV, MavsdkVenvError, make_mavsdk_venv


@pytest.fixture(scope="session")
def mavsdk_python():
    """The MAVSDK venv's interpreter (`.venv-mavsdk/`, made once)."""
    try:
        return make_mavsdk_venv(VENV)
    except MavsdkVenvError as exc:
        pytest.fail(str(exc), pytrace=False)
