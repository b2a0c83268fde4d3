"""`dronevla run --backend mavlink`: a survey flown in real time against `dronevla sim serve --autopilot px4`
(a separate process on a real UDP socket on 127.0.0.1), with a recorded dry-run as the camera; the
pre-flight refusal and the usage errors of the real backend."""

from __future__ import annotations

import importlib.util
import json
import socket
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import PROJECT_ROOT
from dronevla_cli.record.reader import read_log

pytestmark = pytest.mark.timeout(90)
runner = CliRunner()
SEED = 3
SURVEY = "what is on the table"
# The flights need a real pose estimator (the `perception` extra); the usage errors do not.
needs_mediapipe = pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None, reason="needs mediapipe")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def served_px4():
    """`dronevla sim serve --autopilot px4` (seed 3) sending to a free port in real time; yields the port."""
    port = _free_udp_port()
    cmd = [sys.executable, "-m", "dronevla_cli", "sim", "serve", "--autopilot", "px4", "--seed", str(SEED),
           "--mavlink", f"udpout:127.0.0.1:{port}", "--ekf-ready-s", "0", "--duration", "80"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=PROJECT_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        yield port
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def _run_mavlink(port: int, *args: str):
    return runner.invoke(app, ["run", SURVEY, "--backend", "mavlink", "--connect", f"udpin:127.0.0.1:{port}",
                               "--seed", str(SEED), "--json", "--no-live", *args])  # fmt: skip


@needs_mediapipe
def test_preflight_failure_refuses_the_mission_before_arming(served_px4, survey_log, fast_survey, tmp_path):
    # --require-signing with no key: the vehicle check's signing line fails, so nothing is armed.
    r = _run_mavlink(served_px4, "--camera", f"log:{survey_log}", "--pose", "mediapipe", "--mission",
                     str(fast_survey), "--log-dir", str(tmp_path), "--require-signing")  # fmt: skip
    assert r.exit_code == 3, r.output
    assert "pre-flight check" in r.output and "signing" in r.output and "not arming" in r.output
    assert not list(tmp_path.glob("*.mcap"))  # refused before the log opens


@needs_mediapipe
def test_survey_over_mavlink_in_real_time(served_px4, survey_log, fast_survey, tmp_path):
    r = _run_mavlink(served_px4, "--camera", f"log:{survey_log}", "--pose", "mediapipe", "--mission",
                     str(fast_survey), "--log-dir", str(tmp_path))  # fmt: skip
    assert r.exit_code == 0, r.output
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["outcome"] == "surveyed" and result["final_state"] == "done"
    assert result["seen"], "the oracle found objects in the log camera's frames"
    assert result["invariant_violations"] == []
    log = read_log(result["log"])
    assert log.metadata["backend"] == "mavlink" and log.metadata["preflight"]["passed"]
    states = [m["to"] for _, m in log.json("/mission/state")]
    assert log.json("/mission/state")[0][0] < 1.0  # mission time starts after the pre-flight checks
    assert states[:4] == ["preflight", "takeoff", "survey_scan", "return_transit"] and states[-1] == "done"
    tel = [m for _, m in log.json("/vehicle/telemetry")]
    assert any(m["armed"] for m in tel) and max(m["p_world"][2] for m in tel) > 0.8  # armed, took off
    assert tel[-1]["landed"] and not tel[-1]["armed"]
    assert len(log.messages["/camera/rgb"]) > 10
    calls = [c for _, m in log.json("/perception/detections") for c in m["calls"]]
    assert any(c["queries"] == [] and c["detections"] for c in calls)  # the survey's inventory
    worker = [m for _, m in log.json("/perception/detector")]  # the detector thread's reports
    assert any(m.get("n", 0) > 0 and m["latency_ms"] >= 0 for m in worker)
    assert "/truth/person" not in log.messages and "/truth/objects" not in log.messages  # no sim truth
    events = [m for _, m in log.json("/mission/event")]
    timing = [e for e in events if e["kind"] == "loop_timing"]
    assert len(timing) == 1 and timing[0]["control_hz"] == 50
    # Paced by the wall clock at 50 Hz: the median tick is 20 ms (a free-running loop would be far shorter).
    ticks = np.diff([t for t, _ in log.json("/vehicle/telemetry")])
    assert 0.019 < float(np.median(ticks)) < 0.023
    assert result["wall_time_s"] > 8.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--camera", "sim", "--pose", "mediapipe"], "sim camera does not exist"),
        (["--camera", "realsense", "--pose", "mediapipe"], "reads the simulator's segmentation"),
        (["--camera", "log:x.mcap"], "--pose mediapipe"),
    ],
)
def test_real_backend_usage_errors(args, message, tmp_path):
    r = _run_mavlink(_free_udp_port(), *args, "--log-dir", str(tmp_path))
    assert r.exit_code == 2, r.output
    assert message in r.output


def test_mavlink_needs_connect_and_connect_needs_mavlink():
    r = runner.invoke(app, ["run", SURVEY, "--backend", "mavlink", "--camera", "realsense"])
    assert r.exit_code == 2 and "needs --connect" in r.output
    r = runner.invoke(app, ["run", SURVEY, "--connect", "udpin:127.0.0.1:14550"])
    assert r.exit_code == 2 and "--connect is for --backend mavlink" in r.output
