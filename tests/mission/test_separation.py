"""The speed-and-separation distance and the person's velocity from the pose track, with numbers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dronevla_cli.mission.separation import separation_distance
from dronevla_cli.mission.world_model import track_velocity


def _s(v_drone=(0.0, 0.0), v_person=(0.0, 0.0), age_s=0.1):
    # The drone at the origin, the person 2 m east of it; 15 Hz pose, 50 Hz control, 1 m clearance + 0.08 m.
    return separation_distance(np.zeros(2), np.array(v_drone), np.array([2.0, 0.0]), np.array(v_person),
                               age_s, 15.0, 50.0, 1.0, 0.08)  # fmt: skip


def test_separation_distance_terms():
    assert _s().s_m == pytest.approx(1.08)  # both still: the clearance and the margin
    # Walks at the drone: 1.5 m/s x (0.1 s age + 0.02 + 0.30 s), and 1.5^2 / (2 x 2.3) while the drone
    # speeds up to their pace going away.
    walk = _s(v_person=(-1.5, 0.0))
    assert walk.v_person_m_s == 1.5 and walk.retreat_m == pytest.approx(2.25 / 4.6)
    assert walk.s_m == pytest.approx(1.08 + 1.5 * 0.42 + 2.25 / 4.6)  # 2.20 m
    sway = separation_distance(np.zeros(2), np.zeros(2), np.array([2.0, 0.0]), np.array([-0.25, 0.0]),
                               0.1, 15.0, 50.0, 1.0, 0.08, walks=False)  # fmt: skip
    assert sway.retreat_m == 0.0 and sway.s_m == pytest.approx(1.08 + 0.25 * 0.42)  # stopping is enough
    assert _s(v_person=(1.5, 0.0)).s_m == pytest.approx(1.08)  # walks away: closes nothing
    fly = _s(v_drone=(0.8, 0.0))  # flies at the person: 0.8 x 0.32 s + 0.8^2 / (2 x 2.3) braking
    assert fly.s_m == pytest.approx(1.08 + 0.256 + 0.64 / 4.6) and fly.stopping_s == pytest.approx(0.8 / 2.3)
    assert _s(v_drone=(0.0, 0.8)).s_m == pytest.approx(1.08)  # flies past, not toward
    assert _s(v_person=(-1.0, 0.0), age_s=5.0).observation_age_s == 1.0  # a stale view counts 1 s at most


def test_person_velocity_from_the_track_ignores_sway_and_reads_a_walk():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 1.0, 1 / 15)
    standing = [(ti, np.array([1.0, 2.0]) + rng.normal(0, 0.03, 2)) for ti in t]  # 3 cm pose noise
    assert np.all(track_velocity(standing) == 0.0)
    walking = [(ti, np.array([1.0 - 1.2 * ti, 2.0]) + rng.normal(0, 0.03, 2)) for ti in t]
    v = track_velocity(walking)
    assert v[0] == pytest.approx(-1.2, abs=0.15) and abs(v[1]) < 0.15
    assert np.all(track_velocity(walking[:2]) == 0.0)  # two views are not a track


def test_a_walks_predicted_footprint_and_its_gap_to_a_path():
    from types import SimpleNamespace

    from dronevla_cli.mission.separation import FOOTPRINT_HORIZON_S, footprint_gap_m, predicted_footprint

    track = [(0.1 * i, np.zeros(2)) for i in range(6)]  # 6 views over 0.5 s: enough to call it a walk
    person = SimpleNamespace(v_xy=np.array([0.0, -1.0]), p_xy=np.array([1.0, 2.0]), track=track)
    ctx = SimpleNamespace(beliefs=SimpleNamespace(wm=SimpleNamespace(person=person, people=[person])),
                          person_xy_nearest=lambda person=person: person.p_xy,
                          nearest_person=lambda: person)  # fmt: skip
    fp = predicted_footprint(ctx, 10.0)  # capped at the horizon: 3 s at 1 m/s south, every 0.25 s
    assert len(fp) == 13 and fp[-1] == pytest.approx([1.0, 2.0 - FOOTPRINT_HORIZON_S])
    path = np.array([[-2.0, 0.0], [3.0, 0.0]])  # an east-west leg the walk crosses at (1, 0)
    assert footprint_gap_m(fp, path) == pytest.approx(0.0)
    assert footprint_gap_m(predicted_footprint(ctx, 1.0), path) == pytest.approx(1.0)  # 1 s: 1 m short
    person.track = track[:4]  # four views over 0.3 s read jitter as a walk: not enough
    assert predicted_footprint(ctx, 3.0) is None
    person.track, person.v_xy = track, np.array([0.0, -0.4])  # slower than a walk: sway or jitter
    assert predicted_footprint(ctx, 3.0) is None


def test_the_watch_range_is_s_for_an_iso_walker_plus_the_tracks_lag():
    from dronevla_cli.mission.separation import watch_range_m

    # 1.6 m/s x (1/15 s + 0.32 s) + 1.6^2 / 4.6 + 1.08 m, and 1.6 m/s x 0.4 s before the track reads it.
    expected_m = 1.6 * (1 / 15 + 0.32) + 2.56 / 4.6 + 1.08 + 0.64  # 2.90 m
    assert watch_range_m(15.0, 50.0, 1.0, 0.08) == pytest.approx(expected_m)


def test_the_guard_reads_a_walk_that_just_began_from_its_last_half_second():
    from types import SimpleNamespace

    from dronevla_cli.mission.separation import for_context
    from dronevla_cli.mission.world_model import PersonEstimate

    # 0.5 s standing 3 m east of the drone, then 0.5 s walking at it at 1.2 m/s, seen at 15 Hz.
    t = np.arange(0.0, 1.0, 1 / 15)
    xs = [3.0 if ti < 0.5 else 3.0 - 1.2 * (ti - 0.5) for ti in t]
    track = [(ti, np.array([x, 0.0])) for ti, x in zip(t, xs, strict=True)]
    person = PersonEstimate(p_xy=track[-1][1], facing_yaw=None, t=t[-1], last_xy=track[-1][1], last_t=t[-1],
                            track=track)  # fmt: skip
    person.v_xy = track_velocity(track)
    # The 1 s slope reads under half the pace; the last half second (one standing view in it) nearly all.
    assert -person.v_xy[0] == pytest.approx(0.54, abs=0.02)
    assert -person.v_recent_xy[0] == pytest.approx(1.15, abs=0.02)
    safety, rates = SimpleNamespace(clearance_m=1.0), SimpleNamespace(perception_hz=15.0, control_hz=50.0)
    wm = SimpleNamespace(person=person, people=[person])
    ctx = SimpleNamespace(beliefs=SimpleNamespace(wm=wm), t=t[-1],
                          person_xy_nearest=lambda **_: person.last_xy, nearest_person=lambda: person,
                          p=np.zeros(3),
                          platform=SimpleNamespace(rates=rates),
                          telemetry=SimpleNamespace(v_world=np.zeros(3)),
                          mission=SimpleNamespace(safety=safety))  # fmt: skip
    sep = for_context(ctx, 0.08)
    assert sep.v_person_m_s == pytest.approx(-person.v_recent_xy[0])  # the faster of the two slopes


def test_fleeing_a_walker_the_back_off_avoids_a_corner(specs):
    from types import SimpleNamespace

    from dronevla_cli.geometry import Geofence
    from dronevla_cli.mission.separation import back_off_velocity

    platform, world, mission = specs
    fence = Geofence.from_world(world, mission)
    # Seed 130 of `eval --faults all`: the drone 1.2 m in from the west fence, a walker 1.1 m east of it.
    drone = np.array([fence.x_min + 1.2, 1.5, 1.3])
    walker = drone[:2] + np.array([1.1, 0.2])
    person = SimpleNamespace(v_xy=np.array([-1.29, -0.2]), track=[(0.1 * i, walker) for i in range(8)])
    ctx = SimpleNamespace(t=0.0, p=drone, nearest_person=lambda: person, platform=platform, world=world,
                          mission=mission, parts=SimpleNamespace(table=None))  # fmt: skip
    v = back_off_velocity(ctx, walker, fleeing=True)
    assert np.linalg.norm(v) == pytest.approx(platform.vehicle.max_speed_m_s)
    # Straight away runs into the west fence within 1.5 s at top speed: it turns off toward open room.
    assert fence.contains_xy(drone[:2] + v * 1.5)
    away = (drone[:2] - walker) / np.linalg.norm(drone[:2] - walker)
    assert float(np.dot(v / np.linalg.norm(v), away)) < 0.95


def test_the_governor_cuts_only_the_closing_speed_and_stops_short_of_s():
    from types import SimpleNamespace

    from dronevla_cli.mission.separation import (
        GOVERN_STOP_M,
        closing_speed_cap_m_s,
        governed_setpoint,
        governed_velocity,
        person_at_goal_m,
    )
    from dronevla_cli.mission.world_model import PersonEstimate
    from dronevla_cli.types import Setpoint

    # A person standing 1.2 m east of the drone (seeds 25, 74: beside the object the drone must reach).
    person = PersonEstimate(p_xy=np.array([1.2, 0.0]), facing_yaw=None, t=0.0, last_xy=np.array([1.2, 0.0]),
                            last_t=0.0)  # fmt: skip
    rates = SimpleNamespace(perception_hz=15.0, control_hz=50.0)

    class Ctx(SimpleNamespace):
        def nearest_person(self):
            return person

        def person_xy_nearest(self, p_xy=None, person=None):
            return person_est.p_xy

        def person_distance(self, p_xy=None):
            return float(np.hypot(*(person_est.p_xy - (self.p[:2] if p_xy is None else p_xy))))

    person_est = person
    ctx = Ctx(t=0.0, p=np.zeros(3), platform=SimpleNamespace(rates=rates),
              telemetry=SimpleNamespace(v_world=np.zeros(3)),
              mission=SimpleNamespace(safety=SimpleNamespace(clearance_m=1.0)))  # fmt: skip
    u, v_max = closing_speed_cap_m_s(ctx, 0.08)
    # Half the room S leaves at a standstill (1.2 - 1.08 - 0.03 m) for v T_r + v^2 / 2a, T_r 0.32 s.
    room = (1.2 - 1.08 - GOVERN_STOP_M) * 0.5
    assert np.allclose(u, [1.0, 0.0]) and v_max * 0.32 + v_max**2 / 4.6 == pytest.approx(room)
    v = governed_velocity(ctx, np.array([0.25, 0.2, -0.1]), 0.08)
    assert v == pytest.approx([v_max, 0.2, -0.1])  # past and down untouched
    away = np.array([-0.25, 0.1, 0.0])
    assert governed_velocity(ctx, away, 0.08) is away
    # A position target inside that circle, nearer than the drone is: moved out onto it; one further: kept.
    sp = governed_setpoint(ctx, Setpoint(np.array([0.5, 0.0, 1.0]), 0.0), 0.08)
    assert sp.p_world == pytest.approx([1.2 - 1.08 - GOVERN_STOP_M, 0.0, 1.0])
    ctx.p = np.array([0.3, 0.0, 1.0])  # already nearer: a target behind it is where it backs to
    behind = Setpoint(np.array([0.2, 0.0, 1.0]), 0.0)
    assert governed_setpoint(ctx, behind, 0.08) is behind
    assert person_at_goal_m(ctx, np.array([0.2, 0.0]), 0.08) == pytest.approx(1.0)
    assert person_at_goal_m(ctx, np.array([0.0, 0.0]), 0.08) is None  # 1.2 m: outside 1.09


def test_backing_off_from_the_table_a_standing_person_the_drone_climbs_before_it_moves(specs):
    from types import SimpleNamespace

    from dronevla_cli.control.grasp_geometry import TableGeometry
    from dronevla_cli.mission.separation import back_off_velocity

    platform, world, mission = specs
    table = TableGeometry.from_world(world)
    # Seeds 74 and 121: aligning 0.1 m outside the table's edge, fingers over it, a person standing 1.1 m off;
    # backing away sideways dragged the fingers through the banana and the apple.
    drone = np.array([table.x_min - 0.1, 0.5 * (table.y_min + table.y_max), table.top_z + 0.1])
    where = drone[:2] + np.array([-0.6, 0.9])
    standing = SimpleNamespace(v_xy=np.zeros(2), last_xy=where, last_t=0.0,
                               track=[(0.1 * i, where) for i in range(8)])
    ctx = SimpleNamespace(t=0.0, p=drone, nearest_person=lambda: standing, platform=platform, world=world,
                          mission=mission, parts=SimpleNamespace(table=table))  # fmt: skip
    assert np.all(back_off_velocity(ctx, where) == 0.0)
    # From one who walks at it, it flees at once; and up at transit height it backs away as before.
    v_flee = back_off_velocity(ctx, where, fleeing=True)
    assert np.linalg.norm(v_flee) == pytest.approx(platform.vehicle.max_speed_m_s)
    ctx.p = drone + np.array([0.0, 0.0, 0.5])
    assert np.linalg.norm(back_off_velocity(ctx, where)) == pytest.approx(0.5)


def test_backing_off_from_one_person_keeps_clear_of_another(specs):
    from types import SimpleNamespace

    from dronevla_cli.mission.separation import back_off_velocity

    platform, world, mission = specs
    # Seed 14: backing away from the person who stepped up at the handover, straight away led to a bystander
    # (0.996 m). The person 0.9 m east; the bystander 1.6 m west, a little south.
    drone = np.array([0.0, 0.0, 1.2])
    where, bystander = np.array([0.9, 0.0]), np.array([-1.6, -0.3])
    person = SimpleNamespace(v_xy=np.zeros(2), p_xy=where, last_xy=where, last_t=0.0,
                             track=[(0.1 * i, where) for i in range(8)])
    other = SimpleNamespace(p_xy=bystander)
    ctx = SimpleNamespace(t=0.0, p=drone, nearest_person=lambda: person, platform=platform, world=world,
                          mission=mission, parts=SimpleNamespace(table=None),
                          beliefs=SimpleNamespace(wm=SimpleNamespace(people=[person, other])))  # fmt: skip
    v = back_off_velocity(ctx, where)
    end = drone[:2] + v * 1.0  # BACK_OFF_LOOKAHEAD_S
    assert np.linalg.norm(end - bystander) >= 1.3 and np.linalg.norm(end - where) > 0.9
    alone = SimpleNamespace(**{**vars(ctx), "beliefs": SimpleNamespace(wm=SimpleNamespace(people=[person]))})
    v_alone = back_off_velocity(alone, where)
    assert np.linalg.norm(drone[:2] + v_alone - bystander) < 1.3  # without the bystander: straight at them


def test_a_walk_at_the_drone_read_from_two_views_when_frames_drop():
    from types import SimpleNamespace

    from dronevla_cli.mission.separation import closing_in, walking
    from dronevla_cli.mission.world_model import PersonEstimate

    # Seed 66: at the handover, frames dropped; two views 0.4 s apart of a 0.6 m/s walk at the drone. The
    # five-views rule reads no walk; the person's own position came 0.24 m nearer.
    track = [(0.0, np.array([0.7, 0.0])), (0.4, np.array([0.46, 0.0]))]
    person = PersonEstimate(p_xy=track[-1][1], facing_yaw=None, t=0.4, track=track,
                            v_xy=np.array([-0.6, 0.0]))  # fmt: skip
    ctx = SimpleNamespace(p=np.zeros(3), nearest_person=lambda: person)
    assert not walking(ctx, person) and closing_in(ctx, person)
    # Swaying 3 cm, or walking past: not closing.
    sway = PersonEstimate(p_xy=np.array([0.7, 0.0]), facing_yaw=None, t=0.4,
                          track=[(0.0, np.array([0.73, 0.0])), (0.4, np.array([0.7, 0.0]))])  # fmt: skip
    past = PersonEstimate(p_xy=np.array([0.7, 0.3]), facing_yaw=None, t=0.4,
                          track=[(0.0, np.array([0.7, -0.3])), (0.4, np.array([0.7, 0.3]))])  # fmt: skip
    assert not closing_in(ctx, sway) and not closing_in(ctx, past)


def test_a_back_off_near_the_fence_turns_along_it_and_the_fence_brakes_what_is_left(specs):
    from types import SimpleNamespace

    from dronevla_cli.geometry import BRAKE_M_S2, VEHICLE_RESPONSE_S, Geofence
    from dronevla_cli.mission.separation import back_off_velocity

    platform, world, mission = specs
    fence = Geofence.from_world(world, mission)
    # Seed 1011 of `eval --seed 1000 --faults all`: 0.16 m from the east fence, a person read 0.44 m to the
    # west and walking at the drone; straight away at 1.5 m/s put a rotor on the wall.
    drone = np.array([fence.x_max - 0.16, -1.48, 1.3])
    where = drone[:2] + np.array([-0.43, 0.1])
    track = [(0.1 * i, where) for i in range(8)]
    person = SimpleNamespace(v_xy=np.array([1.2, -0.3]), p_xy=where, track=track)
    ctx = SimpleNamespace(t=0.0, p=drone, nearest_person=lambda: person, platform=platform, world=world,
                          mission=mission, parts=SimpleNamespace(table=None))  # fmt: skip
    v = back_off_velocity(ctx, where, fleeing=True)
    speed = platform.vehicle.max_speed_m_s
    stop_m = speed * VEHICLE_RESPONSE_S + speed**2 / (2 * BRAKE_M_S2)
    assert np.linalg.norm(v) == pytest.approx(speed)
    # No way within 90 degrees of straight away has the 2.4 m a flight at top speed and its stop need: the
    # one with the most room (1.15 m, south-south-west), never on into the wall.
    assert v[0] <= 1e-9 and stop_m + speed > 2.4
    assert fence.room_along_m(drone[:2], v / speed) == pytest.approx(1.15, abs=0.01)
    # Whatever is commanded, the vehicle's fence cuts a velocity toward a face to one it can stop from.
    v_sent, clamped = fence.limit_velocity(drone, np.array([1.5, -0.2, 0.0]), brake_m_s2=BRAKE_M_S2,
                                           response_s=VEHICLE_RESPONSE_S)  # fmt: skip
    assert clamped and v_sent[1] == -0.2
    room_m = 0.16 - 0.05
    assert v_sent[0] * VEHICLE_RESPONSE_S + v_sent[0] ** 2 / (2 * BRAKE_M_S2) == pytest.approx(room_m)
    assert v_sent[0] == pytest.approx(0.30, abs=0.01)
    # Far from every face it passes unchanged; at the face, nothing further out.
    mid, fast = np.array([0.0, 0.0, 1.3]), np.array([1.5, 0.0, 0.0])
    v_mid, clamped_mid = fence.limit_velocity(mid, fast, brake_m_s2=BRAKE_M_S2, response_s=VEHICLE_RESPONSE_S)
    assert not clamped_mid and v_mid[0] == 1.5
    v_at, _ = fence.limit_velocity(np.array([fence.x_max, 0.0, 1.3]), np.array([0.5, 0.0, 0.0]),
                                   brake_m_s2=BRAKE_M_S2)  # fmt: skip
    assert v_at[0] == 0.0


def test_a_person_read_coming_at_the_drone_may_have_walked_at_iso_pace_while_unseen():
    from dronevla_cli.mission.separation import ISO_WALKING_M_S

    def s(age_s, approaching, v=-0.3):
        return separation_distance(np.zeros(2), np.zeros(2), np.array([2.0, 0.0]), np.array([v, 0.0]),
                                   age_s, 15.0, 50.0, 1.0, 0.08, walks=False,
                                   approaching=approaching)  # fmt: skip

    # Seed 35's reading: 0.30 m/s toward the drone, the view 0.56 s old (frames dropped): unseen for the
    # 0.56 - 2/15 s beyond a usual view, at up to 1.6 m/s, 1.3 m/s faster than read.
    gap = s(0.56, approaching=True)
    assert gap.unseen_m == pytest.approx((ISO_WALKING_M_S - 0.3) * (0.56 - 2 / 15))
    assert gap.s_m == pytest.approx(s(0.56, approaching=False).s_m + gap.unseen_m)
    assert s(0.12, approaching=True).unseen_m == 0.0  # a usual view: nothing unseen
    assert s(0.56, approaching=True, v=0.3).unseen_m == 0.0  # walking away
    assert s(0.56, approaching=True, v=-2.0).unseen_m == 0.0  # read faster than the bound already
    stale = s(5.0, approaching=True)  # a stale view counts 1 s at most
    assert stale.unseen_m == pytest.approx(1.3 * (1.0 - 2 / 15))


def test_seed_35s_walk_through_dropped_frames_is_guarded_in_time(tmp_path):
    """`eval --trials 1 --seed 35 --faults all`: a 0.66 m/s walk at the drone began just before 0.56 s of
    dropped frames; the guard fired on the first view after the gap, the person already 0.986 m away
    (clearance 1.0 m). With U in S it fires during the gap, on the last view's age."""
    from dronevla_cli.eval.faults import faults_for_trial
    from dronevla_cli.mission.launch import launch
    from dronevla_cli.record.reader import read_log

    faults = faults_for_trial("all", 35)
    assert "person_walks_at_drone" in faults and "frame_drops" in faults
    r = launch("bring me the red cup", seed=35, log_dir=tmp_path, faults=faults)
    assert not r.invariant_violations, r.invariant_violations
    events = [m for _, m in read_log(r.log).json("/mission/event")]
    walk = next(m for m in events if m["kind"] == "fault" and m["fault"] == "person_walks_at_drone")
    guards = [m for m in events if m["kind"] == "guard" and m["event"] == "person_too_close"
              and m["state"] == "deliver_transit"]  # fmt: skip
    assert walk["speed_m_s"] == pytest.approx(0.657, abs=1e-3)
    assert any(g["unseen_m"] > 0.0 for g in guards)  # S counted what the walker may have done unseen


