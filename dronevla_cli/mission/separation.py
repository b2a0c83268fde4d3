"""The speed-and-separation distance to the person, every tick (ISO 13855 / ISO/TS 15066 in spirit).

    S = v_h * (T_a + T_r + T_s) + v_r * T_r + B + R + U + C + Z

- v_h: the person's speed toward the drone, from the filtered pose track (WorldModel.person.v_xy; for a
  walk, the faster of it and the slope of the last half second, which lags a walk that just began less);
- v_r: the drone's speed toward the person (telemetry);
- T_a: the age of the person observation the guard acts on (at least one perception period): the
  person may have walked on since; the drone's own position is current, so only v_h takes it;
- U: for a person read coming at the drone, what they may have walked unseen: the age beyond a view's
  usual (frames dropped) times how much faster than v_h ISO 13855's walking speed is. The track's speed
  lags a walk that began just before the views stopped (seed 35: read 0.30 m/s, walked 0.66 m/s through a
  0.56 s gap, and the guard fired when they were already inside S);
- T_r, the reaction time: one control period + the vehicle's response (VEHICLE_RESPONSE_S);
- T_s, the stopping time, and B, the braking distance, of the drone's closing speed at BRAKE_M_S2;
- R = v_h^2 / (2 BRAKE_M_S2): what a person who keeps walking closes while the stopped drone speeds up
  to their pace going away (a drone, unlike a robot arm, can back off; it must, for someone who walks on);
  only for a person the track reads as walking (`walking`): from one who sways, stopping is enough;
- C: the mission's clearance (the invariant); Z: GUARD_MARGIN_M, the position uncertainty of the
  pose estimate (mission/guards.py).

With both still, S = C + Z (the guard's old fixed distance); a person who walks at the drone, or a
drone that flies at the person, moves it out by the distance closed before the drone has stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from dronevla_cli.geometry import BRAKE_M_S2, VEHICLE_RESPONSE_S, Geofence

if TYPE_CHECKING:
    from dronevla_cli.mission.context import MissionContext
    from dronevla_cli.mission.world_model import PersonEstimate
    from dronevla_cli.types import Setpoint

# VEHICLE_RESPONSE_S and BRAKE_M_S2 (from geometry.py, shared with the fence): the vehicle's response and
# the braking assumed for S.
MAX_OBSERVATION_AGE_S = 1.0  # an older observation is stale: taken as this old
ISO_WALKING_M_S = 1.6  # ISO 13855's approach speed of a walking person
# A view is usually at most this many perception periods old when the guard reads it (the frame interval
# plus the pose estimator's latency: 0.08 + 0.055 s at 15 Hz); beyond it frames were dropped.
USUAL_VIEW_PERIODS = 2.0


@dataclass(frozen=True)
class Separation:
    """The separation distance S (m) and its terms, for the guard and its log."""

    s_m: float
    v_person_m_s: float
    v_drone_m_s: float
    observation_age_s: float
    reaction_s: float
    stopping_s: float
    braking_m: float
    retreat_m: float
    unseen_m: float = 0.0

    def as_dict(self) -> dict:
        return {k: round(v, 3) for k, v in vars(self).items()}


def separation_distance(
    p_drone_xy: np.ndarray, v_drone_xy: np.ndarray, p_person_xy: np.ndarray, v_person_xy: np.ndarray,
    observation_age_s: float, perception_hz: float, control_hz: float, clearance_m: float, margin_m: float,
    walks: bool = True, approaching: bool = False,
) -> Separation:  # fmt: skip
    """S for the drone at `p_drone_xy` moving at `v_drone_xy`, the person at `p_person_xy`, `v_person_xy`
    (`walks`: the track reads a walk, so R counts; `approaching`: the person is read coming at the drone,
    so U counts)."""
    gap = np.asarray(p_person_xy, dtype=float) - np.asarray(p_drone_xy, dtype=float)
    d = float(np.linalg.norm(gap))
    u = gap / d if d > 1e-6 else np.zeros(2)
    v_h = max(0.0, -float(np.dot(v_person_xy, u)))  # the person's speed toward the drone
    v_r = max(0.0, float(np.dot(v_drone_xy, u)))  # the drone's speed toward the person
    age_s = min(max(observation_age_s, 1.0 / perception_hz), MAX_OBSERVATION_AGE_S)
    t_r = 1.0 / control_hz + VEHICLE_RESPONSE_S
    t_s = v_r / BRAKE_M_S2
    b = v_r * v_r / (2.0 * BRAKE_M_S2)
    r = v_h * v_h / (2.0 * BRAKE_M_S2) if walks else 0.0
    u = 0.0
    if approaching and v_h > 0.0:
        unseen_s = max(0.0, age_s - USUAL_VIEW_PERIODS / perception_hz)
        u = max(0.0, ISO_WALKING_M_S - v_h) * unseen_s
    s = v_h * (age_s + t_r + t_s) + v_r * t_r + b + r + u + clearance_m + margin_m
    return Separation(s, v_h, v_r, age_s, t_r, t_s, b, r, u)


def for_context(ctx: MissionContext, margin_m: float, clearance_m: float | None = None,
                person: PersonEstimate | None = None) -> Separation | None:  # fmt: skip
    """S from the mission's current beliefs (None while no person is known); `clearance_m`: C, by default
    the mission's clearance; `person`: whom from (default: the nearest person)."""
    person = ctx.nearest_person() if person is None else person
    where = None if person is None else ctx.person_xy_nearest(person=person)
    if person is None or where is None:
        return None
    v_person = getattr(person, "v_xy", None)
    v_person = np.zeros(2) if v_person is None else v_person
    walks = walking(ctx, person)
    if walks:  # a walk that just began: the short slope reads more of it (WorldModel.PERSON_V_RECENT_S)
        v_person = max(v_person, person.v_recent_xy, key=lambda v: float(np.dot(v, ctx.p[:2] - where)))
    age_s = ctx.t - person.last_t if math.isfinite(person.last_t) else MAX_OBSERVATION_AGE_S
    rates = ctx.platform.rates
    v_drone = np.asarray(ctx.telemetry.v_world, dtype=float)[:2]
    c_m = ctx.mission.safety.clearance_m if clearance_m is None else clearance_m
    approaching = walks or closing_in(ctx, person)
    return separation_distance(ctx.p[:2], v_drone, where, v_person, age_s, rates.perception_hz,
                               rates.control_hz, c_m, margin_m, walks, approaching)  # fmt: skip


