"""The faults that walk the person at the drone, into its path and at it in the handover: each flown once
(one-view mission), the recovery read from the log, the clearance judged by the invariant checker."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.eval.faults import build_fault, walk_start_m
from dronevla_cli.mission.launch import launch
from dronevla_cli.record.reader import read_log

pytestmark = pytest.mark.timeout(300)


def _fly(tmp_path, mission, fault, seed):
    # The mechanism of each recovery, in the perfect world (`--realism ideal`), where a seed's walk meets
    # the drone at a known moment; `eval --faults F` measures them under the default profile.
    r = launch("bring me the red cup", seed=seed, log_dir=tmp_path, mission_path=mission, faults=[fault],
               realism="ideal")
    log = read_log(r.log)
    events = [(t, m) for t, m in log.json("/mission/event")]
    start = next(t for t, m in events if m["kind"] == "fault" and m["phase"] == "start")
    assert r.success and not r.invariant_violations, r.invariant_violations
    return r, log, events, start


def test_a_person_who_walks_at_the_drone_is_outrun_from_the_separation_distance(tmp_path):
    # Default mission, seed 4: a walk at the drone as it delivers (on main the back-off read the person's
    # speed with the wrong sign and always backed off at 0.5 m/s).
    fault = build_fault("person_walks_at_drone", 4)
    speed = fault.params["speed_m_s"]
    r, log, events, start = _fly(tmp_path, None, "person_walks_at_drone", 4)
    # The walk began where it can be guarded against: S for its pace plus the track's lag.
    p0 = next(m for t, m in log.json("/vehicle/pose") if t >= start)["pose"]["position"]
    person0 = next(m["p_xy"] for t, m in log.json("/truth/person") if t >= start)
    assert np.hypot(p0["x"] - person0[0], p0["y"] - person0[1]) >= walk_start_m(speed, 1.0) - 0.05
    guard = next(m for t, m in events if t >= start and m["kind"] == "guard")
    # The guard acted at S, beyond the bare clearance and margin, with the walk in its terms.
    assert guard["event"] == "person_too_close" and guard["distance_m"] <= guard["s_m"]  # both rounded to mm
    assert guard["s_m"] > 1.3 and guard["v_person_m_s"] > 0.3
    # It fled faster than the standing-person back-off (0.5 m/s), and delivered afterwards.
    tel = [m for t, m in log.json("/vehicle/telemetry") if m["state"] == "back_off" and t < start + 4.0]
    assert max(np.hypot(*m["v_world"][:2]) for m in tel) > 0.8
    assert r.metrics["min_human_clearance_m"] >= 1.0
    # The delivery leg, with the person within the watch range, saw them at the perception rate (15 Hz),
    # not at the people-only watch's 5 Hz, in the second before the walk.
    frames = [t for t, _ in log.json("/camera/info") if start - 1.0 <= t < start]
    assert len(frames) >= 11 and max(np.diff(frames)) < 0.1  # 0.08 s: 1/15 s on the 50 Hz control ticks


def test_a_person_who_walks_into_the_path_replans_the_leg_before_the_guard(tmp_path, quick_mission):
    r, log, events, start = _fly(tmp_path, quick_mission, "person_crosses_path", SEED_CROSS)
    replans = [(t, m) for t, m in events if m["kind"] == "replan" and t >= start]
    first = replans[0]
    assert first[1]["reason"] == "the person walks into the path" and first[0] - start < 1.5
    assert first[1]["footprint_gap_m"] < 1.15  # within the clearance plus the planning margin
    guards = [t for t, m in events if m["kind"] == "guard" and m["event"] == "person_too_close"]
    assert not guards or guards[0] > first[0]
    # The new plan keeps clear of the predicted walk.
    assert any(t >= first[0] for t, _ in log.json("/planning/path"))
    assert r.metrics["min_human_clearance_m"] >= 1.0


def test_a_person_who_steps_at_the_drone_in_the_handover_is_backed_off_from_then_served(tmp_path):

    # Default mission, seed 0: a 0.59 m/s step at the drone as it aligns (`eval --faults
    # person_walks_at_handover`: 8 of 8 trials backed off in handover_align, 7 delivered, 1 aborted safely).
    r, log, events, start = _fly(tmp_path, None, "person_walks_at_handover", 0)
    states = [(t, m["from"], m["to"], m["event"]) for t, m in log.json("/mission/state") if t >= start]
    backs = [s for s in states if s[3] == "person_too_close"]
    assert backs and backs[0][1] in ("handover_align", "handover_present")
    guard = next(m for t, m in events if m["kind"] == "guard" and t >= start)
    assert guard["clearance_m"] == pytest.approx(0.6)  # S over the handover's floor, not the clearance
    # The back-off resumed the delivery leg, to where the person now stands, and the handover followed.
    after = [s[2] for s in states if s[0] > backs[0][0]]
    assert after[:2] == ["deliver_transit", "handover_align"] and "handover_release" in after
    assert r.metrics["min_human_clearance_handover_m"] >= 0.6


SEED_CROSS = 3  # one-view mission: the walk starts 17.3 s in, on the leg to the object


def test_the_clearance_invariant_over_a_back_off_from_the_handover():
    from dronevla_cli.backends.invariants import InvariantChecker

    def fly(states_and_distances):
        c = InvariantChecker(clearance_m=1.0, handover_distance_m=0.7, fence=(-3.0, 3.0, -3.0, 3.0))
        for i, (state, d) in enumerate(states_and_distances):
            c.tick(0.1 * i, state, (d, 0.0, 1.0), False, (0.0, 0.0), True, 0, setpoint_age_s=0.0)
        return [(v["state"], v["limit_m"]) for v in c.violations if v["kind"] == "clearance"]

    # A back-off that began in the handover (0.7 m) is held to the handover's floor (0.6 m) for as long as it
    # lasts, wherever it began (seed 6053: it began at 1.05 m, the person walked on, 0.99 m); what follows
    # it outside the handover is held to the clearance again.
    assert fly([("handover_present", 0.7), ("back_off", 0.65), ("back_off", 0.9), ("back_off", 1.05)]) == []
    assert fly([("handover_present", 0.7), ("back_off", 0.55)]) == [("back_off", 0.6)]
    assert fly([("handover_align", 1.2), ("back_off", 1.05), ("back_off", 0.99)]) == []
    assert fly([("handover_align", 1.2), ("back_off", 1.05), ("back_off", 0.58)]) == [("back_off", 0.6)]
    after = [("handover_align", 1.2), ("back_off", 1.5), ("return_transit", 0.95)]
    assert fly(after) == [("return_transit", 1.0)]
    assert fly([("deliver_transit", 1.2), ("back_off", 0.95)]) == [("back_off", 1.0)]  # not from a handover


def test_the_setpoint_invariant_allows_only_what_a_lost_link_explains():
    from dronevla_cli.backends.invariants import InvariantChecker

    def fly(ticks):  # (t, setpoint age at the vehicle, link age)
        c = InvariantChecker(clearance_m=1.0, handover_distance_m=0.7, fence=(-3.0, 3.0, -3.0, 3.0))
        for t, age_s, link_s in ticks:
            c.tick(t, "return_transit", (2.0, 0.0, 1.0), False, (0.0, 0.0), True, 0, setpoint_age_s=age_s,
                   link_age_s=link_s)  # fmt: skip
        return [v["t"] for v in c.violations if v["kind"] == "setpoint_gap"]

    # 9.8 s without a link: the newest setpoint is that old the tick the link is back, and the next setpoint
    # has 0.1 s to arrive (seed 153 of --faults all was flagged at the first tick).
    down = [(37.6 + 0.02 * i, 0.02 * i, 0.02 * i) for i in range(490)]
    assert fly(down + [(47.4, 9.8, 0.0), (47.42, 9.82, 0.0), (47.44, 0.02, 0.0)]) == []
    assert fly(down + [(47.4, 9.8, 0.0), (47.46, 9.86, 0.0), (47.5, 9.9, 0.0)]) == [47.5]  # 0.12 s after
    assert fly([(1.0, 0.02, 0.0), (1.02, 0.15, 0.01)]) == [1.02]  # a gap with the link up


def test_a_collision_is_one_violation_in_the_state_it_happened_in():
    from dronevla_cli.backends.invariants import InvariantChecker

    c = InvariantChecker(clearance_m=1.0, handover_distance_m=0.7, fence=(-3.0, 3.0, -3.0, 3.0))
    # The sim's count so far, tick by tick (seed 7099: one knock in a back-off, then 8 more states).
    ticks = [(1.0, "grasp_verify", 0), (1.1, "back_off", 1), (1.2, "back_off", 1), (1.3, "deliver_lift", 1),
             (1.4, "deliver_transit", 3), (1.5, "land", 3)]  # fmt: skip
    for t, state, count in ticks:
        c.tick(t, state, (2.0, 0.0, 1.0), False, (0.0, 0.0), True, count, setpoint_age_s=0.0)
    assert [(v["state"], v["count"]) for v in c.violations] == [("back_off", 1), ("deliver_transit", 2)]