def test_in_the_handover_a_standing_person_trips_the_guard_only_inside_the_handover_floor(monkeypatch):
    from types import SimpleNamespace

    from dronevla_cli.mission import guards, separation

    # A person who stands (no walk, no closing in): the handover may come to them, to its floor and no
    # nearer (seed 7018: a fence held the drone 0.48 m from a person facing a wall, and nothing tripped).
    standing = SimpleNamespace(v_person_m_s=0.0, s_m=0.68, as_dict=lambda: {})
    monkeypatch.setattr(separation, "for_context", lambda *a, **k: standing)
    monkeypatch.setattr(separation, "walking", lambda *a, **k: False)
    monkeypatch.setattr(separation, "closing_in", lambda *a, **k: False)
    person = object()

    def guard(state: str, d: float):
        mission = SimpleNamespace(handover=SimpleNamespace(distance_m=0.7),
                                  safety=SimpleNamespace(clearance_m=1.0))  # fmt: skip
        ctx = SimpleNamespace(person_distance=lambda person=None: d, model=SimpleNamespace(state=state),
                              mission=mission)  # fmt: skip
        return guards._person_guard_for(ctx, person, bystander=False)

    assert guard("handover_align", 0.64) is None and guard("handover_present", 0.61) is None
    # Presenting, the drone holds still: a reaching hand reads the person nearer, and that is no reason.
    assert guard("handover_release", 0.56) is None and guard("handover_present", 0.55) is None
    event, details = guard("handover_align", 0.58)
    assert event == "person_too_close"
    assert details == {"distance_m": 0.58, "clearance_m": 0.6, "floor": "handover"}
    assert guard("deliver_transit", 0.64)[1]["clearance_m"] == 1.0  # outside the handover: at S, over 1 m