WALK_TRACK_LAG_S = 0.4  # the track's least-squares speed reads most of a new walk after this long


def watch_range_m(perception_hz: float, control_hz: float, clearance_m: float, margin_m: float) -> float:
    """How near a person must be kept in the (forward) camera's view: S for someone who sets off at the
    hovering drone at ISO_WALKING_M_S, plus what they cover before the track reads the walk. Nearer than
    this, a person who walks while the camera looks away is inside S before the drone could know."""
    v_person = np.array([-ISO_WALKING_M_S, 0.0])
    s = separation_distance(np.zeros(2), np.zeros(2), np.array([1.0, 0.0]), v_person, 1.0 / perception_hz,
                            perception_hz, control_hz, clearance_m, margin_m)  # fmt: skip
    return s.s_m + ISO_WALKING_M_S * WALK_TRACK_LAG_S


BACK_OFF_MIN_M_S = 0.5
BACK_OFF_LOOKAHEAD_S = 1.0
BACK_OFF_TABLE_M = 0.06  # beyond the grasp point's reach ahead of the body: the fingers' tips
BACK_OFF_CLIMB_CLEAR_M = 0.3  # above the table's top, the fingers clear what stands on it
BACK_OFF_OTHERS_MARGIN_M = 0.3  # a back-off's end this far beyond the clearance of anyone else
BACK_OFF_ROOM_S = 1.5  # fleeing, prefer ways still inside the geofence this long at top speed


def fingers_among_objects(ctx: MissionContext) -> bool:
    """Whether the fingers may be among the table's objects: over the table (within the fingers' reach
    ahead of the body) and below the objects' tops (and always below where the back-off's climb stops:
    else it would hover there). Moving sideways or turning there drags the fingers through them."""
    t = ctx.parts.table
    if t is None:
        return False
    m = float(ctx.platform.gripper.offset_m[0]) + BACK_OFF_TABLE_M  # the fingers' reach ahead of the body
    below = ctx.p[2] < min(t.top_z + BACK_OFF_CLIMB_CLEAR_M, ctx.mission.altitudes.transit_m - 0.2)
    return bool(below and t.x_min - m < ctx.p[0] < t.x_max + m and t.y_min - m < ctx.p[1] < t.y_max + m)


