"""A stock MAVSDK client (MAVSDK-Python 3.17.4 and its mavsdk_server) flies `dronevla sim serve` as it
would fly PX4 or ArduPilot: take-off and land, an offboard square, goto_location. Each script prints one
JSON line; `sim serve` runs from the project's venv on a port of its own and is always killed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from dronevla_cli.config import PROJECT_ROOT
from tests.mavsdk.mavsdk_venv import MavsdkVenvError, make_mavsdk_venv

CLIENTS = PROJECT_ROOT / "tests" / "mavsdk_clients"
CASES = [
    (autopilot, script)
    for autopilot in ("px4", "ardupilot")
    for script in ("takeoff_land", "offboard_square", "goto")
]
CLIENT_TIMEOUT_S = 40.0
pytestmark = [pytest.mark.mavsdk, pytest.mark.timeout(120)]


def _serve(autopilot: str, port: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "dronevla_cli", "sim", "serve", "--autopilot", autopilot, "--seed", "3",
           "--mavlink", f"udpout:127.0.0.1:{port}", "--duration", "120"]  # fmt: skip
    return subprocess.Popen(
        cmd, cwd=PROJECT_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip


def _stop(proc: subprocess.Popen) -> str:
    """Stop `sim serve` (its own process group) and return what it printed."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)
    return proc.stderr.read() if proc.stderr else ""


def fly(mavsdk_python, autopilot: str, script: str, index: int) -> tuple[dict, str]:
    """Run one client script against a fresh `sim serve`; its JSON result and the server's event log."""
    port, grpc_port = 14700 + index, 50700 + index
    server = _serve(autopilot, port)
    try:
        run = subprocess.run(
            [mavsdk_python, "-W", "ignore", str(CLIENTS / f"{script}.py"), "--autopilot", autopilot,
             "--port", str(port), "--grpc-port", str(grpc_port), "--timeout-s", str(CLIENT_TIMEOUT_S)],
            capture_output=True, text=True, timeout=CLIENT_TIMEOUT_S + 15,
        )  # fmt: skip
    finally:
        log = _stop(server)
    lines = [line for line in run.stdout.splitlines() if line.startswith("{")]
    assert lines, f"{script} printed no result: {run.stderr[-2000:]}"
    return json.loads(lines[-1]), log


@pytest.mark.parametrize(("autopilot", "script"), CASES, ids=[f"{a}-{s}" for a, s in CASES])
def test_mavsdk_flies_sim_serve(mavsdk_python, autopilot, script):
    result, log = fly(mavsdk_python, autopilot, script, CASES.index((autopilot, script)))
    assert result["done"], f"{result.get('error')}\n--- sim serve ---\n{log[-3000:]}"
    assert result["landed_disarmed"]
    assert "Traceback" not in log
    if script == "takeoff_land":
        # action.set_takeoff_altitude(1.5): MIS_TAKEOFF_ALT on PX4 (PARAM_SET), param7 on ArduPilot
        assert 1.3 < result["max_rel_alt_m"] < 1.7
        # BATTERY_STATUS read by MAVSDK: a full 4S pack (remaining in its own field, not time_remaining)
        assert 95.0 <= result["battery_pct"] <= 100.0 and 16.5 < result["battery_v"] <= 16.8
    elif script == "offboard_square":
        assert max(result["corner_miss_m"]) < 0.05
        assert ("mode LOITER -> OFFBOARD" if autopilot == "px4" else "mode STABILIZE -> GUIDED") in log
    else:
        assert result["goal_miss_m"] < 0.05
    if autopilot == "px4":  # PX4 leaves LAND on disarming, so the next arm would work
        assert log.rstrip().splitlines()[-1].endswith("mode LAND -> LOITER")


def test_an_unreachable_package_index_is_one_clear_error(tmp_path):
    env = dict(os.environ, PIP_CONFIG_FILE=os.devnull, PIP_INDEX_URL="http://127.0.0.1:9/simple",
               PIP_RETRIES="0", PIP_TIMEOUT="2", PIP_NO_CACHE_DIR="1")  # fmt: skip
    with pytest.raises(MavsdkVenvError, match="is the package index reachable") as info:
        make_mavsdk_venv(tmp_path / "venv", env=env, pip_timeout_s=60)
    assert "mavsdk==3.17.4" in str(info.value) and "\n" not in str(info.value)