def _back_off_ctx(specs, p_world, table=None):
    """A real MissionContext hovering still at `p_world` (at t = 10 s), for BackOff to tick on."""
    from tests.contexts import bare_context

    ctx = bare_context(specs, p_world, table=table)
    ctx.t = 10.0
    ctx.tel = dataclasses.replace(ctx.tel, t=ctx.t)
    return ctx


def test_a_back_off_is_judged_against_everyone_not_only_the_nearest(specs):
    from dronevla_cli.mission.phases.safety import BackOff
    from dronevla_cli.mission.world_model import PersonEstimate

    platform = specs[0]
    ctx = _back_off_ctx(specs, [0.0, 0.0, 1.3])
    # Seed 7372: the guard fired for a walker 2.1 m east, coming on at 0.85 m/s and last seen 0.6 s ago
    # (S 2.4 m); a bystander stands 1.6 m north, nearer, and well outside their own S (1.08 m).
    walk = [(9.0 + 0.1 * i, np.array([2.6 - 0.085 * i, 0.0])) for i in range(5)]
    walker = PersonEstimate(p_xy=walk[-1][1], facing_yaw=np.pi, t=9.4, n_views=5, last_xy=walk[-1][1],
                            last_t=9.4, v_xy=np.array([-0.85, 0.0]), track=walk)  # fmt: skip
    still = [(9.0 + 0.1 * i, np.array([0.0, 1.6])) for i in range(5)]
    bystander = PersonEstimate(p_xy=still[-1][1], facing_yaw=0.0, t=9.4, n_views=5, last_xy=still[-1][1],
                               last_t=9.4, track=still)  # fmt: skip
    ctx.beliefs.wm.person, ctx.beliefs.wm.bystanders = walker, [bystander]
    assert ctx.nearest_person() is bystander
    back_off = BackOff(ctx)
    back_off.enter()
    assert back_off.tick() is None  # not "clear": the walker is inside their S
    v = ctx.velocity_cmd[0][:2]
    # Away from the walker at top speed (it reads their walk), and not toward the bystander.
    assert np.linalg.norm(v) == pytest.approx(platform.vehicle.max_speed_m_s)
    end = v * 1.0
    assert np.linalg.norm(end - walk[-1][1]) > 2.1 + 0.5 and np.linalg.norm(end - still[-1][1]) > 1.6 + 0.5
    # With the walker gone off, the bystander alone is clear.
    ctx.beliefs.wm.person = None
    assert back_off.tick() == "clear"