def back_off_velocity(ctx: MissionContext, where_xy: np.ndarray, fleeing: bool = False,
                      person: PersonEstimate | None = None) -> np.ndarray:  # fmt: skip
    """(2,) the back-off's horizontal velocity away from `person` (default: the nearest) at `where_xy`: from
    a person who stands, at BACK_OFF_MIN_M_S; from one who walks at the drone (`walking`, or `fleeing`: the
    back-off saw them come on), at the vehicle's top speed; along the direction (within 90 degrees of
    straight away) that ends furthest from the person, inside the geofence and, when low, clear of the
    table."""
    person = ctx.nearest_person() if person is None else person
    v_person = np.zeros(2) if person is None else np.asarray(person.v_xy, dtype=float)
    away = ctx.p[:2] - where_xy
    d = max(float(np.linalg.norm(away)), 1e-6)
    v_h = max(0.0, float(np.dot(v_person, away / d)))  # the person's speed toward the drone
    v_max = ctx.platform.vehicle.max_speed_m_s
    # A walk at the drone read from two views counts too where the track has too few for `walking`: with
    # frames dropped a 0.66 m/s walker was backed away from at 0.5 m/s (seed 35, 0.986 m).
    seen_walk = fleeing or (v_h > 0.0 and comes_on(ctx, person))
    # One who walked out of view may come on at ISO pace (`unseen_walk`).
    walks = seen_walk or (person is not None and unseen_walk(person, ctx.t) is not None)
    speed = v_max if walks else min(BACK_OFF_MIN_M_S, v_max)
    # Scored against where a swaying person will be, or, for one who walks at the drone, where they are:
    # they follow it (their straight-line continuation passes the drone and favours crossing their path).
    person_then = where_xy if walks else where_xy + v_person * BACK_OFF_LOOKAHEAD_S
    fence = Geofence.from_world(ctx.world, ctx.mission)
    t = ctx.parts.table
    low = t is not None and ctx.p[2] < t.top_z + 0.5
    if not seen_walk and fingers_among_objects(ctx):
        # The fingers are among the table's objects (aligning, grasping) and no view shows the person walk at
        # the drone (they stand, or a walk is only predicted): climb clear first (the back-off's climb), then
        # back away; sideways now would drag the fingers through them.
        return np.zeros(2)
    # Everyone else tracked (a bystander): the way out must not lead to them (seed 14: backing away from the
    # person who stepped up at the handover took the drone within 0.996 m of a second person).
    beliefs = getattr(ctx, "beliefs", None)
    others = [] if beliefs is None else [o.p_xy for o in beliefs.wm.people if o is not person]
    keep_m = ctx.mission.safety.clearance_m + BACK_OFF_OTHERS_MARGIN_M
    a0 = math.atan2(away[1], away[0])
    best, best_score = away / d, (False, False, -math.inf)
    widest = (-math.inf, away / d)  # with no way that fits the fence: the one with the most room
    stop_m = speed * VEHICLE_RESPONSE_S + speed * speed / (2.0 * BRAKE_M_S2)
    for a in a0 + np.radians(np.linspace(-90.0, 90.0, 13)):
        u = np.array([math.cos(a), math.sin(a)])
        q = ctx.p[:2] + u * speed * BACK_OFF_LOOKAHEAD_S
        if low and t.x_min - 0.2 < q[0] < t.x_max + 0.2 and t.y_min - 0.2 < q[1] < t.y_max + 0.2:
            continue
        room_m = fence.room_along_m(ctx.p[:2], u)
        widest = max(widest, (room_m, u), key=lambda w: w[0])
        # The look-ahead point and the stop after it inside the fence (seed 1011: straight away from the
        # person at 1.5 m/s, 0.16 m from the fence, into the wall).
        if room_m < speed * BACK_OFF_LOOKAHEAD_S + stop_m:
            continue
        # Fleeing a walker, first the ways with room to keep fleeing: one that meets a wall soon is a corner
        # where the drone must turn and the walker, cutting across, gains on it.
        room = walks and fence.contains_xy(ctx.p[:2] + u * speed * BACK_OFF_ROOM_S)
        gap_others = min((float(np.linalg.norm(q - o)) for o in others), default=math.inf)
        nearest = min(float(np.linalg.norm(q - person_then)), gap_others)
        score = (gap_others >= keep_m, room, nearest)
        if score[:2] > best_score[:2] or (score[:2] == best_score[:2] and score[2] > best_score[2] + 1e-6):
            best, best_score = u, score
    if best_score[2] == -math.inf:
        best = widest[1]
    return best * speed


