"""The landing's time limit follows the height (finding (1) of issue 16: a 20 s land timeout ended runs
with ArduCopter armed in the air), and a landing that never comes is given up on loudly (exit 3)."""

from __future__ import annotations

import pytest
import yaml

from dronevla_cli.mission.guards import LAND_DESCENT_M_S, LAND_SETTLE_S, landing_bound_s
from dronevla_cli.mission.launch import launch
from dronevla_cli.record.reader import read_log
from dronevla_cli.resources import MISSIONS_DIR

pytestmark = pytest.mark.timeout(120)


def test_the_bound_grows_with_height_but_never_below_the_mission_timeout():
    assert landing_bound_s(20.0, 1.3) == 20.0  # the shipped missions: unchanged
    assert landing_bound_s(20.0, 15.0) == pytest.approx(15.0 / LAND_DESCENT_M_S + LAND_SETTLE_S)  # RTL height
    assert landing_bound_s(20.0, -0.1) == 20.0


def test_a_landing_that_never_comes_is_given_up_on_with_the_reason(tmp_path):
    data = yaml.safe_load((MISSIONS_DIR / "survey.yaml").read_text())
    data.update(phases=["preflight", "takeoff", "land"])  # straight up and down
    path = tmp_path / "hop.yaml"
    path.write_text(yaml.safe_dump(data))

    def refuse_to_land(runner):  # an autopilot that accepts LAND and keeps hovering
        runner.backend.vehicle.land = lambda: None

    r = launch("survey the table", seed=1, mission_path=path, log_dir=tmp_path, hooks=[refuse_to_land])
    assert r.outcome == "failed" and r.final_state == "aborted"  # the CLI's exit 3
    # 1.5 m up: 20 s (the mission's), then 10 s without coming down
    gave_up = "giving up: not landed and disarmed after 20 s and no longer descending (1.5 m"
    assert r.reason.startswith(gave_up)
    assert "armed" in r.reason
    events = [m for _, m in read_log(r.log).json("/mission/event")]
    assert any(e["kind"] == "timeout" and e["state"] == "land" for e in events)