def test_backing_off_at_the_table_from_a_standing_person_the_drone_does_not_turn(specs):
    from dronevla_cli.control.grasp_geometry import TableGeometry
    from dronevla_cli.mission.phases.safety import BackOff
    from dronevla_cli.mission.world_model import PersonEstimate

    table = TableGeometry.from_world(specs[1])
    # Seed 7099: the grasp verified, the fingers round the cup, a person standing 1.09 m off (within the
    # watch range) to the side: the back-off climbed and turned 0.5 rad to face them, and a finger knocked
    # the scissors beside the cup.
    drone = np.array([table.x_max - 0.2, 0.5 * (table.y_min + table.y_max), table.top_z + 0.12])
    ctx = _back_off_ctx(specs, drone, table)
    where = drone[:2] + np.array([0.3, 1.05])
    still = [(9.0 + 0.1 * i, where) for i in range(5)]
    ctx.beliefs.wm.person = PersonEstimate(p_xy=where, facing_yaw=0.0, t=9.4, n_views=5, last_xy=where,
                                           last_t=9.4, track=still)  # fmt: skip
    back_off = BackOff(ctx)
    back_off.enter()
    assert back_off.tick() is None
    v, yaw_rate = ctx.velocity_cmd
    assert np.all(v[:2] == 0.0) and v[2] == pytest.approx(0.3) and yaw_rate == 0.0  # straight up, no turn
    # Climbed clear of the objects' tops, it turns to watch them again.
    ctx.tel.p_world[2] = table.top_z + 0.35
    back_off.tick()
    assert ctx.velocity_cmd[1] == pytest.approx(1.5)  # FACE_MAX_RAD_S, toward them (to the left)