SLOW_USE_FRAC = 0.5  # of the distance left for the drone's own terms, what its closing speed may take
SLOW_MIN_FACTOR = 0.2


def slow_factor(ctx: MissionContext, margin_m: float, previous: float = 1.0) -> float:
    """How much of its planned speed a transit leg may fly now (1.0: all), so that the drone's own terms
    (v_r T_r + B) use at most SLOW_USE_FRAC of the distance S leaves them: it slows as it nears S
    rather than run into the guard. `previous`: the factor last applied (v_r was flown at it)."""
    sep = for_context(ctx, margin_m)
    if sep is None or sep.v_drone_m_s <= 0.0:
        return 1.0
    drone_terms_m = sep.v_drone_m_s * sep.reaction_s + sep.braking_m
    room_m = (ctx.person_distance() - (sep.s_m - drone_terms_m)) * SLOW_USE_FRAC
    if room_m <= 0.0:
        return SLOW_MIN_FACTOR  # inside S already: the guard's back-off takes over
    t_r, a = sep.reaction_s, BRAKE_M_S2
    v_max = a * (-t_r + math.sqrt(t_r * t_r + 2.0 * room_m / a))  # v t_r + v^2 / 2a = room
    v_planned = sep.v_drone_m_s / max(previous, SLOW_MIN_FACTOR)
    return float(np.clip(v_max / max(v_planned, 1e-6), SLOW_MIN_FACTOR, 1.0))


GOVERN_USE_FRAC = 0.5  # of the room S leaves at a standstill, what a commanded closing speed may take
GOVERN_STOP_M = 0.01  # the governed drone comes to rest this far outside S, not on it (the estimate jitters)


def closing_speed_cap_m_s(ctx: MissionContext, margin_m: float) -> tuple[np.ndarray, float] | None:
    """(unit vector toward the nearest person, the fastest the drone may close on them) so that its own
    terms (v T_r + v^2 / 2a) use at most GOVERN_USE_FRAC of the room S leaves it at a standstill; None with
    no person known. Half, not all: the vehicle's response lags the command by about T_r, and a drone that
    closes at exactly the limit is inside S before it has slowed (the guard's back-off, again and again,
    where a person stands beside the goal)."""
    sep = for_context(ctx, margin_m)
    where = ctx.person_xy_nearest()
    if sep is None or where is None:
        return None
    gap = where - ctx.p[:2]
    d = float(np.hypot(*gap))
    if d < 1e-6:
        return None
    standstill_s_m = sep.s_m - (sep.v_drone_m_s * sep.reaction_s + sep.braking_m)
    room_m = (d - standstill_s_m - GOVERN_STOP_M) * GOVERN_USE_FRAC
    if room_m <= 0.0:
        return gap / d, 0.0
    t_r, a = sep.reaction_s, BRAKE_M_S2
    return gap / d, a * (-t_r + math.sqrt(t_r * t_r + 2.0 * room_m / a))  # v t_r + v^2 / 2a = room


def governed_rest_m(ctx: MissionContext, margin_m: float) -> float:
    """How near the nearest person a governed drone comes to rest: S with both still (the clearance and
    `margin_m`) plus GOVERN_STOP_M."""
    return ctx.mission.safety.clearance_m + margin_m + GOVERN_STOP_M


def governed_setpoint(ctx: MissionContext, sp: Setpoint, margin_m: float) -> Setpoint:
    """`sp` with its position moved out onto the circle about the nearest person where S with both still
    (plus GOVERN_STOP_M) leaves off, when it lies inside it and nearer them than the drone is: the vehicle
    then stops short of S rather than fly into it (reacquire's hover back at a pre-grasp pose beside them)."""
    where = ctx.person_xy_nearest()
    if where is None:
        return sp
    r_m = governed_rest_m(ctx, margin_m)
    out, here = np.asarray(sp.p_world[:2], dtype=float) - where, ctx.p[:2] - where
    d_sp, d_here = float(np.hypot(*out)), float(np.hypot(*here))
    if d_sp >= r_m or d_sp >= d_here:
        return sp
    u = out / d_sp if d_sp > 1e-6 else here / max(d_here, 1e-6)
    p = np.array(sp.p_world, dtype=float)
    p[:2] = where + u * r_m
    return replace(sp, p_world=p)


