"""`dronevla vehicle check` against a running `dronevla sim serve` (a real process on 127.0.0.1), and the
MAVLink commands' usage errors."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import PROJECT_ROOT

pytestmark = pytest.mark.timeout(90)
runner = CliRunner()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def served_ardupilot():
    """`dronevla sim serve --autopilot ardupilot` sending to a free port; yields that port. ArduPilot sends
    no telemetry unasked, so every rate the check measures is one it asked for."""
    port = _free_udp_port()
    cmd = [
        sys.executable,
        "-m",
        "dronevla_cli",
        "sim",
        "serve",
        "--autopilot",
        "ardupilot",
        "--seed",
        "2",
        "--mavlink",
        f"udpout:127.0.0.1:{port}",
        "--duration",
        "60",
    ]
    proc = subprocess.Popen(
        cmd, cwd=PROJECT_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        yield port
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_vehicle_check_against_sim_serve_passes(served_ardupilot):
    r = runner.invoke(
        app,
        [
            "vehicle",
            "check",
            "--connect",
            f"udpin:127.0.0.1:{served_ardupilot}",
            "--listen",
            "1.5",
            "--timeout",
            "20",
            "--json",
        ],
    )
    assert r.exit_code == 0, r.output
    report = json.loads(r.stdout)
    assert report["passed"]
    items = {i["name"]: i for i in report["items"]}
    assert items["autopilot"]["value"] == "ardupilot"
    assert items["firmware"]["value"].startswith("4.5.0")
    assert items["mode"]["value"] == "STABILIZE" and items["armed"]["value"] == "no"
    assert items["estimator"]["ok"] and items["battery"]["value"].startswith("100%")
    rates = report["rates_hz"]
    assert 0.5 <= rates["HEARTBEAT"] <= 2.0
    # Asked for 50 Hz (and 10, 2, 1); a real-time sim on a busy 2-core machine can fall behind.
    assert rates["LOCAL_POSITION_NED"] >= 10 and rates["ATTITUDE_QUATERNION"] >= 10
    assert rates["EXTENDED_SYS_STATE"] > 2 and rates["SYS_STATUS"] > 0.5
    assert items["signing"]["value"].startswith("off")


def test_vehicle_check_fails_a_check_with_exit_3_and_says_which(served_ardupilot):
    args = [
        "vehicle",
        "check",
        "--connect",
        f"udpin:127.0.0.1:{served_ardupilot}",
        "--listen",
        "1.0",
        "--timeout",
        "20",
        "--min-rate-hz",
        "500",
        "--require-signing",
    ]
    r = runner.invoke(app, [*args, "--json"])
    assert r.exit_code == 3
    failed = {i["name"]: i["why"] for i in json.loads(r.stdout)["items"] if i["ok"] is False}
    assert failed == {
        "rate LOCAL_POSITION_NED": "below 500 Hz",
        "rate ATTITUDE_QUATERNION": "below 500 Hz",
        "signing": "--require-signing and no key",
    }
    r = runner.invoke(app, args, terminal_width=200)
    assert r.exit_code == 3 and "FAIL below 500 Hz" in r.stdout and "some checks failed" in r.stdout


def test_vehicle_check_without_a_vehicle_fails_within_its_timeout():
    t0 = time.monotonic()
    r = runner.invoke(
        app, ["vehicle", "check", "--connect", f"udpin:127.0.0.1:{_free_udp_port()}", "--timeout", "0.5"]
    )
    assert r.exit_code == 3 and "no HEARTBEAT" in r.stdout
    assert time.monotonic() - t0 < 5.0


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["vehicle", "check", "--connect", "bluetooth:1:2"], "unknown scheme"),
        (["vehicle", "check", "--connect", "udpin:127.0.0.1"], "HOST:PORT"),
        (["sim", "serve", "--autopilot", "inav"], "px4 or ardupilot"),
        (["sim", "serve", "--mavlink", "udpout:nowhere"], "HOST:PORT"),
        (["run", "bring me the red cup", "--backend", "sitl"], "--autopilot px4 or ardupilot"),
        (
            ["run", "bring me the red cup", "--backend", "sitl", "--autopilot", "px4", "--mavlink-out", "x"],
            "scheme",
        ),
        (["vehicle", "gripper", "close"], "exactly one of --connect"),
    ],
)
def test_usage_errors_are_one_clear_line_and_exit_2(args, says):
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert says in r.output and "Traceback" not in r.output


def test_dynamixel_gripper_without_hardware_is_a_clear_error():
    r = runner.invoke(app, ["vehicle", "gripper", "close", "--dynamixel", "/dev/ttyDRONEVLA-none"])
    assert r.exit_code == 3
    assert "no hardware" in r.output and "/dev/ttyDRONEVLA-none" in r.output