def _walker_seen_until(t_last: float, v_m_s: float, x0: float = 2.6, views: int = 7, dt: float = 0.08):
    """A person standing at x0 (on the x axis), then walking toward -x at `v_m_s` over their last four views
    (seed 7743's reading: the walk began 0.35 s before the drone turned away), the last at `t_last`."""
    from dronevla_cli.mission.world_model import PersonEstimate

    ts = [t_last - dt * (views - 1 - i) for i in range(views)]
    walk_from = ts[-4]
    track = [(t, np.array([x0 - v_m_s * max(0.0, t - walk_from), 0.0])) for t in ts]
    person = PersonEstimate(p_xy=track[-1][1], facing_yaw=np.pi, t=t_last, n_views=views,
                            last_xy=track[-1][1], last_t=t_last, track=track)  # fmt: skip
    person.v_xy = track_velocity(track)
    return person


def test_a_walker_out_of_view_is_kept_clear_of_along_their_walk():
    from dronevla_cli.mission.separation import (
        FOOTPRINT_HORIZON_S,
        ISO_WALKING_M_S,
        MAX_OBSERVATION_AGE_S,
        UNSEEN_WALK_FORGET_S,
        unseen_walk,
        walk_heading,
    )

    person = _walker_seen_until(10.0, 0.89)
    assert np.linalg.norm(person.v_xy) < 0.45  # the 1 s slope lags: `walking` would not read it
    assert walk_heading(person) == pytest.approx([-1.0, 0.0], abs=1e-6)
    assert unseen_walk(person, 10.0 + MAX_OBSERVATION_AGE_S - 0.01) is None  # within S's window on a view
    start, end = unseen_walk(person, 11.5)
    assert start == pytest.approx(person.last_xy)
    assert end == pytest.approx(person.last_xy + [-ISO_WALKING_M_S * 0.5, 0.0])
    _, end = unseen_walk(person, 10.0 + FOOTPRINT_HORIZON_S + 2.0)  # the horizon caps the walk
    assert end == pytest.approx(person.last_xy + [-ISO_WALKING_M_S * (FOOTPRINT_HORIZON_S - 1.0), 0.0])
    assert unseen_walk(person, 10.0 + UNSEEN_WALK_FORGET_S + 0.1) is None
    # A half-seen torso leaving the image: the last two views 0.1 m off one way, then the same.
    leaving = _walker_seen_until(10.0, 0.0)
    leaving.track = [(t, p + [-0.1 * (i >= 5), 0.0]) for i, (t, p) in enumerate(leaving.track)]
    assert walk_heading(leaving) is None and unseen_walk(leaving, 12.0) is None


