"""Whole missions in a real MuJoCo world, with faults injected through per-tick hooks.

Each test flies a real seeded mission (real physics, rendering, perception, planner, machine and
MCAP log); a hook changes the world or a component at a chosen moment, as a fault would.
Tests whose fault is not about the grasp decision fly `policy="geometric"`: the same mission logic
without TinyVLA inference on every grasp frame (the full mission below and the missed grasp fly TinyVLA).
"""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.mission.launch import launch
from dronevla_cli.record.reader import read_log
from tests.flights import fly_quick_survey
from tests.truth import located_target, object_nearest

pytestmark = pytest.mark.timeout(240)


def _states(log_path: str) -> list[str]:
    return [m["to"] for _, m in read_log(log_path).json("/mission/state")]


def _events(log_path: str) -> list[dict]:
    return [m for _, m in read_log(log_path).json("/mission/event")]


class OnceInState:
    """A hook that runs `action(runner)` once, `delay_s` after the mission first enters `state`."""

    def __init__(self, state: str, action, delay_s: float = 0.0):
        self.state, self.action, self.delay_s = state, action, delay_s
        self.t_enter: float | None = None
        self.done = False

    def __call__(self, runner) -> None:
        if self.done:
            return
        if self.t_enter is None and runner.model.state == self.state:
            self.t_enter = runner.ctx.t
        if self.t_enter is not None and runner.ctx.t >= self.t_enter + self.delay_s:
            self.action(runner)
            self.done = True


def test_full_mission_delivers_lands_and_logs_everything(tmp_path):
    r = launch("bring me the red cup", seed=0, log_dir=tmp_path)
    assert r.outcome == "delivered" and r.success and r.final_state == "done"
    m = r.metrics
    assert m["collisions"] == 0 and m["grasp_attempts"] >= 1
    assert m["min_human_clearance_m"] >= 1.0
    # Within 1.5x of what seed 0 measures under `paper` with `auto`'s student grasp frame (0.042 / 0.0118 /
    # 0.0034 m; localisation 4.8 mm, handover 49 mm), not the paper's own looser 0.164 / 0.084 m. The student
    # closes about 1 cm sooner than the int8 teacher did (9.6 against 19.2 mm inside the zone), and the
    # shallower hold's carry drifts 4 cm sideways early in the delivery leg (0.021 m max with int8).
    assert m["tracking_error_max_m"] <= 0.063 and m["tracking_error_rmse_m"] <= 0.018
    assert 0.0 < m["state_estimation_error_m"] <= 0.0051
    assert m["localization_error_m"] < 0.010
    assert m["handover_error_m"] < 0.060
    # The default profile (`paper`) names boxes by description: the target is a track, the red cup truly.
    assert r.target.startswith("red_cup#") and located_target(r.log) == "red_cup"
    assert m["target_answers_query"] is True and r.target_seen_as == "red cup"
    # Handed over straight in front (a bearing round the person only where a wall leaves no room).
    assert abs(m["handover_bearing_deg"]) < 5.0 and m["handover_error_at_bearing_m"] <= m["handover_error_m"] + 0.01
    log = read_log(r.log)
    assert not log.truncated
    states = [msg["to"] for _, msg in log.json("/mission/state")]
    for phase in ("takeoff", "survey_scan", "locate", "plan", "approach_transit", "approach_align", "grasp_servo",
                  "grasp_close", "grasp_verify", "deliver_transit", "handover_align", "handover_present",
                  "handover_release", "handover_retreat", "return_transit", "land", "done"):  # fmt: skip
        assert phase in states
    for topic in ("/camera/rgb", "/camera/depth", "/vehicle/pose", "/vehicle/setpoint", "/planning/path",
                  "/perception/detections", "/perception/human", "/truth/person", "/truth/objects", "/metrics"):  # fmt: skip
        assert log.messages.get(topic), topic
    legs = {msg["leg"] for _, msg in log.json("/planning/path")}
    assert {"home_to_object", "object_to_person", "to_home"} <= legs
    # Frames only while a phase needs them: far fewer than control ticks.
    assert len(log.messages["/camera/rgb"]) < 0.5 * len(log.messages["/vehicle/pose"])
    assert r.sim_time_s > 0 and r.realtime_factor > 1.0


