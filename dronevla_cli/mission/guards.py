"""Safety guards run before every phase tick, and the state timeouts.

A guard returns the event it raises (only events the current state accepts are fired). Order is
priority: a lost link outranks everything, then a low battery, then a person too close.
"""

from __future__ import annotations

from dronevla_cli.mission import separation
from dronevla_cli.mission.context import MissionContext

DROPPED_GAP_M = 0.008  # fingers closed this far: nothing between them
GUARD_MARGIN_M = 0.08

# What a state's timeout fires. States not listed abort; `reacquire` times itself (bounded retries).
TIMEOUT_EVENTS: dict[str, str | None] = {
    "survey_scan": "surveyed",
    "survey_move": "surveyed",
    "approach_align": "target_lost",
    "grasp_servo": "grasp_missed",
    "grasp_close": "grasp_missed",
    "grasp_verify": "grasp_missed",
    "grasp_back_off": "give_up",
    "handover_present": "no_hand",
    "handover_release": "next",
    "handover_retreat": "next",
    "return_transit": "land_now",
    "land": "fail",
    "hold": "link_lost",
    "failsafe": "land_now",
    "reacquire": None,
}


def check_guards(ctx: MissionContext, accepted: set[str]) -> tuple[str, dict] | None:
    """(event, details) of the first guard that trips and that the current state accepts."""
    tel = ctx.tel
    s = ctx.mission.safety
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
        d = ctx.person_distance()
        # At the speed-and-separation distance S (mission/separation.py): the clearance, a margin for the
        # pose estimate's error, and what the person and the drone close before the drone has stopped.
        sep = separation.for_context(ctx, GUARD_MARGIN_M)
        s_m = s.clearance_m + GUARD_MARGIN_M if sep is None else sep.s_m
        if d < s_m:
            details = {} if sep is None else sep.as_dict()
            return "person_too_close", {"distance_m": round(d, 3), "clearance_m": s.clearance_m, **details}
    return None


def timeout_event(ctx: MissionContext, state: str) -> str | None:
    """The event a state's timeout fires, or None while within it."""
    if state in ("done", "aborted") or TIMEOUT_EVENTS.get(state, "abort") is None:
        return None
    if ctx.in_state_s <= ctx.mission.timeouts_s.for_state(state):
        return None
    return TIMEOUT_EVENTS.get(state, "abort")