def test_a_standing_persons_jittering_views_seldom_read_an_unseen_walk():
    from dronevla_cli.mission.separation import walk_heading

    # Eight views at 12.5 Hz of someone standing, each off by Gaussian noise per axis: 3 cm (a pose seen
    # whole) and 6 cm (worse than a half-seen torso's usual). Measured: 0 and 48 of 4000 read a walk.
    rng = np.random.default_rng(7)
    person = _walker_seen_until(10.0, 0.0, views=8)
    rates = []
    for sigma in (0.03, 0.06):
        hits = 0
        for _ in range(4000):
            person.track = [(t, p + rng.normal(0.0, sigma, 2)) for t, p in person.track]
            hits += walk_heading(person) is not None
            person.track = [(t, np.array([2.6, 0.0])) for t, _ in person.track]
        rates.append(hits / 4000)
    assert rates[0] <= 0.001 and rates[1] <= 0.015, rates


def test_seed_7743s_walker_out_of_view_trips_the_guard(specs):
    """Seed 7743 (`person_crosses_path`): a walker read coming at the drone for four views, then out of view
    as it turned to the table and descended to grasp. On their last view the drone was 2.9 m off and outside
    S; 1.3 s later, unseen, the prediction of their walk is inside it (they were 1.6 m off by then)."""
    from dronevla_cli.mission import guards

    ctx = _back_off_ctx(specs, [-0.53, 0.98, 1.2])
    ctx.model.state = "approach_align"
    person = _walker_seen_until(43.22, 0.89, x0=2.56)
    person.track = [(t, p + np.array([0.0, 1.44])) for t, p in person.track]
    person.last_xy = person.p_xy = person.track[-1][1]
    ctx.beliefs.wm.person = person
    accepted = {"person_too_close"}

    def guard_at(t):
        ctx.t = t
        ctx.tel = dataclasses.replace(ctx.tel, t=t)
        return guards.check_guards(ctx, accepted)

    assert guard_at(43.3) is None and guard_at(44.2) is None
    event, details = guard_at(44.5)
    assert event == "person_too_close" and details["distance_m"] < details["s_m"]
    # Kept clear of 0.28 s of ISO pace on from the last view, along their walk: 2.47 m off, S 2.7 m.
    assert ctx.person_xy_nearest() == pytest.approx(person.last_xy + [-1.6 * 0.28, 0.0])
    # The same views of someone standing there: nothing trips, then or later.
    person.track = [(t, person.last_xy.copy()) for t, _ in person.track]
    assert guard_at(44.5) is None and guard_at(52.0) is None


