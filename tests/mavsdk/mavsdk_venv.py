"""MAVSDK-Python 3.17.4 in a venv of its own (`.venv-mavsdk/` at the repo root, made once).

MAVSDK needs protobuf >= 6.32 while the project's venv holds mediapipe's protobuf < 5; MAVSDK is a client
in a process of its own anyway (MAVLink over UDP to `sim serve`), so it gets its own interpreter.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from dronevla_cli.config import PROJECT_ROOT

MAVSDK_VERSION = "3.17.4"
VENV = PROJECT_ROOT / ".venv-mavsdk"
PIP_TIMEOUT_S = 300


class MavsdkVenvError(RuntimeError):
    """The MAVSDK venv could not be made; the message says why in one line."""


def _python(venv: Path) -> Path:
    return venv / "bin" / "python"


def _has_mavsdk(venv: Path) -> bool:
    if not _python(venv).exists():
        return False
    check = f"import importlib.metadata as m; assert m.version('mavsdk') == '{MAVSDK_VERSION}'"
    return subprocess.run([_python(venv), "-c", check], capture_output=True, timeout=60).returncode == 0


def make_mavsdk_venv(venv: Path, env: dict | None = None, pip_timeout_s: float = PIP_TIMEOUT_S) -> Path:
    """`venv`'s python with mavsdk==3.17.4 (python -m venv, pip install) unless it has it already."""
    if _has_mavsdk(venv):
        return _python(venv)
    subprocess.run([sys.executable, "-m", "venv", "--clear", venv], check=True, timeout=120)
    try:
        pip = subprocess.run(
            [_python(venv), "-m", "pip", "install", "-q", "--disable-pip-version-check",
             f"mavsdk=={MAVSDK_VERSION}"],  # fmt: skip
            capture_output=True, text=True, timeout=pip_timeout_s, env=env,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        why = f"pip install mavsdk=={MAVSDK_VERSION} into {venv} took over {pip_timeout_s} s"
        raise MavsdkVenvError(f"{why}: is the package index reachable?") from None
    if pip.returncode != 0 or not _has_mavsdk(venv):
        lines = [ln for ln in (pip.stderr or pip.stdout).splitlines() if ln.startswith("ERROR")]
        raise MavsdkVenvError(f"pip could not install mavsdk=={MAVSDK_VERSION} into {venv} (is the package "
                              f"index reachable?): {' / '.join(lines[-2:])}")  # fmt: skip
    return _python(venv)
