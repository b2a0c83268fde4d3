"""Missions flown by ArduPilot's own ArduCopter firmware (SITL, JSON physics on our MuJoCo drone).

Each test starts the firmware, warms its EKF up on the pad (~41 s of sim time, ~6 s of wall time) and
flies; every test ends with the copter landed and disarmed and the firmware gone (process and scratch
folder). Stopping our process would stop the lockstep physics too, so "our process stopped" is the
mission loop stalling while the physics runs on: its heartbeats stop exactly as they would.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
import yaml

from dronevla_cli.backends.ardupilot import build_ardupilot_backend
from dronevla_cli.mission.launch import launch
from dronevla_cli.record.reader import read_log
from dronevla_cli.resources import MISSIONS_DIR
from dronevla_cli.vehicle.base import VehicleError

pytestmark = [pytest.mark.timeout(120), pytest.mark.ardupilot]


def _sitl_children() -> list[int]:
    """arducopter processes started by this test process (none may outlive a run)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            comm = (entry / "comm").read_text().strip()
        except OSError:
            continue
        if comm == "arducopter" and int(fields[1]) == os.getpid() and fields[0] != "Z":
            pids.append(int(entry.name))
    return pids


def _scratch_dirs() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("dronevla-sitl*")}


def _mission(tmp_path: Path, phases=("preflight", "takeoff", "survey", "land"), **changes) -> Path:

    data = yaml.safe_load((MISSIONS_DIR / "survey.yaml").read_text())
    data.update(phases=list(phases), survey_views=1)
    for key, value in changes.items():
        data.setdefault(key, {}).update(value) if isinstance(value, dict) else data.update({key: value})
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _states(log) -> list[str]:
    return [m["to"] for _, m in log.json("/mission/state")]


def test_whole_fetch_mission_on_the_real_firmware(tmp_path, quick_mission, sitl_binary):
    scratch_before = _scratch_dirs()
    # The perfect world's perception (`--realism ideal`): under `paper` this seed's first grasp misses
    # (ArduCopter lunges 25 cm on the verify lift and pushes the cup toward the soda can), and the regrasp
    # in that clutter touches the can now and then (open: the closing note of stop 27).
    r = launch("bring me the red cup", seed=0, backend="ardupilot", mission_path=quick_mission,
               log_dir=tmp_path, policy="geometric", ardupilot_sitl=str(sitl_binary),
               realism="ideal")  # fmt: skip
    assert r.outcome == "delivered" and r.success, r.reason
    assert not r.invariant_violations
    assert r.metrics["min_human_clearance_m"] >= 1.0
    assert r.metrics["collisions"] == 0
    log = read_log(r.log)
    final = log.json("/vehicle/telemetry")[-1][1]
    assert final["landed"] and not final["armed"]
    modes = {m["mode"] for _, m in log.json("/vehicle/telemetry")}
    assert {"GUIDED", "LAND"} <= modes  # ArduCopter's own modes, named from its HEARTBEAT
    texts = [m["text"] for _, m in log.json("/mission/event") if m["kind"] == "statustext"]
    assert any("EKF3" in t for t in texts) or any("Arm" in t or "arm" in t for t in texts)
    assert log.metadata["autopilot"] == "ardupilot" and log.metadata["ardupilot_warmup_sim_s"] > 20
    assert r.sim_time_s < 120  # the warm-up on the pad is not mission time
    assert not _sitl_children() and _scratch_dirs() <= scratch_before


def test_gcs_failsafe_mid_flight_the_mission_yields_and_ends_landed(tmp_path, sitl_binary):
    """FS_GCS_ENABLE 1 from the user's params (theirs, not the mission's land); the mission loop stalls 8 s
    in the survey (no heartbeats): ArduCopter's own GCS failsafe flies RTL and lands; the mission, back,
    sends nothing more and watches it land."""
    stalled = []

    def stall(runner):
        if runner.model.state == "survey_scan" and runner.ctx.in_state_s > 2.0 and not stalled:
            clock = runner.backend.clock
            stalled.append(clock.now())
            clock.sleep_until(clock.now() + 8.0)  # physics and firmware run on, our loop does not

    r = launch("survey the table", seed=1, backend="ardupilot", mission_path=_mission(tmp_path),
               log_dir=tmp_path, hooks=[stall], ardupilot_sitl=str(sitl_binary),
               sitl_params={"FS_GCS_ENABLE": 1})  # fmt: skip
    assert stalled
    assert r.outcome == "autopilot_took_over" and not r.success
    assert r.reason == "the autopilot took over (RTL)"
    log = read_log(r.log)
    assert _states(log)[-2:] == ["yielded", "aborted"]
    t_yield = next(t for t, m in log.json("/mission/state") if m["to"] == "yielded")
    assert not [t for t, _ in log.json("/vehicle/setpoint") if t > t_yield]  # never fought it
    final = log.json("/vehicle/telemetry")[-1][1]
    assert final["landed"] and not final["armed"]
    texts = " ".join(m["text"] for _, m in log.json("/mission/event") if m["kind"] == "statustext")
    assert "GCS Failsafe" in texts or "Failsafe" in texts
    assert not _sitl_children()