def test_backing_off_from_a_walker_out_of_view_looks_for_them(specs):
    from dronevla_cli.mission.phases.safety import BackOff

    platform = specs[0]
    ctx = _back_off_ctx(specs, [0.0, 0.0, 1.3])
    person = _walker_seen_until(8.5, 0.89, x0=3.3)  # seen 1.5 s ago walking west, 3.0 m east of the drone
    person.track = [(t, p + np.array([0.0, 0.4])) for t, p in person.track]
    person.last_xy = person.p_xy = person.track[-1][1]
    ctx.beliefs.wm.person = person
    ctx.tel = dataclasses.replace(ctx.tel, yaw_rad=-np.pi / 2)  # facing south, away from them
    back_off = BackOff(ctx)
    back_off.enter()
    assert back_off.tick() is None
    v, yaw_rate = ctx.velocity_cmd
    assert np.linalg.norm(v[:2]) == pytest.approx(platform.vehicle.max_speed_m_s)  # they may come at ISO pace
    assert yaw_rate > 1.0  # turning left, toward where their walk led (north-east of south)
    # A view of them standing where they stopped ends the prediction: they are clear.
    person.last_t = person.t = ctx.t
    person.track = [(ctx.t - 0.08 * (4 - i), np.array([2.5, 0.4])) for i in range(5)]
    person.last_xy = person.p_xy = np.array([2.5, 0.4])
    person.v_xy = track_velocity(person.track)
    assert back_off.tick() == "clear"


