"""MAVSDK-Python 3.17.4 in a venv of its own (`.venv-mavsdk/` at the repo root, made once).

MAVSDK needs protobuf >= 6.32 while the project's venv holds mediapipe's protobuf < 5; MAVSDK is a client
in a process of its own anyway (MAVLink over UDP to `sim serve`), so it gets its own interpreter.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from dronevla_cli.config import PROJECT_ROOT

MAVSDK_VERSION = "3.17.4"
VENV = PROJECT_ROOT / ".venv-mavsdk"
PIP_TIMEOUT_S = 300


def _venv_python():
    return VENV / "bin" / "python"


def _has_mavsdk() -> bool:
    if not _venv_python().exists():
        return False
    check = f"import importlib.metadata as m; assert m.version('mavsdk') == '{MAVSDK_VERSION}'"
    return subprocess.run([_venv_python(), "-c", check], capture_output=True, timeout=60).returncode == 0


@pytest.fixture(scope="session")
def mavsdk_python():
    """The MAVSDK venv's interpreter; made (python -m venv, pip install mavsdk==3.17.4) if missing."""
    if _has_mavsdk():
        return _venv_python()
    try:
        subprocess.run([sys.executable, "-m", "venv", "--clear", VENV], check=True, timeout=120)
        pip = subprocess.run(
            [_venv_python(), "-m", "pip", "install", "-q", "--disable-pip-version-check",
             f"mavsdk=={MAVSDK_VERSION}"],  # fmt: skip
            capture_output=True, text=True, timeout=PIP_TIMEOUT_S,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        pytest.fail(f"pip install mavsdk=={MAVSDK_VERSION} into {VENV} took over {PIP_TIMEOUT_S} s: is the "
                    "package index reachable?", pytrace=False)  # fmt: skip
    if pip.returncode != 0 or not _has_mavsdk():
        tail = (pip.stderr or pip.stdout).strip().splitlines()[-3:]
        pytest.fail(f"pip could not install mavsdk=={MAVSDK_VERSION} into {VENV} (is the package index "
                    f"reachable?): {' / '.join(tail)}", pytrace=False)  # fmt: skip
    return _venv_python()