def _stall_in_the_survey(stalled: list, dt_s: float = 8.0):
    def stall(runner):
        if runner.model.state == "survey_scan" and runner.ctx.in_state_s > 2.0 and not stalled:
            clock = runner.backend.clock
            stalled.append(clock.now())
            clock.sleep_until(clock.now() + dt_s)  # physics and firmware run on, our loop does not

    return stall


def test_link_loss_with_the_default_mission_lands_by_the_firmwares_own_failsafe(tmp_path, sitl_binary):
    """No FS_GCS_ENABLE of ours in the params: the mission's default failsafe (land) set it to 5 before
    arming, so when our heartbeats stop mid-flight ArduCopter itself LANDs in place and disarms."""
    stalled: list[float] = []
    r = launch("survey the table", seed=1, backend="ardupilot", mission_path=_mission(tmp_path),
               log_dir=tmp_path, hooks=[_stall_in_the_survey(stalled)],
               ardupilot_sitl=str(sitl_binary))  # fmt: skip
    assert stalled
    assert r.outcome == "autopilot_took_over" and r.reason == "the autopilot took over (LAND)", r.reason
    log = read_log(r.log)
    assert _states(log)[-2:] == ["yielded", "aborted"]
    modes_after = [m["mode"] for t, m in log.json("/vehicle/telemetry") if t > stalled[0]]
    assert "LAND" in modes_after and "RTL" not in modes_after
    final = log.json("/vehicle/telemetry")[-1][1]
    assert final["landed"] and not final["armed"] and final["mode"] == "LAND"
    params = [m for _, m in log.json("/mission/event") if m["kind"] == "autopilot_params"]
    assert params and params[0]["FS_GCS_ENABLE"] == 5 and params[0]["FS_GCS_TIMEOUT"] == 5.0
    assert params[0]["confirmed"]
    assert "mission's failsafe: land" in params[0]["source"]
    assert not _sitl_children()