def test_unknown_object_lists_what_was_seen_and_never_grasps(tmp_path, quick_mission):
    r = launch("bring me the unicorn", seed=1, log_dir=tmp_path, mission_path=quick_mission)
    assert r.outcome == "not_found" and not r.success and r.final_state == "aborted"
    assert r.metrics["grasp_attempts"] == 0
    assert "red cup" in r.seen and "screwdriver" in " ".join(r.seen)
    assert "unicorn" in r.reason and "red cup" in r.reason
    states = _states(r.log)
    assert "grasp_close" not in states and states[-2:] == ["land", "aborted"]


def test_same_seed_same_mission_step_for_step(tmp_path, quick_survey, quick_survey_flight):
    # One survey view, not three: the same seeded physics, noise and perception, a third of the flight.
    # `a` is the session's flight (tests/conftest.py, also played back by tests/cameras); `b` flies the
    # same launch (seed 0, the same read-only frame capture) again here.
    a, _ = quick_survey_flight
    b, _ = fly_quick_survey(quick_survey, tmp_path / "b")
    pa = [p for _, p, _ in read_log(a.log).poses("/vehicle/pose")]
    pb = [p for _, p, _ in read_log(b.log).poses("/vehicle/pose")]
    assert len(pa) == len(pb) and np.array_equal(np.array(pa), np.array(pb))
    assert a.outcome == b.outcome == "surveyed" and a.seen == b.seen


class DropDetections:
    """Wraps a detector: no detections at all while active (the target is lost)."""

    def __init__(self, inner):
        self.inner = inner
        self.until = -1.0
        self.now = 0.0

    def detect(self, frame, queries):
        return [] if frame.t < self.until else self.inner.detect(frame, queries)


def test_a_wrong_first_fix_gives_way_to_close_views(tmp_path):
    # Seed 107: the survey's views put the cup 0.2 m from where it stands and gating then threw out
    # every close view; the grasp servoed beside the cup for 20 s, four times, into the clutter.
    r = launch("bring me the red cup", seed=107, log_dir=tmp_path, policy="geometric")
    assert r.outcome == "delivered" and r.metrics["collisions"] == 0
    assert r.metrics["localization_error_m"] < 0.05 and r.metrics["grasp_attempts"] == 1


def test_lost_detection_reacquires_and_still_delivers(tmp_path, quick_mission):
    def lose(runner):
        wrapper = DropDetections(runner.ctx.parts.detector)
        wrapper.until = runner.ctx.t + 2.5
        runner.ctx.parts.detector = wrapper

    r = launch("bring me the red cup", seed=0, log_dir=tmp_path, mission_path=quick_mission,
               policy="geometric", hooks=[OnceInState("approach_align", lose, delay_s=0.3)])  # fmt: skip
    states = _states(r.log)
    assert "reacquire" in states
    i = states.index("reacquire")
    assert states[i - 1] in ("approach_align", "grasp_servo") and states[i + 1] == "approach_align"
    assert r.outcome == "delivered" and r.metrics["collisions"] == 0


def test_lost_target_for_good_resurveys_then_aborts_safely(tmp_path, quick_mission):
    def lose_forever(runner):
        wrapper = DropDetections(runner.ctx.parts.detector)
        wrapper.until = 1e9
        runner.ctx.parts.detector = wrapper

    # Ideal world: under `paper` the one-view mission's home scan can miss the person (beyond MediaPipe's
    # range) and spend the resurvey this test wants to see after the reacquire.
    r = launch("bring me the red cup", seed=0, log_dir=tmp_path, mission_path=quick_mission, realism="ideal",
               hooks=[OnceInState("approach_align", lose_forever, delay_s=0.3)])  # fmt: skip
    states = _states(r.log)
    assert states.count("reacquire") >= 1 and "survey_scan" in states[states.index("reacquire") :]
    assert r.outcome in ("aborted", "not_found") and r.final_state == "aborted"
    assert states[-2:] == ["land", "aborted"] and r.metrics["grasp_attempts"] == 0


