"""Safety guards run before every phase tick, and the state timeouts.

A guard returns the event it raises (only events the current state accepts are fired). Order is
priority: a lost link outranks everything, then a low battery, then a person too close.
"""

from __future__ import annotations

from typing import Any

from dronevla_cli.mission import separation
from dronevla_cli.mission.context import MissionContext
from dronevla_cli.mission.state_table import STATE_TABLE

DROPPED_GAP_M = 0.008  # fingers closed this far: nothing between them
GUARD_MARGIN_M = 0.08
# The invariant's floor in the handover is its distance less this (backends/invariants.py).
HANDOVER_FLOOR_GAP_M = 0.1

# Landing: the time allowed follows from the height and a slow descent (ArduCopter's LAND_SPEED is
# 0.5 m/s, PX4's MPC_LAND_SPEED 0.7 m/s), plus touchdown and the autopilot's disarm delay. Past it, the
# wait goes on while the vehicle still comes down; without progress for LANDING_STALL_S it gives up.
LAND_DESCENT_M_S = 0.3
LAND_SETTLE_S = 10.0
LANDING_STALL_S = 10.0
# An autopilot that took over may climb first (ArduCopter RTL_ALT: 15 m by default) and fly home.
TAKEOVER_CLIMB_M = 15.0
TAKEOVER_HOME_S = 30.0


def check_guards(ctx: MissionContext, accepted: set[str]) -> tuple[str, dict[str, Any]] | None:
    """(event, details) of the first guard that trips and that the current state accepts."""
    tel = ctx.telemetry
    s = ctx.mission.safety
    took_over = getattr(ctx.parts.vehicle, "takeover_mode", None)
    if took_over and "autopilot_took_over" in accepted:
        return "autopilot_took_over", {"mode": took_over}
    if tel.link_age_s > s.link_timeout_s and "link_lost" in accepted:
        return "link_lost", {"link_age_s": round(tel.link_age_s, 2)}
    if tel.link_age_s > s.link_degraded_s and "link_degraded" in accepted:
        return "link_degraded", {"link_age_s": round(tel.link_age_s, 2)}
    if tel.battery_frac < s.battery_reserve_frac and "battery_low" in accepted:
        return "battery_low", {"battery_frac": round(tel.battery_frac, 3)}
    gap = tel.gripper_gap_m
    if "object_dropped" in accepted and tel.gripper_closed and gap is not None and gap < DROPPED_GAP_M:
        return "object_dropped", {"gripper_gap_m": round(gap, 4)}
    if "person_too_close" in accepted:
        return _person_guard(ctx)
    return None


def _person_guard(ctx: MissionContext) -> tuple[str, dict[str, Any]] | None:
    """At the speed-and-separation distance S (mission/separation.py) from anyone: the clearance, a margin for
    the pose estimate's error, and what the person and the drone close before the drone has moved off. In
    the handover the drone is meant to be close to the person who asks: only their walking at it trips the
    guard, at S over the handover's floor; a bystander is kept at the full clearance always."""
    people: list[Any] = list(ctx.beliefs.wm.people) or [None]
    for person in people:
        tripped = _person_guard_for(ctx, person, bystander=person is not people[0])
        if tripped is not None:
            return tripped
    return None


def _person_guard_for(ctx: MissionContext, person: Any, bystander: bool) -> tuple[str, dict[str, Any]] | None:
    """The guard against one tracked person (None: no one is known)."""
    d = ctx.person_distance(person=person)
    state: str = ctx.model.state  # type: ignore[attr-defined]  # set by the `transitions` machine
    handover = STATE_TABLE[state].clearance == "handover" and not bystander
    clearance_m = (
        ctx.mission.handover.distance_m - HANDOVER_FLOOR_GAP_M if handover else ctx.mission.safety.clearance_m
    )
    sep = separation.for_context(ctx, GUARD_MARGIN_M, clearance_m, person)
    if handover and (sep is None or sep.v_person_m_s <= 0.0 or not separation.comes_on(ctx, person)):
        # Someone who stands is the handover's to approach, down to its floor and no nearer (seed 7018: a
        # fence held the drone short of a pose in a wall, 0.48 m from the person, and nothing tripped). Only
        # while the drone comes to them: presenting, it holds still, and the hand that reaches for the object
        # pulls the torso's estimate 0.15-0.18 m nearer (seeds 7046, 7067, 7074 backed off from a release).
        if d >= clearance_m or state != "handover_align":
            return None
        return "person_too_close", {"distance_m": round(d, 3), "clearance_m": round(clearance_m, 3),
                                    "floor": "handover"}  # fmt: skip
    s_m = clearance_m + GUARD_MARGIN_M if sep is None else sep.s_m
    if d >= s_m:
        return None
    details = {} if sep is None else sep.as_dict()
    who = {"who": "bystander"} if bystander else {}
    return "person_too_close", {"distance_m": round(d, 3), "clearance_m": round(clearance_m, 3), **details,
                                **who}  # fmt: skip


def state_timeout_s(ctx: MissionContext, state: str) -> float:
    """The state's time limit: the mission's, or one a phase set on entry (landing, yielding)."""
    limit = ctx.entry.timeout_s
    return float(limit) if limit is not None else ctx.mission.timeouts_s.for_state(state)


def landing_bound_s(configured_s: float, height_m: float) -> float:
    """How long a landing from `height_m` may take: at least the mission's own land timeout."""
    return max(configured_s, max(height_m, 0.0) / LAND_DESCENT_M_S + LAND_SETTLE_S)


def takeover_bound_s(height_m: float) -> float:
    """How long to watch an autopilot that took over before saying it did not land."""
    return TAKEOVER_HOME_S + LAND_SETTLE_S + (max(height_m, 0.0) + TAKEOVER_CLIMB_M) / LAND_DESCENT_M_S


def still_descending(ctx: MissionContext) -> bool:
    """Whether the vehicle came down by 5 cm within the last LANDING_STALL_S (tracked in ctx.entry)."""
    z = float(ctx.telemetry.p_world[2])
    if ctx.entry.descent is None or z < ctx.entry.descent[0] - 0.05:
        ctx.entry.descent = (z, ctx.in_state_s)
    return ctx.in_state_s - ctx.entry.descent[1] < LANDING_STALL_S


def timeout_event(ctx: MissionContext, state: str) -> str | None:
    """The event a state's timeout fires, or None while within it."""
    event = STATE_TABLE[state].timeout_event
    if event is None:
        return None
    descending = still_descending(ctx) if state in ("land", "yielded") and ctx.tel is not None else False
    if ctx.in_state_s <= state_timeout_s(ctx, state) or descending:
        return None
    return event
