"""ArduPilot's own SITL firmware as a child process: found, configured, started and always stopped.

    with ArdupilotSitl(find_sitl_binary(None), params={"FS_GCS_ENABLE": 1}) as sitl:
        sitl.mavlink_url        # "tcp:127.0.0.1:5770" (instance 1): where MavlinkVehicle connects
        sitl.json_port          # 9012: where our physics must listen for its servo packets

Each run gets a scratch folder (the firmware writes eeprom.bin, logs/ and terrain/ into its working
folder) and its own instance number `-I N` (every port moves by 10 N), chosen among those whose ports are
free, so runs side by side do not meet. The process runs in a session of its own; `close()` kills that
whole process group and deletes the scratch folder, and is called on every way out (context manager,
atexit, and the caller's finally on Ctrl-C).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import tempfile
from pathlib import Path

from dronevla_cli.config import PROJECT_ROOT

SITL_ENV = "DRONEVLA_ARDUPILOT_SITL"
# Tests and CI keep the firmware beside the repository (../shared/sitl/arducopter); the working folder's
# parent too, for an install that is not the checkout itself.
DEFAULT_SITL = PROJECT_ROOT.parent / "shared" / "sitl" / "arducopter"
_BESIDE_CWD = ("..", "shared", "sitl", "arducopter")
HOW_TO_GET = (
    "build ArduPilot's SITL copter (git clone https://github.com/ArduPilot/ardupilot; "
    "./waf configure --board sitl && ./waf copter: build/sitl/bin/arducopter) and pass it with "
    f"--ardupilot-sitl PATH or ${SITL_ENV}"
)
# Facts measured with this firmware flying our MuJoCo quadrotor (see ../shared/sitl/README.md):
# quad X, a linear 1000-2000 us -> 0..max thrust map hovering at 32 %, one 400 Hz physics step per packet.
AIRFRAME_PARAMS = {
    "FRAME_CLASS": 1, "FRAME_TYPE": 1, "MOT_THST_EXPO": 0.0, "MOT_THST_HOVER": 0.32,
    "MOT_PWM_MIN": 1000, "MOT_PWM_MAX": 2000, "SIM_RATE_HZ": 400, "SCHED_LOOP_RATE": 200,
    # The gripper is the firmware's own servo gripper on output 9 (function 28): MAV_CMD_DO_GRIPPER moves
    # that servo, and our physics closes MuJoCo's fingers from its PWM (GRIP_GRAB 1900, GRIP_RELEASE 1100).
    "GRIP_ENABLE": 1, "GRIP_TYPE": 1, "SERVO9_FUNCTION": 28,
}  # fmt: skip
GRIPPER_SERVO = 9  # 1-based, as in the parameter names
HOME = "55.7,37.6,150,0"  # lat, lon, alt AMSL (m), heading: any fixed spot; the room is flat


class SitlError(RuntimeError):
    """The firmware cannot be found or started; the message says what to do."""


def find_sitl_binary(path: str | os.PathLike | None) -> Path:
    """`path`, else $DRONEVLA_ARDUPILOT_SITL, else ../shared/sitl/arducopter; SitlError if none runs."""
    chosen = path or os.environ.get(SITL_ENV)
    if not chosen:
        beside_cwd = Path.cwd().joinpath(*_BESIDE_CWD)
        chosen = DEFAULT_SITL if DEFAULT_SITL.is_file() or not beside_cwd.is_file() else beside_cwd
    p = Path(chosen).expanduser()
    if not p.is_file():
        raise SitlError(f"no ArduPilot SITL binary at {p}: {HOW_TO_GET}")
    if not os.access(p, os.X_OK):
        raise SitlError(f"the ArduPilot SITL binary {p} is not executable (chmod +x it)")
    return p.resolve()


def _port_free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(start: int = 1, stop: int = 60) -> int:
    """An instance number whose MAVLink TCP ports and JSON UDP ports are all free now."""
    first = start + os.getpid() % (stop - start)  # spread parallel runs over the range
    for k in range(stop - start):
        n = start + (first - start + k) % (stop - start)
        tcp_free = all(_port_free(5760 + 10 * n + d, socket.SOCK_STREAM) for d in (0, 2, 3))
        udp_free = all(_port_free(9002 + 10 * n + d, socket.SOCK_DGRAM) for d in (0, 1))
        if tcp_free and udp_free:
            return n
    raise SitlError(f"no free ArduPilot SITL instance in -I {start}..{stop - 1} (ports 5760+10N, 9002+10N)")


class ArdupilotSitl:
    """One running ArduCopter SITL with JSON physics (see the module docstring)."""

    def __init__(self, binary: Path, params: dict[str, float] | None = None, instance: int | None = None):
        self.binary = Path(binary)
        self.params = {**AIRFRAME_PARAMS, **(params or {})}
        self.instance = free_instance() if instance is None else int(instance)
        self.scratch: Path | None = None
        self.proc: subprocess.Popen | None = None

    @property
    def mavlink_url(self) -> str:
        return f"tcp:127.0.0.1:{5760 + 10 * self.instance}"

    @property
    def json_port(self) -> int:
        return 9002 + 10 * self.instance

    def start(self) -> ArdupilotSitl:
        """Write the parameter files into a fresh scratch folder and start the firmware there."""
        self.scratch = Path(tempfile.mkdtemp(prefix=f"dronevla-sitl{self.instance}-"))
        atexit.register(self.close)
        defaults = self.binary.parent / "copter.parm"
        ours = self.scratch / "dronevla.parm"
        ours.write_text("".join(f"{k} {v:g}\n" for k, v in self.params.items()))
        files = f"{defaults},{ours}" if defaults.is_file() else str(ours)
        cmd = [str(self.binary), "--model", "JSON:127.0.0.1", "--speedup", "100", "--defaults", files,
               f"-I{self.instance}", "--home", HOME, "-w"]  # fmt: skip
        try:
            self.proc = subprocess.Popen(
                cmd, cwd=self.scratch, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=(self.scratch / "sitl.stderr").open("wb"), start_new_session=True,
            )  # fmt: skip
        except OSError as exc:
            self.close()
            raise SitlError(f"cannot start {self.binary}: {exc.strerror}; {HOW_TO_GET}") from None
        return self

    def exited(self) -> int | None:
        """The firmware's exit status if it has stopped, else None."""
        return None if self.proc is None else self.proc.poll()

    def stderr_tail(self, n_chars: int = 400) -> str:
        try:
            return (self.scratch / "sitl.stderr").read_text(errors="replace")[-n_chars:].strip()
        except (OSError, TypeError):
            return ""

    def close(self) -> None:
        """Kill the firmware's whole process group, wait for it, delete the scratch folder (idempotent)."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)  # its own session: nothing else is in this group
            proc.wait(timeout=10)
        if self.scratch is not None:
            shutil.rmtree(self.scratch, ignore_errors=True)
            self.scratch = None
        atexit.unregister(self.close)

    def __enter__(self) -> ArdupilotSitl:
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()
