"""The simulated motion capture: the sim's truth as a Vicon would see it, in the mocap room's frame.

    mocap = SimulatedMocap(sim, forwarder, np.random.default_rng(seed))
    clock.services.append(mocap.service)      # samples at 100 Hz, delivers each pose `latency_s` later
    mocap.stop()                              # a stall: no more frames (the fault the mission must handle)

Vicon-like figures: position noise 0.5 mm (1 sigma) per axis and attitude noise 0.1 deg, from the
static jitter Merriaux et al. measured on a Vicon T40S system ("A Study of Vicon System Positioning
Performance", Sensors 17(7):1591, 2017: sub-millimetre); latency 10 ms from capture to the autopilot
(camera exposure and Tracker processing of a few ms, plus the network and our forwarding: a budget,
not a measurement). Frames at 100 Hz, the rate the paper's lab ran its Vicon at or below.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from dronevla_cli.geometry import quat_multiply, quat_normalize
from dronevla_cli.mocap.forward import OdometryForwarder

VICON_POS_STD_M = 0.0005
VICON_ANG_STD_RAD = math.radians(0.1)
VICON_LATENCY_S = 0.010
VICON_RATE_HZ = 100.0


class SimulatedMocap:
    """Samples the sim's drone pose, adds noise, holds it for the latency, then offers it to `forwarder`."""

    def __init__(self, sim, forwarder: OdometryForwarder, rng: np.random.Generator,
                 rate_hz: float = VICON_RATE_HZ, latency_s: float = VICON_LATENCY_S,
                 pos_std_m: float = VICON_POS_STD_M, ang_std_rad: float = VICON_ANG_STD_RAD,
                 now_s=None):  # fmt: skip
        self.sim = sim
        # The capture clock: sim time unless told (the ArduPilot backend's never goes back at its restart).
        self.now_s = now_s or (lambda: float(sim.t))
        self.forwarder = forwarder
        self.rng = rng
        self.period_s = 1.0 / rate_hz
        self.latency_s = float(latency_s)
        self.pos_std_m = float(pos_std_m)
        self.ang_std_rad = float(ang_std_rad)
        self.stopped_at_s: float | None = None
        self._next_sample_s = 0.0
        self._in_flight: collections.deque = collections.deque()  # (t_capture, p_room, q_room_body)

    def stop(self) -> None:
        """The mocap stalls from now on (frames already captured still arrive)."""
        if self.stopped_at_s is None:
            self.stopped_at_s = self.now_s()

    def service(self) -> None:
        now = self.now_s()
        while self.stopped_at_s is None and now >= self._next_sample_s:
            self._in_flight.append((now, *self._measure()))
            self._next_sample_s = max(self._next_sample_s + self.period_s, now)
        while self._in_flight and now >= self._in_flight[0][0] + self.latency_s:
            self.forwarder.offer(*self._in_flight.popleft())
        self.forwarder.service(now)

    def _measure(self) -> tuple[np.ndarray, np.ndarray]:
        st = self.sim.drone_state()
        p_room, q_room = self.forwarder.room.to_room(st.p_world, st.q_world_body)
        dp = self.rng.normal(0.0, self.pos_std_m, 3)
        half = 0.5 * self.rng.normal(0.0, self.ang_std_rad, 3)
        dq = quat_normalize(np.array([1.0, *half]))
        return p_room + dp, quat_multiply(q_room, dq)