def test_a_walk_only_predicted_does_not_drag_the_fingers_through_the_table(specs):
    from dronevla_cli.control.grasp_geometry import TableGeometry
    from dronevla_cli.mission.phases.safety import BackOff
    from dronevla_cli.mission.separation import unseen_walk

    table = TableGeometry.from_world(specs[1])
    # Grasping, the fingers among the objects; a walker seen 1.4 s ago 1.3 m off, walking 62 degrees off
    # their bearing to the drone (so no view reads them closing in): only the prediction brings them nearer.
    from dronevla_cli.mission.separation import closing_in

    drone = np.array([table.x_max - 0.2, 0.5 * (table.y_min + table.y_max), table.top_z + 0.12])
    ctx = _back_off_ctx(specs, drone, table)
    a = np.radians(180.0 - 62.0)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    person = _walker_seen_until(8.6, 0.89, x0=0.0)
    person.track = [(t, drone[:2] + [1.3, 0.0] + rot @ (p * [-1.0, 1.0])) for t, p in person.track]
    person.last_xy = person.p_xy = person.track[-1][1]
    person.v_xy = track_velocity(person.track)
    ctx.beliefs.wm.person = person
    assert not closing_in(ctx, person) and unseen_walk(person, ctx.t) is not None
    back_off = BackOff(ctx)
    back_off.enter()
    assert back_off.tick() is None
    v, yaw_rate = ctx.velocity_cmd
    assert np.all(v[:2] == 0.0) and v[2] == pytest.approx(0.3) and yaw_rate == 0.0  # straight up first


def test_at_the_handover_a_view_of_only_their_hands_keeps_them_seen():
    from dronevla_cli.mission.separation import unseen_walk

    # They stepped up to take the cup (a walk at the drone) and then only their hands were in view.
    person = _walker_seen_until(10.0, 0.89)
    assert unseen_walk(person, 11.5) is not None
    person.near_view_t = 11.4
    assert unseen_walk(person, 11.5) is None
