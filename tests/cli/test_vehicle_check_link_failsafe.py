"""The autopilot's own link-loss failsafe from the command line, against `dronevla sim serve
--link-failsafe-off` (a stock vehicle: FS_GCS_ENABLE / NAV_DLL_ACT 0) in its own process on 127.0.0.1:
`dronevla vehicle check` fails it and writes nothing; `dronevla run --backend mavlink` sets it from the
mission, logs it and flies; a vehicle that never answers is refused with one line and exit 3."""

from __future__ import annotations

import importlib.util
import json
import socket
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import PROJECT_ROOT
from dronevla_cli.record.reader import read_log

pytestmark = pytest.mark.timeout(120)
runner = CliRunner()
SEED = 3
SURVEY = "what is on the table"
needs_mediapipe = pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None, reason="needs mediapipe")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def stock(request):
    """`dronevla sim serve --autopilot <param> --link-failsafe-off` in real time; yields its port."""
    port = _free_udp_port()
    cmd = [sys.executable, "-m", "dronevla_cli", "sim", "serve", "--autopilot", request.param, "--seed",
           str(SEED), "--mavlink", f"udpout:127.0.0.1:{port}", "--ekf-ready-s", "0", "--duration", "90",
           "--link-failsafe-off"]  # fmt: skip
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


def _check(port: int) -> tuple[int, dict]:
    r = runner.invoke(app, ["vehicle", "check", "--connect", f"udpin:127.0.0.1:{port}", "--listen", "1",
                            "--json"])  # fmt: skip
    report = json.loads(r.stdout.strip().splitlines()[-1])
    return r.exit_code, next(i for i in report["items"] if i["name"] == "link-loss failsafe")


@pytest.mark.parametrize(
    ("stock", "value"),
    [("ardupilot", "FS_GCS_ENABLE 0 (disabled)"), ("px4", "NAV_DLL_ACT 0 (disabled)")],
    indirect=["stock"],
)
def test_vehicle_check_fails_a_stock_failsafe_and_never_sets_it(stock, value):
    for _ in range(2):  # the second check sees it still off: vehicle check only reads
        code, item = _check(stock)
        assert code == 3
        assert (item["value"], item["ok"]) == (value, False)
        assert "`dronevla run` sets it from the mission's failsafe" in item["why"]


def _run(port: int, survey_log, fast_survey, log_dir):
    return runner.invoke(app, ["run", SURVEY, "--backend", "mavlink", "--connect", f"udpin:127.0.0.1:{port}",
                               "--camera", f"log:{survey_log}", "--pose", "mediapipe", "--mission",
                               str(fast_survey), "--seed", str(SEED), "--json", "--no-live", "--log-dir",
                               str(log_dir)])  # fmt: skip


@needs_mediapipe
@pytest.mark.parametrize("stock", ["ardupilot"], indirect=True)
def test_run_refuses_a_vehicle_that_never_answers_its_parameters(stock, survey_log, fast_survey, tmp_path,
                                                                 monkeypatch):  # fmt: skip
    from dronevla_cli.vehicle.mavlink_vehicle import MavlinkVehicle

    handle = MavlinkVehicle._handle

    def no_param_answers(self, msg) -> None:
        if msg.get_type() != "PARAM_VALUE":
            handle(self, msg)

    monkeypatch.setattr(MavlinkVehicle, "_handle", no_param_answers)
    r = _run(stock, survey_log, fast_survey, tmp_path)
    assert r.exit_code == 3, r.output
    assert "link-loss failsafe not answered" in r.output and "not arming" in r.output
    assert "Traceback" not in r.output
    assert not list(tmp_path.glob("*.mcap"))  # refused before the log opens


@needs_mediapipe
@pytest.mark.parametrize("stock", ["px4"], indirect=True)
def test_run_sets_a_stock_px4s_failsafe_logs_it_and_flies(stock, survey_log, fast_survey, tmp_path):
    r = _run(stock, survey_log, fast_survey, tmp_path)
    assert r.exit_code == 0, r.output
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["outcome"] == "surveyed"
    log = read_log(result["log"])
    item = next(i for i in log.metadata["preflight"]["items"] if i["name"] == "link-loss failsafe")
    said = "set and confirmed: NAV_DLL_ACT 3 (Land mode), COM_DL_LOSS_T 5 s, from the mission's failsafe: "
    said += "land"
    assert item["ok"] and item["value"] == said
    assert "link-loss failsafe " + said in r.output  # said as it happens, not only in the log
    events = [m for _, m in log.json("/mission/event") if m["kind"] == "autopilot_params"]
    assert len(events) == 1
    assert {k: events[0][k] for k in ("NAV_DLL_ACT", "COM_DL_LOSS_T", "set", "confirmed")} == {
        "NAV_DLL_ACT": 3, "COM_DL_LOSS_T": 5.0, "set": True, "confirmed": True}  # fmt: skip
    code, item = _check(stock)  # the vehicle keeps it: vehicle check now passes it, naming the action
    assert item["ok"] and item["value"] == "NAV_DLL_ACT 3 (Land mode) after COM_DL_LOSS_T 5 s"
