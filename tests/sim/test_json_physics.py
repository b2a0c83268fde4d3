"""The JSON physics interface on its own (no firmware): a servo packet in, one MuJoCo step, the state
out in ArduPilot's frames and format (libraries/SITL/SIM_JSON.cpp)."""

from __future__ import annotations

import json
import math
import socket
import struct

import numpy as np
import pytest

from dronevla_cli.backends.ardupilot import _platform_400hz
from dronevla_cli.config import load_mission, load_platform, load_world
from dronevla_cli.geometry import quat_enu_flu_to_ned_frd
from dronevla_cli.resources import MISSIONS_DIR
from dronevla_cli.sim.json_physics import SERVO_MAGIC, JsonPhysics, PwmMotors, state_json
from dronevla_cli.sim.mjcf import ROTORS
from dronevla_cli.sim.simulation import Simulation

pytestmark = pytest.mark.timeout(30)


def test_pwm_drives_the_rotors_in_arducopters_quad_x_order():
    motors = PwmMotors(6.0)
    for servo, rotor in enumerate(("fr", "rl", "fl", "rr")):
        pwm = [1000] * 16
        pwm[servo] = 2000
        motors.set_pwm(pwm)
        f = motors.update(None, None, None, None)
        assert f[ROTORS.index(rotor)] == 6.0 and sum(f) == 6.0
    motors.set_pwm([1408] * 16)  # ArduCopter's hover for MOT_THST_HOVER 0.32 on this airframe
    assert sum(motors.f) == pytest.approx(1.0 * 9.81, rel=0.01)
    motors.set_pwm([900] * 4 + [0] * 12)
    assert motors.f == (0.0, 0.0, 0.0, 0.0)


def test_the_answer_is_formatted_as_sim_json_parses_it():
    line = state_json(1.5, (0, 0, 0), (0, 0, -9.81), (1, 2, 3), (0, 0, 0), (1, 0, 0, 0)).decode()
    assert line.startswith("\n{") and line.endswith("}\n")
    assert '"imu":{"gyro":[0, 0, 0],"accel_body":[0, 0, -9.81]}' in line and ": " not in line
    assert json.loads(line)["position"] == [1, 2, 3]


@pytest.fixture
def sim():
    platform, pf = load_platform(None)
    world = load_world(platform, pf, None)
    mission = load_mission(MISSIONS_DIR / "fetch_and_handover.yaml")
    s = Simulation(_platform_400hz(platform), world, 0, mission=mission)
    yield s
    s.close()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_servo_packet_steps_the_physics_once_and_the_state_is_in_ned_frd(sim):
    port = _free_udp_port()
    physics = JsonPhysics(sim, port, packet_timeout_s=2.0)
    firmware = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    firmware.settimeout(2.0)
    try:
        def exchange(frame: int, pwm: int) -> dict:
            firmware.sendto(struct.pack("<HHI16H", SERVO_MAGIC, 400, frame, *([pwm] * 4 + [0] * 12)),
                            ("127.0.0.1", port))  # fmt: skip
            physics.step_once()
            return json.loads(firmware.recvfrom(2048)[0])

        for k in range(1, 41):  # motors off: it settles on its legs
            state = exchange(k, 1000)
        assert state["timestamp"] == pytest.approx(40 / 400) and sim.t == pytest.approx(0.1)
        np.testing.assert_allclose(state["imu"]["accel_body"], [0, 0, -9.81], atol=0.3)  # specific force, FRD
        np.testing.assert_allclose(state["position"], [0, 0, 0], atol=0.01)  # NED from the start point
        q_true = quat_enu_flu_to_ned_frd(sim.drone_state().q_world_body)
        assert abs(float(np.dot(state["quaternion"], q_true))) == pytest.approx(1.0, abs=1e-6)
        # Frame 40 again (our answer was lost), then 41: the resend is answered as before, not stepped.
        firmware.sendto(struct.pack("<HHI16H", SERVO_MAGIC, 400, 40, *([1000] * 16)), ("127.0.0.1", port))
        again = exchange(41, 1000)
        assert again["timestamp"] == state["timestamp"]
        assert json.loads(firmware.recvfrom(2048)[0])["timestamp"] == pytest.approx(41 / 400)
        assert sim.t == pytest.approx(41 / 400)
        yaw_enu = sim.drone_state().yaw_rad
        for k in range(42, 242):  # full thrust for 0.5 s: it climbs, NED z goes negative
            state = exchange(k, 2000)
        assert state["position"][2] < -0.3 and state["velocity"][2] < -1.0
        assert state["imu"]["accel_body"][2] < -15.0  # 24 N on 1 kg, along body -z (up)
        assert abs(sim.drone_state().yaw_rad - yaw_enu) < 0.05 and math.isfinite(state["imu"]["gyro"][0])
    finally:
        firmware.close()
        physics.close()
