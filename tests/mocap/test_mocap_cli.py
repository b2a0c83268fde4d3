"""`dronevla mocap forward` refuses bad input with one message and exit code 2."""

from __future__ import annotations

from typer.testing import CliRunner

from dronevla_cli.cli import app


def _run(*args):
    return CliRunner().invoke(app, ["mocap", "forward", "--host", "127.0.0.1", "--body", "drone", *args])


def test_unknown_system_and_bad_transform_are_usage_errors():
    r = _run("--system", "kinect", "--connect", "udpout:127.0.0.1:14550")
    assert r.exit_code == 2 and "unknown mocap system 'kinect'" in r.output and "Traceback" not in r.output
    r = _run("--system", "vicon", "--connect", "udpout:127.0.0.1:14550", "--room-offset", "1,2")
    assert r.exit_code == 2 and "--room-offset wants X,Y,Z" in r.output
    r = _run("--system", "vicon", "--connect", "udpout:127.0.0.1:14550", "--rate-hz", "0.5")
    assert r.exit_code == 2 and "--rate-hz must be in 1..500" in r.output
    r = _run("--system", "vicon", "--connect", "bogus:thing")
    assert r.exit_code == 2 and "--connect" in r.output
