"""A whole mission with `--backend sitl`: the sim world behind the MAVLink bridge on 127.0.0.1, flown
through MavlinkVehicle (about 15 s of CPU). That sitl delivers with the same outcome as the sim backend,
seed for seed, is checked by benchmarks/bench_sitl.py."""

from __future__ import annotations

import pytest
import yaml

from dronevla_cli.mission.launch import launch
from dronevla_cli.record.reader import read_log

pytestmark = [pytest.mark.timeout(240), pytest.mark.sitl]


@pytest.fixture(scope="module")
def short_return_mission(quick_mission, tmp_path_factory):
    """The quick mission with a 12 s return leg: after the autopilot's own return the mission waits out
    its return timeout, and 45 s of that would be most of this test's time."""
    data = yaml.safe_load(quick_mission.read_text())
    data["timeouts_s"]["return"] = 12
    data["safety"]["failsafe"] = "return"  # the shipped missions land; PX4's RTL is tested here
    path = tmp_path_factory.mktemp("missions") / "short_return.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _events(log_path: str) -> list[dict]:
    return [m for _, m in read_log(log_path).json("/mission/event")]


def test_sitl_px4_link_drop_mid_mission_holds_then_fails_safe(tmp_path, short_return_mission):
    r = launch(
        "bring me the red cup",
        seed=3,
        backend="sitl",
        autopilot="px4",
        mission_path=short_return_mission,
        log_dir=tmp_path,
        faults=["link_loss_long"],
    )
    # PX4's own link-loss RTL is there when the link comes back: the mission yields to it, never fights it.
    assert r.outcome == "autopilot_took_over" and r.final_state == "aborted"
    assert r.reason == "link lost; the autopilot took over (RTL)"
    assert not r.invariant_violations  # ended on the ground, disarmed, clear of the person
    events = _events(r.log)
    kinds = [e["kind"] for e in events]
    fault = kinds.index("fault")
    hold, failsafe = kinds.index("hold"), kinds.index("failsafe")
    assert fault < hold < failsafe < kinds.index("autopilot_took_over")
    log = read_log(r.log)
    states = [m["to"] for _, m in log.json("/mission/state")]
    assert states[-2:] == ["yielded", "aborted"]
    yielded_t = next(t for t, m in log.json("/mission/state") if m["to"] == "yielded")
    assert not [t for t, _ in log.json("/vehicle/setpoint") if t > yielded_t]  # no targets once yielded
    telemetry = [msg for _, msg in read_log(r.log).json("/vehicle/telemetry")]
    # PX4's own data-link-loss failsafe (NAV_DLL_ACT: RTL) took over while the link was down; the mode
    # arrives once it is back. The mission never asked for RTL itself.
    assert "RTL" in {msg["mode"] for msg in telemetry}
    assert not any(e["kind"] == "vehicle_error" and e["where"] == "return_home()" for e in events)
    assert telemetry[-1]["landed"] and not telemetry[-1]["armed"]
    assert max(msg["link_age_s"] for msg in telemetry) > 8.0
