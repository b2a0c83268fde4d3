"""Which objects the gripper can take, and why not: refused before any approach is flown.

An object is refused when the world file marks it `graspable: false`, when it is too wide for the
fingers, or when its weight would leave the vehicle too little thrust to fly with it:

- width: the object's centre may sit anywhere within the capture zone's lateral band (+-lateral_m)
  when the fingers close, so the opening must clear its width plus that band on both sides:
  width_m + 2 * lateral_m <= max_opening_m;
- weight: the total thrust over the weight with the object, 4 * max_thrust_per_motor_n /
  ((mass_kg + object) * g), must stay at least MIN_THRUST_TO_WEIGHT (the usual multirotor margin
  for attitude control and gust rejection; the default 1 kg / 24 N vehicle carries up to 0.22 kg).
"""

from __future__ import annotations

from dronevla_cli.config import ObjectSpec, PlatformConfig, WorldSpec
from dronevla_cli.perception.oracle import query_matches

G_M_S2 = 9.81
MIN_THRUST_TO_WEIGHT = 2.0
N_MOTORS = 4


def width_m(spec: ObjectSpec) -> float:
    """The object's width across the fingers: a box is taken across its narrower horizontal side."""
    if spec.shape == "box":
        return float(min(spec.size_m[0], spec.size_m[1]))
    return 2.0 * float(spec.size_m[0])


def why_not_graspable(spec: ObjectSpec, platform: PlatformConfig) -> str | None:
    """Every reason the gripper cannot take `spec`, joined; None when it can."""
    reasons = []
    if not spec.graspable:
        reasons.append("it is marked not graspable in the world file")
    g = platform.gripper
    need_m = width_m(spec) + 2.0 * g.capture_zone.lateral_m
    if need_m > g.max_opening_m + 1e-9:
        band_m = g.capture_zone.lateral_m
        reasons.append(f"it is {width_m(spec):.3f} m wide: with the capture zone's +-{band_m:.3f} m "
                       f"the fingers would need {need_m:.3f} m, they open {g.max_opening_m:.3f} m")
    v = platform.vehicle
    twr = N_MOTORS * v.max_thrust_per_motor_n / ((v.mass_kg + spec.mass_kg) * G_M_S2)
    if twr < MIN_THRUST_TO_WEIGHT:
        reasons.append(f"it weighs {spec.mass_kg:.2f} kg: carrying it leaves a thrust-to-weight ratio of "
                       f"{twr:.2f}, under the {MIN_THRUST_TO_WEIGHT:.1f} needed to fly with it")  # fmt: skip
    return "; ".join(reasons) or None


def refusal_for_label(label: str, world: WorldSpec, platform: PlatformConfig) -> str | None:
    """Why the object `label` (a world object) cannot be fetched, or None (also for unknown labels)."""
    spec = next((o for o in world.objects if o.name == label), None)
    why = None if spec is None else why_not_graspable(spec, platform)
    return None if why is None else f"cannot fetch the {label.replace('_', ' ')}: {why}"


def refusal_for_query(query: str, world: WorldSpec, platform: PlatformConfig) -> str | None:
    """Before take-off, from the world's layout: why `query` cannot be fetched when every object it
    names is one the gripper cannot take; None when one of them can be (or none is known)."""
    named = [o for o in world.objects
             if query_matches(query, o.info())]  # fmt: skip
    reasons = [refusal_for_label(o.name, world, platform) for o in named]
    if not named or any(r is None for r in reasons):
        return None
    return "; ".join(reasons)