def test_missed_grasp_backs_off_retries_and_delivers(tmp_path, quick_mission):
    def nudge(runner):
        sim = runner.backend.sim
        label = object_nearest(sim, runner.ctx.beliefs.wm.target_position())  # the track's true object
        n = runner.ctx.beliefs.approach_normal
        # Push the cup 6 cm further into the table just as the fingers close: the close comes too early.
        p = sim.object_position(label) - np.array([n[0], n[1], 0.0]) * 0.06
        sim.place_object(label, p)

    r = launch("bring me the red cup", seed=0, log_dir=tmp_path, mission_path=quick_mission,
               hooks=[OnceInState("grasp_close", nudge)])  # fmt: skip
    states = _states(r.log)
    assert "grasp_back_off" in states
    assert r.metrics["grasp_attempts"] >= 2
    assert r.outcome == "delivered" and r.metrics["collisions"] == 0
    verify = [e for e in _events(r.log) if e["kind"] == "grasp_verify"]
    assert verify[0]["held"] is False and verify[-1]["held"] is True


def test_person_stepping_closer_makes_the_drone_back_off(tmp_path, quick_mission):
    def step_closer(runner):
        sim, ctx = runner.backend.sim, runner.ctx
        p = ctx.p[:2]
        person = np.asarray(sim.person_position())
        d = p - person
        # The person walks to 0.8 m in front of the drone.
        ahead = np.array([np.cos(ctx.yaw), np.sin(ctx.yaw)])
        sim.move_person(p + ahead * 0.8 if np.linalg.norm(d) > 0 else person)

    r = launch("bring me the red cup", seed=0, log_dir=tmp_path, mission_path=quick_mission,
               policy="geometric",
               hooks=[OnceInState("deliver_transit", step_closer, delay_s=3.0)])  # fmt: skip
    states = _states(r.log)
    assert "back_off" in states
    guard = [e for e in _events(r.log) if e["kind"] == "guard" and e["event"] == "person_too_close"]
    from dronevla_cli.mission.guards import GUARD_MARGIN_M

    # The guard trips with a margin over the 1 m clearance: the estimate lags a walking person.
    assert guard and guard[0]["distance_m"] < 1.0 + GUARD_MARGIN_M
    i = states.index("back_off")
    assert states[i + 1] == "deliver_transit"  # resumed (and replanned) after backing off
    assert r.metrics["collisions"] == 0
    assert r.final_state in ("done", "aborted") and states[-2] == "land"


def test_low_battery_returns_and_lands(tmp_path, quick_mission):
    r = launch(
        "bring me the red cup",
        seed=0,
        log_dir=tmp_path,
        mission_path=quick_mission,
        hooks=[OnceInState("approach_transit", lambda rn: rn.backend.sim.set_battery_frac(0.2), 1.0)],
    )
    states = _states(r.log)
    i = states.index("approach_transit")
    assert states[i + 1 : i + 2] == ["return_transit"]
    assert r.outcome == "aborted" and states[-2:] == ["land", "aborted"]
    assert r.metrics["grasp_attempts"] == 0


def test_no_hand_keeps_the_object_and_returns(tmp_path, quick_mission):
    def unwilling(runner):
        runner.backend.actor.willing = False

    r = launch("bring me the red cup", seed=0, log_dir=tmp_path, mission_path=quick_mission,
               policy="geometric", hooks=[OnceInState("preflight", unwilling)])  # fmt: skip
    assert r.outcome == "aborted" and "no hand" in r.reason
    states = _states(r.log)
    # Presented twice (HANDOVER_TRIES), backing away to the pre-handover pose between, never released.
    assert states.count("handover_present") == 2 and "handover_release" not in states
    i = states.index("handover_present")
    assert states[i + 1 : i + 4] == ["handover_step_back", "handover_align", "handover_present"]
    assert states[-2:] == ["land", "aborted"]
    assert r.metrics["collisions"] == 0


