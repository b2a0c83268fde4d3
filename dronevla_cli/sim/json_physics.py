"""Our MuJoCo simulation as ArduPilot's physics, through its JSON interface (SIM_JSON.cpp), in lockstep.

    physics = JsonPhysics(sim, port=9012)          # listens for the firmware's servo packets
    clock = ArdupilotClock(sim, physics)           # the mission's clock: sim time
    clock.sleep_until(t)                           # answers packets, one 400 Hz physics step each

The firmware sends one binary servo packet per physics step (`uint16 magic 18458, uint16 frame_rate,
uint32 frame_count, uint16 pwm[16]`); we set the four motor thrusts from the PWM, step MuJoCo by
1/frame_rate and answer to the sender with one JSON line: time, IMU (gyro and specific force, body FRD),
position and velocity (NED, from the start point) and attitude (body FRD in NED). The firmware waits for
each answer, so sim time only moves while we answer: its EKF, controllers and failsafes run on our clock.
"""

from __future__ import annotations

import math
import socket
import struct

from dronevla_cli.sim.mjcf import ROTORS

SERVO_MAGIC = 18458
_SERVO = struct.Struct("<HHI16H")
GRAVITY_M_S2 = 9.80665
# ArduCopter quad X servo i -> our rotor: 1 front-right, 2 rear-left, 3 front-left, 4 rear-right.
SERVO_ROTOR = tuple(ROTORS.index(r) for r in ("fr", "rl", "fl", "rr"))


# geometry.quat_enu_flu_to_ned_frd's rotations as tuples: q_ned_frd = q_ned_enu q_enu_flu q_flu_frd.
_Q_NED_ENU = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)
_Q_FLU_FRD = (0.0, 1.0, 0.0, 0.0)


def _qmul(a, b) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)  # fmt: skip


class PhysicsError(RuntimeError):
    """The firmware stopped stepping the physics (it exited, or never sent a servo packet)."""


class PwmMotors:
    """Stands in for the sim's own flight controller: motor thrusts straight from the firmware's PWM.

    Linear 1000-2000 us -> 0..max thrust per motor (MOT_THST_EXPO 0, hover at 32 % for our 1 kg / 4 x 6 N
    airframe, as measured). The setpoint methods are no-ops: ArduPilot does the flying.
    """

    mode = "pwm"

    def __init__(self, max_thrust_n: float):
        self.max_thrust_n = float(max_thrust_n)
        self.f = (0.0, 0.0, 0.0, 0.0)

    def set_pwm(self, pwm_us) -> None:
        f = [0.0, 0.0, 0.0, 0.0]
        for servo, rotor in enumerate(SERVO_ROTOR):
            frac = min(max((pwm_us[servo] - 1000) / 1000.0, 0.0), 1.0)
            f[rotor] = frac * self.max_thrust_n
        self.f = (f[0], f[1], f[2], f[3])

    def update(self, p, v, q, w) -> tuple[float, float, float, float]:
        return self.f

    def reset(self) -> None: ...
    def set_off(self) -> None: ...
    def set_idle(self) -> None: ...
    def set_position_setpoint(self, sp) -> None: ...
    def set_velocity_setpoint(self, *args) -> None: ...


def state_json(t_s: float, gyro_frd, accel_frd, p_ned, v_ned, q_ned_frd) -> bytes:
    """One answer line, formatted as SIM_JSON's parser wants it ("key":[a, b], no space after colons)."""

    def vec(x) -> str:
        return "[" + ", ".join(f"{float(c):.7g}" for c in x) + "]"

    return (
        f'\n{{"timestamp":{t_s:.6f},"imu":{{"gyro":{vec(gyro_frd)},"accel_body":{vec(accel_frd)}}},'
        f'"position":{vec(p_ned)},"velocity":{vec(v_ned)},"quaternion":{vec(q_ned_frd)}}}\n'
    ).encode()


