"""Real dry-run logs shared by the exporter tests (geometric policy, a single survey view: a few s each)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app


def _fly(quick_mission: Path, seed: int, log_dir: Path) -> Path:
    args = ["run", "bring me the red cup", "--seed", str(seed), "--json", "--policy", "geometric",
            "--mission", str(quick_mission), "--log-dir", str(log_dir)]  # fmt: skip
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    return Path(json.loads(r.stdout)["log"])


@pytest.fixture(scope="session")
def flight_log(tmp_path_factory, quick_mission) -> Path:
    """One mission (seed 0) and its MCAP log."""
    return _fly(quick_mission, 0, tmp_path_factory.mktemp("flights"))


@pytest.fixture(scope="session")
def flight_logs(flight_log, quick_mission) -> list[Path]:
    """Three missions (seeds 0, 1, 2) and their logs, in one folder."""
    return [flight_log] + [_fly(quick_mission, seed, flight_log.parent) for seed in (1, 2)]
