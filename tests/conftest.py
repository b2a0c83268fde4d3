"""Shared fixtures."""

import json
from pathlib import Path

import pytest
import yaml

from dronevla_cli.config import load_mission, load_platform, load_world
from dronevla_cli.resources import MISSIONS_DIR
from tests.flights import fly_quick_survey


@pytest.fixture(scope="module")
def specs():
    """(platform, world, mission): the shipped default config, its world and the fetch mission."""
    platform, platform_file = load_platform(None)
    world = load_world(platform, platform_file, None)
    return platform, world, load_mission(MISSIONS_DIR / "fetch_and_handover.yaml")


@pytest.fixture(scope="session")
def quick_mission(tmp_path_factory) -> Path:
    """The default mission with a single survey view: the same logic, about 15 s less to simulate."""
    data = yaml.safe_load((MISSIONS_DIR / "fetch_and_handover.yaml").read_text())
    data["survey_views"] = 1
    path = tmp_path_factory.mktemp("missions") / "quick.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="session")
def quick_survey(tmp_path_factory) -> Path:
    """The survey mission with a single view (not three): quick_survey_flight below flies it (for
    tests/cameras/test_log_camera.py and tests/mission/test_mission_sim.py); neither needs three views."""
    data = yaml.safe_load((MISSIONS_DIR / "survey.yaml").read_text())
    data["survey_views"] = 1
    path = tmp_path_factory.mktemp("missions") / "quick_survey.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="session")
def quick_survey_flight(tmp_path_factory, quick_survey):
    """fly_quick_survey once per session: tests/cameras/test_log_camera.py plays its frames back and
    tests/mission/test_mission_sim.py's determinism test flies it once more and compares the two."""
    return fly_quick_survey(quick_survey, tmp_path_factory.mktemp("quick_survey_logs"))


@pytest.fixture(scope="session")
def renderer() -> None:
    """MuJoCo's offscreen renderer works here (MUJOCO_GL=egl, Mesa), else the test is skipped with why."""
    from dronevla_cli.sim.gl import RenderBackendError, check_renderer

    try:
        check_renderer()
    except RenderBackendError as exc:
        pytest.skip(str(exc))


# Two MAVLink flight tests (tests/mission/test_mission_mavlink.py and
# tests/cli/test_vehicle_check_link_failsafe.py)
# fly this survey over `sim serve` with the camera replayed from its dry-run. Session-scoped: the two
# files read the same dry-run log, so it is flown once per run, not once per file.
MAVLINK_SURVEY = "what is on the table"
MAVLINK_SURVEY_SEED = 3


@pytest.fixture(scope="session")
def fast_survey(tmp_path_factory):
    """One survey view, flown fast and low: about 14 s from take-off to landed."""
    data = yaml.safe_load((MISSIONS_DIR / "survey.yaml").read_text())
    data.update(
        survey_views=1,
        altitudes={"takeoff_m": 1.0, "survey_m": 1.5, "transit_m": 1.0},
        speeds={"cruise_m_s": 1.2, "climb_m_s": 1.0, "survey_yaw_rate_rad_s": 1.5},
    )
    path = tmp_path_factory.mktemp("missions") / "fast_survey.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="session")
def survey_log(fast_survey, tmp_path_factory):
    """The same survey dry-run through the PX4 bridge (lockstep, ~4 s): its frames carry segmentation, and
    its timing matches the real-time flight, so the log camera shows the table when the mission scans."""
    from dronevla_cli.mission.launch import launch

    r = launch(MAVLINK_SURVEY, seed=MAVLINK_SURVEY_SEED, backend="sitl", autopilot="px4",
               mission_path=fast_survey, log_dir=tmp_path_factory.mktemp("dryrun"))  # fmt: skip
    assert r.outcome == "surveyed"
    return r.log


# `dronevla run "bring me the red cup" --seed N --json --policy geometric --mission <quick_mission>`, each
# seed flown at most once per session, all logs in one folder. tests/record/* reads seeds 0, 1 and 3 (seed 0
# alone, and the three as LeRobot episodes). Seed 3 is also the flight tests/vla/test_flight_data.py flies
# with the same command; its `mission_log` fixture can return `str(red_cup_flight(3))` and fly one fewer.
@pytest.fixture(scope="session")
def red_cup_flight(tmp_path_factory, quick_mission):
    """fly(seed) -> the MCAP log of that seed's geometric-policy, one-view dry-run (flown on first ask)."""
    from typer.testing import CliRunner

    from dronevla_cli.cli import app

    folder = tmp_path_factory.mktemp("flights")
    logs: dict[int, Path] = {}

    def fly(seed: int) -> Path:
        if seed not in logs:
            args = ["run", "bring me the red cup", "--seed", str(seed), "--json", "--policy", "geometric",
                    "--mission", str(quick_mission), "--log-dir", str(folder)]  # fmt: skip
            r = CliRunner().invoke(app, args)
            assert r.exit_code == 0, r.output
            logs[seed] = Path(json.loads(r.stdout)["log"])
        return logs[seed]

    return fly