def test_a_firmware_that_never_confirms_the_failsafe_is_refused_exit_3(tmp_path, sitl_binary, monkeypatch):
    """Its PARAM_VALUE echoes lost: `dronevla run` refuses before arming, one line, exit 3, nothing flew."""
    import json

    from typer.testing import CliRunner

    from dronevla_cli.cli import app
    from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

    handle = MavlinkVehicle._handle

    def no_param_echo(self, msg) -> None:
        if msg.get_type() != "PARAM_VALUE":
            handle(self, msg)

    monkeypatch.setattr(MavlinkVehicle, "_handle", no_param_echo)
    before = _scratch_dirs()
    r = CliRunner().invoke(app, ["run", "survey the table", "--backend", "ardupilot", "--json",
                                 "--mission", str(_mission(tmp_path)), "--ardupilot-sitl", str(sitl_binary),
                                 "--log-dir", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 3, r.output
    out = json.loads(r.stdout.splitlines()[-1])
    assert out["outcome"] == "refused" and out["exit_code"] == 3
    assert out["reason"].startswith("the autopilot did not confirm FS_GCS_ENABLE 5: no PARAM_VALUE came back")
    assert "not arming" in out["reason"]
    assert not list(tmp_path.glob("*.mcap"))  # no mission was flown, none logged
    assert not _sitl_children() and _scratch_dirs() <= before


@pytest.mark.parametrize("value", [0, 2])
def test_a_users_fs_gcs_enable_that_is_no_failsafe_is_refused_before_starting(tmp_path, sitl_binary, value):
    from dronevla_cli.mission.launch import LaunchError

    before = _scratch_dirs()
    said = rf"FS_GCS_ENABLE {value} in the firmware params is no GCS failsafe"
    with pytest.raises(LaunchError, match=said) as info:
        launch("survey the table", seed=1, backend="ardupilot", mission_path=_mission(tmp_path),
               log_dir=tmp_path, ardupilot_sitl=str(sitl_binary),
               sitl_params={"FS_GCS_ENABLE": value})  # fmt: skip
    assert info.value.exit_code == 2
    assert _scratch_dirs() <= before  # never started


def test_a_landing_slower_than_the_land_timeout_is_waited_for(tmp_path, sitl_binary):
    """Land timeout 2 s, far shorter than ArduCopter's LAND from 1.5 m: the old mission gave up at 2 s
    with the copter armed in the air; now the bound follows the height and the run ends disarmed."""
    mission = _mission(tmp_path, phases=("preflight", "takeoff", "land"), timeouts_s={"land": 2})
    r = launch("survey the table", seed=1, backend="ardupilot", mission_path=mission, log_dir=tmp_path,
               ardupilot_sitl=str(sitl_binary))  # fmt: skip
    log = read_log(r.log)
    final = log.json("/vehicle/telemetry")[-1][1]
    assert final["landed"] and not final["armed"]
    assert r.outcome == "aborted" and not r.invariant_violations, r.reason  # a hop: nothing was surveyed
    t_land = next(t for t, m in log.json("/mission/state") if m["to"] == "land")
    t_done = next(t for t, m in log.json("/mission/state") if m["to"] == "aborted")
    assert t_done - t_land > 2.0 + 1.0  # it did outlast the configured 2 s
    assert not any(m["kind"] == "timeout" for _, m in log.json("/mission/event"))


def test_a_start_outside_the_geofence_is_refused_before_arming(airframe, sitl_binary):
    """A configured world transform that puts the copter 8 m outside the room: arm() refuses, nothing
    is sent to the firmware, and it stays disarmed."""
    platform, world, mission = airframe
    with build_ardupilot_backend(platform, world, mission, seed=0, sitl_path=str(sitl_binary),
                                 local_origin_world=(8.0, 0.0, 0.0)) as backend:  # fmt: skip
        vehicle = backend.vehicle
        assert vehicle.state.sensors_health & (1 << 28)  # the firmware itself would arm now
        with pytest.raises(VehicleError, match="outside the geofence"):
            vehicle.arm()
        backend.clock.sleep_until(backend.clock.now() + 1.0)
        assert not vehicle.telemetry().armed and vehicle.telemetry().mode != "GUIDED"
    assert not _sitl_children()


def test_no_gripper_on_the_firmware_refuses_the_mission_before_arming(tmp_path, quick_mission, sitl_binary):
    """GRIP_ENABLE 0 (the stock value): MAV_CMD_DO_GRIPPER fails; the mission must not fly into a grasp."""
    r = launch("bring me the red cup", seed=0, backend="ardupilot", mission_path=quick_mission,
               log_dir=tmp_path, policy="geometric", ardupilot_sitl=str(sitl_binary),
               sitl_params={"GRIP_ENABLE": 0})  # fmt: skip
    assert r.outcome == "aborted" and r.final_state == "aborted"
    assert r.reason.startswith("gripper pre-flight check failed: ")
    log = read_log(r.log)
    assert not any(m["armed"] for _, m in log.json("/vehicle/telemetry"))
    assert _states(log) == ["preflight", "aborted"]


def _start_cli(tmp_path: Path, sitl_binary, seed: int = 0):
    import subprocess
    import sys

    from dronevla_cli.config import PROJECT_ROOT

    cmd = [sys.executable, "-m", "dronevla_cli", "run", "bring me the red cup", "--backend", "ardupilot",
           "--seed", str(seed), "--json", "--policy", "geometric", "--ardupilot-sitl", str(sitl_binary),
           "--log-dir", str(tmp_path)]  # fmt: skip
    return subprocess.Popen(cmd, cwd=PROJECT_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_line(proc, text: str, limit_s: float = 60.0) -> str:
    import time

    t_end = time.monotonic() + limit_s
    seen = ""
    while time.monotonic() < t_end:
        line = proc.stderr.readline()
        seen += line
        if text in line:
            return seen
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"never printed {text!r}: {seen[-500:]}")


@pytest.mark.parametrize("when", ["warm-up", "flight"])
def test_ctrl_c_stops_everything_it_started(tmp_path, sitl_binary, when):
    """Ctrl-C on the pad: the run ends at once, nothing flew. Twice in the air: it lands where it is and
    the run ends landed and disarmed. Either way the firmware and its scratch folder are gone."""
    import json
    import signal
    import time

    before = _scratch_dirs()
    proc = _start_cli(tmp_path, sitl_binary)
    try:
        _wait_for_line(proc, "EKF warm-up" if when == "warm-up" else "the mission clock starts now")
        new = _scratch_dirs() - before
        assert new  # the firmware's scratch folder exists while it runs
        if when == "flight":
            time.sleep(3.0)  # taking off
            proc.send_signal(signal.SIGINT)
            time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    data = json.loads(out)
    if when == "warm-up":
        assert proc.returncode == 1 and data["outcome"] == "refused" and "nothing flew" in data["reason"]
    else:
        assert proc.returncode == 1 and data["outcome"] == "aborted", err[-800:]
        assert not data["invariant_violations"]  # landed and disarmed
    assert not (_scratch_dirs() & new)
    alive = [p for p in Path("/proc").glob("[0-9]*") if (p / "comm").exists() and _comm(p) == "arducopter"
             and any(str(_cwd(p)).endswith(d) for d in new)]  # fmt: skip
    assert not alive


def _comm(p: Path) -> str:
    try:
        return (p / "comm").read_text().strip()
    except OSError:
        return ""


def _cwd(p: Path) -> str:
    try:
        return os.readlink(p / "cwd")
    except OSError:
        return ""
