"""The vehicle's part of a realism profile: state estimation and flight dynamics (issue 17).

    realism:
      profiles:
        paper:
          estimation: {rate_hz: 100, latency_s: 0.010, noise_m: 0.001}      # indoor motion capture
          dynamics: {drag_per_s: [0.54, 0.39, 0.0], thrust_spread: 0.02, turbulence_w20_m_s: 0.5}

Every field's default is the `ideal` world (the truth, no drag, identical motors, still air, no sag),
so a profile that leaves a block out keeps that part of the dry-run as it was. The figures of the
shipped profiles, and their references, are in the platform YAML beside each number.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from dronevla_cli.config.base import NonNegFloat, Strict, Unit

NonNegVec3 = tuple[NonNegFloat, NonNegFloat, NonNegFloat]


class EstimationModel(Strict):
    """The pose the mission sees: the truth sampled at `rate_hz`, `latency_s` old, with white noise, a
    drift that grows with the distance flown (VIO) and a slowly wandering bias (GNSS: a first-order
    Gauss-Markov process). All zero / None: the truth itself (`ideal`)."""

    rate_hz: float | None = Field(default=None, gt=0, le=1000)  # None: every control tick
    latency_s: float = Field(default=0.0, ge=0, le=1.0)  # from the exposure to the autopilot's estimate
    noise_m: NonNegFloat = 0.0  # 1-sigma white position noise, per axis
    noise_yaw_deg: NonNegFloat = 0.0  # 1-sigma white heading noise
    drift_per_m: Unit = 0.0  # position drift per metre flown (VIO's scale and odometry error)
    drift_yaw_deg_per_m: NonNegFloat = 0.0  # heading drift per metre flown
    bias_sigma_m: NonNegVec3 = (0.0, 0.0, 0.0)  # 1-sigma of the wandering position bias, x y z (steady state)
    bias_tau_s: float = Field(default=60.0, gt=0)  # the bias's correlation time

    @property
    def is_ideal(self) -> bool:
        """True when the estimate is the truth itself."""
        return self == EstimationModel()


class DynamicsModel(Strict):
    """Forces the ideal sim leaves out: linear rotor drag, motors that differ, turbulence, battery sag."""

    # Linear rotor drag, mass-normalised (1/s), body x (forward), y (left), z (up): F = -m R D R^T v_air.
    drag_per_s: NonNegVec3 = (0.0, 0.0, 0.0)
    thrust_spread: Unit = 0.0  # 1-sigma of each motor's thrust gain around nominal (drawn once per flight)
    # Dryden turbulence (MIL-F-8785C low-altitude form): the wind speed at 20 ft, here an indoor air speed.
    turbulence_w20_m_s: NonNegFloat = 0.0
    turbulence_altitude_m: float = Field(default=1.5, gt=0, le=300)  # h of the spec's length scales
    battery_sag: Unit = 0.0  # fraction of the motors' maximum thrust lost when the pack is empty

    @model_validator(mode="after")
    def _turbulence_needs_drag(self) -> DynamicsModel:
        # Turbulence acts through the drag (the air's velocity relative to the vehicle): without drag it
        # would do nothing, which a user would not expect.
        if self.turbulence_w20_m_s > 0 and not any(self.drag_per_s):
            raise ValueError("turbulence_w20_m_s acts through the drag: set drag_per_s too")
        return self

    @property
    def is_ideal(self) -> bool:
        """True when the dynamics are the ideal sim's."""
        return self == DynamicsModel()