class JsonPhysics:
    """The UDP end of the JSON interface around a Simulation (see the module docstring)."""

    def __init__(self, sim, port: int, packet_timeout_s: float = 10.0, gripper_servo: int = 9):
        self.sim = sim
        self.motors = PwmMotors(sim.platform.vehicle.max_thrust_per_motor_n)
        sim.controller = self.motors  # the firmware's PWM drives MuJoCo's motors from now on
        sim.motors_enabled = True  # the battery drains with thrust, whatever the firmware's arming state
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(packet_timeout_s)
        self.packet_timeout_s = packet_timeout_s
        self.gripper_channel = gripper_servo - 1
        self._gripper_cmd: bool | None = None
        self.t_offset_s = 0.0  # firmware time = sim time + offset (sim time restarts after the warm-up)
        self.frames = 0
        self.pwm_us: tuple[int, ...] = (0,) * 16
        self._last_frame: int | None = None
        self._last_reply = b""
        self._p0_world = sim.drone_state().p_world.tolist()
        self._qadr, self._vadr = sim._qadr, sim._vadr

    def step_once(self) -> None:
        """Wait for the next servo packet, step the physics by its frame time, answer with the state."""
        while True:
            try:
                data, addr = self.sock.recvfrom(256)
            except TimeoutError:
                raise PhysicsError(
                    f"ArduPilot sent no servo packet for {self.packet_timeout_s:g} s: the firmware stopped"
                ) from None
            if len(data) < _SERVO.size:
                continue
            magic, rate_hz, frame, *pwm = _SERVO.unpack_from(data)
            if magic != SERVO_MAGIC or rate_hz <= 0:
                continue
            if frame == self._last_frame:  # a resend: our answer was lost
                self.sock.sendto(self._last_reply, addr)
                continue
            break
        self._last_frame = frame
        self.pwm_us = tuple(pwm)
        self.motors.set_pwm(pwm)
        self._gripper_from_pwm(pwm[self.gripper_channel])
        sim = self.sim
        sim.advance_to(sim.t + 1.0 / rate_hz)
        self._last_reply = self._state()
        self.sock.sendto(self._last_reply, addr)
        self.frames += 1

    def _gripper_from_pwm(self, pwm_us: int) -> None:
        """The firmware's gripper servo: above mid-travel is "grab" (no pulse at all: leave it as it is)."""
        if pwm_us < 900:
            return
        closed = pwm_us > 1500
        if closed != self._gripper_cmd:
            self._gripper_cmd = closed
            self.sim.set_gripper(closed)

    def _state(self) -> bytes:
        """The state after the step, in the firmware's frames (plain floats: this runs 400 times a second)."""
        d, qa, va = self.sim.data, self._qadr, self._vadr
        px, py, pz, w, x, y, z = d.qpos[qa : qa + 7].tolist()
        vx, vy, vz, wx, wy, wz = d.qvel[va : va + 6].tolist()  # a free joint's angular velocity: body frame
        ax, ay, az = d.qacc[va : va + 3].tolist()
        az += GRAVITY_M_S2  # specific force = acceleration - gravity: (0, 0, +g) FLU at rest
        # R_world_body^T (a - g): the specific force in the body frame (FLU).
        fx = (1 - 2 * (y * y + z * z)) * ax + 2 * (x * y + z * w) * ay + 2 * (x * z - y * w) * az
        fy = 2 * (x * y - z * w) * ax + (1 - 2 * (x * x + z * z)) * ay + 2 * (y * z + x * w) * az
        fz = 2 * (x * z + y * w) * ax + 2 * (y * z - x * w) * ay + (1 - 2 * (x * x + y * y)) * az
        p0 = self._p0_world
        # ENU -> NED swaps x, y and negates z; FLU -> FRD negates y, z; the attitude as geometry does it.
        q_ned_frd = _qmul(_qmul(_Q_NED_ENU, (w, x, y, z)), _Q_FLU_FRD)
        return state_json(self.sim.t + self.t_offset_s, (wx, -wy, -wz), (fx, -fy, -fz),
                          (py - p0[1], px - p0[0], -(pz - p0[2])), (vy, vx, -vz), q_ned_frd)  # fmt: skip

    def restart_sim_clock(self) -> float:
        """Sim time back to 0 (the mission starts after the warm-up); the firmware's time runs on."""
        t = self.sim.t
        self.t_offset_s += t
        self.sim.restart_clock()
        return t

    def close(self) -> None:
        self.sock.close()


class ArdupilotClock:
    """Sim time, moved only by answering the firmware's packets; after every few steps each attached
    driver reads its link (`services`), so the mission sees telemetry as of that sim time."""

    lockstep = True

    def __init__(self, sim, physics: JsonPhysics, service_every: int = 4):
        self.sim = sim
        self.physics = physics
        self.services: list = []
        self.service_every = int(service_every)

    def now(self) -> float:
        return self.sim.t

    def sleep_until(self, t: float) -> None:
        physics, services = self.physics, self.services
        while self.sim.t < t - 1e-9:
            physics.step_once()
            if physics.frames % self.service_every == 0:
                for service in services:
                    service()
        for service in services:
            service()