def test_ctrl_c_aborts_to_return_and_a_second_lands_now(tmp_path, quick_mission):
    def press(runner):
        runner.interrupts.count += 1

    r = launch(
        "bring me the red cup",
        seed=0,
        log_dir=tmp_path,
        mission_path=quick_mission,
        hooks=[OnceInState("approach_transit", press, 1.0), OnceInState("return_transit", press, 1.0)],
    )
    states = _states(r.log)
    i = states.index("approach_transit")
    assert states[i + 1] == "return_transit"
    assert states[states.index("return_transit") + 1] == "land"
    assert r.outcome == "aborted" and r.final_state == "aborted"
    kinds = [e for e in _events(r.log) if e["kind"] == "interrupt"]
    assert [k["action"] for k in kinds] == ["abort", "land_now"]
    assert r.reason == "interrupted by the user twice: landed where it was"


def test_one_ctrl_c_says_so_in_the_summary(tmp_path, quick_mission):
    def press(runner):
        runner.interrupts.count += 1

    r = launch("bring me the red cup", seed=0, log_dir=tmp_path, mission_path=quick_mission,
               policy="geometric", hooks=[OnceInState("approach_transit", press, 1.0)])  # fmt: skip
    assert r.outcome == "aborted" and r.final_state == "aborted"
    assert r.reason == "interrupted by the user: returned and landed"
    assert r.as_dict()["reason"] == r.reason


def test_link_loss_holds_then_resumes(tmp_path, quick_mission):
    def drop(runner):
        runner.backend.vehicle.inject_link_loss(runner.ctx.t, 0.8)

    r = launch("bring me the red cup", seed=0, log_dir=tmp_path, mission_path=quick_mission,
               policy="geometric", hooks=[OnceInState("approach_transit", drop, 2.0)])  # fmt: skip
    states = _states(r.log)
    assert "hold" in states
    i = states.index("hold")
    assert states[i + 1] == "approach_transit"
    assert r.outcome == "delivered"


# `dronevla run "survey the table" --seed 3 --realism ideal --json`, recorded. Until stop 28 these were the
# figures of 8b32155, from before the realism profiles (cross-track max / mean / RMSE 0.01151 / 0.00099 /
# 0.00216 m); since the legs face a person within the watch range (mission/phases/transit.py) the survey
# moves turn toward the person, which changed only these figures: the time, the poses and the inventory
# are the same as 8b32155's. Stop 29: the survey moves see that person at the perception rate, not 5 Hz
# (mission/runner.py `_watch_hz`), so the yaw follows fresher views: the figures moved by about 0.1%.
# Stop 30: a move that watches the person also keeps the way it flies in view (transit.glance_ahead_yaw,
# turned just enough to have both): mean cross-track 0.00089 -> 0.00096 m, max 0.00979 -> 0.00983 m; with
# the glance switched off these are again the stop-29 figures to the bit.
RECORDED = {"cross_track_error_max_m": 0.00982762590275767, "cross_track_error_mean_m": 0.0009600303785944437,
            "cross_track_error_rmse_m": 0.001847738703479218, "cross_track_samples": 715}  # fmt: skip
BEFORE_SEEN = ["white bowl", "yellow ball", "blue bottle", "red apple", "yellow cup", "green cup", "red cup",
               "brown book", "red can", "yellow banana", "blue cup", "black phone", "purple scissors",
               "orange screwdriver", "green plant", "white mug"]  # fmt: skip


def test_the_ideal_profile_flies_a_recorded_survey_exactly(tmp_path):
    r = launch("survey the table", seed=3, log_dir=tmp_path, realism="ideal")
    assert r.outcome == "surveyed" and r.sim_time_s == 59.1 and r.seen == BEFORE_SEEN
    # The largest error and the sample count to the last bit; the mean and rms are sums, whose last
    # bits follow numpy's SIMD width (AVX-512 on the Xeon that recorded them, AVX2 on the AMD EPYC:
    # 3e-15 apart), so to 1e-12 of themselves: stop 30's change moved the mean by 8%.
    exact = ("cross_track_error_max_m", "cross_track_samples")
    assert {k: r.metrics[k] for k in exact} == {k: RECORDED[k] for k in exact}
    assert {k: r.metrics[k] for k in RECORDED} == pytest.approx(RECORDED, rel=1e-12, abs=0)
    assert len(read_log(r.log).poses("/vehicle/pose")) == 2956 and r.metrics["state_estimation_error_m"] == 0.0
