"""`--backend ardupilot --position-source mocap`: the firmware's GPS off, its EKF fed by the simulated mocap.

The simulated Vicon (`mocap.sim_source`) goes through the same `OdometryForwarder` a lab runs, over a
MAVLink link of its own (the firmware's second serial port, SERIAL1 on TCP 5762 + 10 N), as a separate
forwarding process would. Without GPS the EKF has no origin: we set it once (SET_GPS_GLOBAL_ORIGIN), as
ArduPilot's "Non-GPS Position Estimation" page says must be done.

Parameters (ArduPilot docs: "Non-GPS Navigation", "Non-GPS Position Estimation", EK3_SRC options):
GPS1_TYPE 0 (no GPS driver) and SIM_GPS1_ENABLE 0 (no simulated receiver); EK3_SRC1_POSXY / VELXY / POSZ
/ VELZ / YAW = 6 (ExternalNav); VISO_TYPE 1 (MAVLink), VISO_DELAY_MS the stream's latency; COMPASS_USE 0
(magnetometers are useless indoors; yaw comes from the mocap); FS_EKF_ACTION 1: when the mocap stalls the
EKF failsafe lands the copter.
"""

from __future__ import annotations

import math

import numpy as np

from dronevla_cli.mocap.forward import OdometryForwarder
from dronevla_cli.mocap.frames import RoomTransform
from dronevla_cli.mocap.sim_source import VICON_LATENCY_S, SimulatedMocap
from dronevla_cli.vehicle.mavlink_io import ConnectionStringError, open_link

EXTNAV = 6
MOCAP_PARAMS = {
    "GPS1_TYPE": 0, "SIM_GPS1_ENABLE": 0,
    "EK3_SRC1_POSXY": EXTNAV, "EK3_SRC1_VELXY": EXTNAV, "EK3_SRC1_POSZ": EXTNAV, "EK3_SRC1_VELZ": EXTNAV,
    "EK3_SRC1_YAW": EXTNAV, "VISO_TYPE": 1, "VISO_DELAY_MS": round(1000 * VICON_LATENCY_S),
    "COMPASS_USE": 0, "COMPASS_USE2": 0, "COMPASS_USE3": 0,
    "FS_EKF_ACTION": 1,  # a stalled mocap: the EKF failsafe lands (the stock action, set so it is stated)
}  # fmt: skip
MOCAP_SOURCE_COMPONENT = 197  # MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
# The simulated room is rotated and shifted against the world, so the configured transform is exercised.
SIM_ROOM = RoomTransform(yaw_rad=math.radians(30.0), t_world_room=(0.5, -0.4, 0.0))


class EkfErrorMeter:
    """|EKF position - truth| sampled on the mission clock while armed: the figure the log reports."""

    def __init__(self, sim, vehicle, every_s: float = 0.1):
        self.sim, self.vehicle, self.every_s = sim, vehicle, every_s
        self.errors_m: list[float] = []
        self._next_s = 0.0

    def service(self) -> None:
        now = self.sim.t
        if now < self._next_s or not self.vehicle.state.armed or self.vehicle.state.p_ned is None:
            return
        self._next_s = now + self.every_s
        p_ekf = self.vehicle._position_world()
        self.errors_m.append(float(np.linalg.norm(p_ekf - self.sim.drone_state().p_world)))

    def restart_clock(self) -> None:
        self._next_s = 0.0

    def report(self) -> dict:
        e = np.asarray(self.errors_m)
        if e.size == 0:
            return {"samples": 0}
        return {"samples": int(e.size), "rms_m": round(float(np.sqrt(np.mean(e**2))), 4),
                "p95_m": round(float(np.percentile(e, 95)), 4),
                "max_m": round(float(e.max()), 4)}  # fmt: skip


class SitlMocapFeed:
    """The simulated mocap, its forwarder and its own link to the firmware; `service` runs on the clock."""

    def __init__(self, sim, sitl, physics, vehicle, seed: int, home: tuple[float, float, float]):
        self.sim, self.sitl, self.physics = sim, sitl, physics
        self.url = f"tcp:127.0.0.1:{5762 + 10 * sitl.instance}"
        self.home = home
        self.link = None
        self.forwarder: OdometryForwarder | None = None
        self.mocap: SimulatedMocap | None = None
        self.meter = EkfErrorMeter(sim, vehicle)
        self.seed = seed
        self._origin_sent_s: float | None = None
        self._next_open_s = 0.0

    def open(self) -> bool:
        """Connect to the firmware's SERIAL1 and start the simulated Vicon; False while the port is not
        listening yet (the firmware opens it once its boot has gone on a while: `service` retries)."""
        if self.link is not None:
            return True
        try:
            self.link = open_link(self.url, 255, MOCAP_SOURCE_COMPONENT)
        except ConnectionStringError:
            return False
        self.forwarder = OdometryForwarder(self.link.mav, room=SIM_ROOM, rate_hz=50.0)
        self.mocap = SimulatedMocap(
            self.sim, self.forwarder, np.random.default_rng([self.seed, 24]), now_s=self.firmware_time_s
        )
        return True

    def firmware_time_s(self) -> float:
        """The firmware's timeline: sim time plus what the warm-up's restart cut off (never goes back)."""
        return float(self.sim.t + self.physics.t_offset_s)

    def service(self) -> None:
        if self.link is None:
            now = self.firmware_time_s()
            if now < self._next_open_s:
                return
            if not self.open():
                self._next_open_s = now + 0.5
                return
        while self.link.recv_match(blocking=False) is not None:
            pass  # the firmware's own stream on this port: read and dropped, so its buffer never fills
        now = self.firmware_time_s()
        if self._origin_sent_s is None or (now - self._origin_sent_s > 2.0 and now < 20.0):
            self._origin_sent_s = now  # repeated during the first seconds: the firmware takes the first one
            lat, lon, alt_m = self.home
            self.link.mav.set_gps_global_origin_send(1, int(lat * 1e7), int(lon * 1e7), int(alt_m * 1000))
        self.mocap.service()
        self.meter.service()

    def restart_clock(self) -> None:
        self.meter.restart_clock()

    def close(self) -> None:
        link, self.link = self.link, None
        if link is not None:
            link.close()