def person_at_goal_m(ctx: MissionContext, p_goal_xy: np.ndarray, margin_m: float) -> float | None:
    """The nearest person's distance from `p_goal_xy` when the governed drone could not get there (nearer
    than the clearance, the margin and GOVERN_STOP_M: S with both still), else None."""
    d = ctx.person_distance(np.asarray(p_goal_xy, dtype=float)[:2])
    return d if d < governed_rest_m(ctx, margin_m) else None


def governed_velocity(ctx: MissionContext, v_world: np.ndarray, margin_m: float) -> np.ndarray:
    """`v_world` with its closing speed on the nearest person cut to `closing_speed_cap_m_s`: speed and
    separation monitoring's speed reduction. Moving past or away from them is left alone."""
    cap = closing_speed_cap_m_s(ctx, margin_m)
    if cap is None:
        return v_world
    u, v_max = cap
    v = np.asarray(v_world, dtype=float)
    closing = float(np.dot(v[:2], u))
    if closing <= v_max:
        return v_world
    out = v.copy()
    out[:2] -= (closing - v_max) * u
    return out


FOOTPRINT_HORIZON_S = 3.0  # predict a walk at most this far ahead: people seldom hold a line longer
# A walk, for the footprint, the back-off's speed and keeping the camera on the person: at least this fast
# over at least WALKING_VIEWS views spanning WALKING_SPAN_S. The track's speed past its deadband (0.2 m/s)
# also reads the jitter of a pose seen from a moving drone: in fault-free seeds 0-2, 0.47 m/s from 3 views
# over 0.4 s, 0.37 m/s from 4 over 0.6 s.
WALKING_M_S = 0.45
WALKING_VIEWS = 5
WALKING_SPAN_S = 0.5
FOOTPRINT_STEP_S = 0.25


def predicted_footprint(ctx: MissionContext, horizon_s: float) -> np.ndarray | None:
    """(n, 2) where the walking people will be over the next `horizon_s` (capped at FOOTPRINT_HORIZON_S):
    each one's position plus their filtered track's velocity times t (the nearest person's last). None
    while everyone stands or no one is known."""
    horizon_s = min(max(horizon_s, 0.0), FOOTPRINT_HORIZON_S)
    ts = np.arange(0.0, horizon_s + 1e-9, FOOTPRINT_STEP_S)
    nearest = ctx.nearest_person()
    walks = []
    for person in sorted(ctx.beliefs.wm.people, key=lambda p: p is nearest):
        where = ctx.person_xy_nearest(person=person)
        if where is not None and walking(ctx, person):
            v_xy = np.asarray(person.v_xy, dtype=float)
            walks.append(np.asarray(where, dtype=float)[None, :] + ts[:, None] * v_xy[None, :])
    return np.vstack(walks) if walks else None


def walking(ctx: MissionContext, person: PersonEstimate | None = None) -> bool:
    """Whether the person's (default: the nearest person's) filtered track reads a walk (WALKING_M_S or
    faster, over enough views)."""
    person = ctx.nearest_person() if person is None else person
    if person is None or float(np.linalg.norm(person.v_xy)) < WALKING_M_S:
        return False
    track = person.track
    return len(track) >= WALKING_VIEWS and track[-1][0] - track[0][0] >= WALKING_SPAN_S


CLOSING_WINDOW_S = 0.6
CLOSING_MIN_M = 0.1  # a standing person sways 2-4 cm


def closing_in(ctx: MissionContext, person: PersonEstimate | None = None) -> bool:
    """Whether the person's own position came CLOSING_MIN_M nearer the drone over their views of the last
    CLOSING_WINDOW_S: a walk at it, read from two views, where `walking` needs five in half a second
    (frames dropped at the handover left a walker unread until 0.2 m away: seed 66)."""
    person = ctx.nearest_person() if person is None else person
    if person is None or len(person.track) < 2:
        return False
    t_last, p_last = person.track[-1]
    recent = [p for t, p in person.track if t_last - t <= CLOSING_WINDOW_S]
    to_drone = ctx.p[:2] - p_last
    d = float(np.hypot(*to_drone))
    return d > 1e-6 and float(np.dot(p_last - recent[0], to_drone / d)) >= CLOSING_MIN_M


def comes_on(ctx: MissionContext, person: PersonEstimate | None = None) -> bool:
    """Whether the person (default: the nearest) walks at the drone: the track reads a walk (`walking`) or
    their own position came nearer it over the last views (`closing_in`)."""
    return walking(ctx, person) or closing_in(ctx, person)


# An unseen walk is kept clear of until a view finds the person, or for this long without one: the drone
# looked for them meanwhile (BackOff faces the walk), and a walk not found there by then did not go on.
UNSEEN_WALK_FORGET_S = 8.0


# A walk, for the unseen walk's heading: the last WALK_HEADING_STEPS steps between views each went on along
# it by WALK_HEADING_STEP_M or more, WALK_HEADING_MIN_M in all. A standing person's views jitter 2-4 cm, a
# half-seen torso's ~0.1 m at once: neither goes on step after step (seed 7743's walker: 5-7 cm a step).
WALK_HEADING_STEPS = 3
WALK_HEADING_STEP_M = 0.02
WALK_HEADING_MIN_M = 0.15


def walk_heading(person: PersonEstimate) -> np.ndarray | None:
    """(2,) unit vector of the way the person's last views walked: their last half second's slope
    (`v_recent_xy`, past the deadband), where each of the last WALK_HEADING_STEPS steps between views went on
    along it (WALK_HEADING_STEP_M, WALK_HEADING_MIN_M in all); None for someone who stands or sways. Read from
    the views alone, so a walk that just began counts where `walking` (the 1 s slope over five views) does
    not yet (seed 7743: four views of a 0.89 m/s walk, a 1 s slope under 0.3 m/s)."""
    v = person.v_recent_xy
    speed = float(np.hypot(*v))
    if speed <= 0.0 or len(person.track) <= WALK_HEADING_STEPS:
        return None
    u = v / speed
    last = [p for _, p in person.track[-(WALK_HEADING_STEPS + 1):]]
    steps = [float(np.dot(b - a, u)) for a, b in zip(last, last[1:], strict=False)]
    return u if min(steps) >= WALK_HEADING_STEP_M and sum(steps) >= WALK_HEADING_MIN_M else None


def unseen_walk(person: PersonEstimate, t: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(start, end) of the line a person last seen walking may have walked along since, unseen: from
    their last view on along their heading (`walk_heading`) at ISO_WALKING_M_S, for the time beyond S's
    window on a view (MAX_OBSERVATION_AGE_S: within it, S's own terms and U cover the walk) and up to
    FOOTPRINT_HORIZON_S unseen in all. None while a view is that recent, for someone who stood, and after
    UNSEEN_WALK_FORGET_S. Without it a walker who left the view was kept clear of where they had last been
    seen, however long ago (seed 7743: read coming at the drone, then unseen as it turned to the table;
    they stopped 0.75 m from it and the rotor struck them as it lifted the cup)."""
    if person.last_xy is None or t - person.last_t < MAX_OBSERVATION_AGE_S:
        return None
    # A view of only their limbs by the track (at the handover) shows them there too (`seen_t`).
    age_s = t - person.seen_t
    if not MAX_OBSERVATION_AGE_S <= age_s <= UNSEEN_WALK_FORGET_S:
        return None
    u = walk_heading(person)
    if u is None:
        return None
    walked_m = ISO_WALKING_M_S * (min(age_s, FOOTPRINT_HORIZON_S) - MAX_OBSERVATION_AGE_S)
    start = np.asarray(person.last_xy, dtype=float)
    return start, start + u * walked_m


def nearest_on_segment(p_xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(2,) the point of the segment a-b nearest `p_xy`."""
    ab = b - a
    s = float(np.clip(np.dot(p_xy - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return a + s * ab


def footprint_gap_m(footprint_xy: np.ndarray, path_xy: np.ndarray) -> float:
    """Least distance (m) between the footprint's points and the polyline `path_xy` (n, 2)."""
    path_xy = np.asarray(path_xy, dtype=float)
    if len(path_xy) == 1:
        return float(np.min(np.linalg.norm(footprint_xy - path_xy[0], axis=1)))
    a, b = path_xy[:-1], path_xy[1:]  # segments (m, 2)
    ab = b - a
    len2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    q = footprint_xy[:, None, :]  # (n, 1, 2)
    s = np.clip(((q - a[None]) * ab[None]).sum(axis=2) / len2[None], 0.0, 1.0)
    closest = a[None] + s[..., None] * ab[None]
    return float(np.min(np.linalg.norm(q - closest, axis=2)))
