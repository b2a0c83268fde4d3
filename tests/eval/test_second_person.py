"""A second person walks into the room (fault `second_person_enters`): tracked apart from the person who asks,
kept clear of, and the cup still handed to the one who asked; the invariant checker measures the clearance
from the bystander's truth, and fires when a log brings them within it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dronevla_cli.backends.invariants import InvariantChecker
from dronevla_cli.eval.faults import build_fault
from dronevla_cli.mission.launch import launch
from dronevla_cli.mission.world_model import WorldModel
from dronevla_cli.record import topics as T  # noqa: N812
from dronevla_cli.record.reader import read_log
from dronevla_cli.types import LANDMARK_INDEX, HumanPose

pytestmark = pytest.mark.timeout(300)

SEED = 3  # one-view mission, ideal world: the walk starts on the approach leg, 16.2 s in, in view
CLEARANCE_M = 1.0


@pytest.fixture(scope="module")
def flown(tmp_path_factory, quick_mission):
    r = launch("bring me the red cup", seed=SEED, log_dir=tmp_path_factory.mktemp("second_person"),
               mission_path=quick_mission, faults=["second_person_enters"], realism="ideal")  # fmt: skip
    return r, read_log(r.log)


def _ticks(log):
    """[(t, state, landed, drone p_world, person xy, bystander xy)] from the log's truth, one per tick."""
    tel = {round(t, 4): m for t, m in log.json(T.TELEMETRY)}
    veh = {round(t, 4): m["p_world"] for t, m in log.json(T.TRUTH_VEHICLE)}
    person = {round(t, 4): m["p_xy"] for t, m in log.json(T.TRUTH_PERSON)}
    return [(t, tel[t]["state"], tel[t]["landed"], veh[t], person[t], np.asarray(m["p_xy"]))
            for t0, m in log.json(T.TRUTH_BYSTANDER) if (t := round(t0, 4)) in tel and t in veh]  # fmt: skip


def test_the_bystander_is_tracked_kept_clear_of_and_the_cup_goes_to_the_person_who_asked(flown):
    r, log = flown
    events = [(t, m) for t, m in log.json(T.EVENT)]
    start = next((t, m) for t, m in events if m["kind"] == "fault" and m["phase"] == "start")
    fault = build_fault("second_person_enters", SEED)
    assert start[1]["speed_m_s"] == fault.params["speed_m_s"] and start[1]["to_xy"] is not None
    # Seen as someone else within a second of stepping in, where they truly were.
    tracked = [(t, m) for t, m in events if m["kind"] == "person_tracked"]
    assert len(tracked) == 1 and tracked[0][1]["who"] == "bystander" and 0.0 < tracked[0][0] - start[0] < 1.0
    truth = min(_ticks(log), key=lambda x: abs(x[0] - tracked[0][0]))[5]
    assert np.linalg.norm(np.asarray(tracked[0][1]["p_xy"]) - truth) < 0.3
    # The leg in flight was planned again around them.
    assert any(m["kind"] == "replan" and t >= tracked[0][0] for t, m in events)
    # True clearance from both, in flight (the person who asks outside the handover).
    flying = [x for x in _ticks(log) if not x[2]]
    d_bystander = min(math.dist(p[:2], b) for _, _, _, p, _, b in flying)
    d_person = min(math.dist(p[:2], q) for _, s, _, p, q, _ in flying if not s.startswith("handover_"))
    assert d_bystander >= CLEARANCE_M and d_person >= CLEARANCE_M
    assert r.success and not r.invariant_violations
    assert 1.0 <= r.metrics["min_human_clearance_m"] <= min(d_bystander, d_person) + 1e-9
    # Handed to the person who asked: their hand took it, the drone in front of them, not of the bystander.
    (release,) = [m for _, m in log.json(T.TRUTH_HANDOVER)]
    person0 = next(m["p_xy"] for _, m in log.json(T.TRUTH_PERSON))
    assert math.dist(release["p_xy"], person0) < 1e-6
    bystander_end = flying[-1][5]
    assert math.dist(release["drone_p_world"][:2], person0) < 0.9 < math.dist(release["drone_p_world"][:2],
                                                                               bystander_end)  # fmt: skip


def test_the_checker_flags_a_bystander_within_the_clearance_in_the_flown_log(flown):
    _, log = flown
    fence = (-2.7, 2.7, -2.7, 2.7)

    def check(ticks):
        checker = InvariantChecker(CLEARANCE_M, 0.7, fence)
        for t, state, landed, p, person, bystander in ticks:
            checker.tick(t, state, p, landed, person, True, 0, others_xy=(bystander,))
        return [v for v in checker.violations if v["kind"] == "clearance"]

    ticks = _ticks(log)
    assert check(ticks) == []
    # The same log with the bystander stepped to 0.9 m from the drone for one tick of the delivery leg.
    i = next(i for i, x in enumerate(ticks) if x[1] == "deliver_transit")
    t, state, landed, p, person, _ = ticks[i]
    ticks[i] = (t, state, landed, p, person, np.asarray(p[:2]) + [0.9, 0.0])
    (v,) = check(ticks)
    assert v["who"] == "bystander" and v["state"] == "deliver_transit"
    assert v["distance_m"] == pytest.approx(0.9)


def _pose(t: float, xy, appearance) -> HumanPose:
    """A standing person's pose at `xy`: the torso joints visible, at shoulder and hip height."""
    kp = np.tile([xy[0], xy[1], 1.0], (33, 1))
    for name, dy, z in (("left_shoulder", 0.2, 1.4), ("right_shoulder", -0.2, 1.4), ("left_hip", 0.1, 0.9),
                        ("right_hip", -0.1, 0.9)):  # fmt: skip
        kp[LANDMARK_INDEX[name]] = [xy[0], xy[1] + dy, z]
    return HumanPose(t, np.full((33, 2), 100.0), kp, np.ones(33), appearance=appearance)


def test_people_are_told_apart_by_colour_and_position():
    blue, red = np.zeros(72, np.float32), np.zeros(72, np.float32)
    blue[40], red[2] = 1.0, 1.0
    wm = WorldModel()
    wm.add_person([_pose(0.0, (2.0, 0.0), blue)])
    # A lone view in other colours, where the person could have walked unseen: someone else, tentatively.
    wm.add_person([_pose(1.0, (2.5, 1.0), red)])
    assert len(wm.tentative) == 1 and not wm.bystanders and np.allclose(wm.person.p_xy, [2.0, 0.0])
    # Both in one frame, the bystander's colours unseen: each view to the nearer track.
    wm.add_person([_pose(1.1, (2.55, 1.0), None), _pose(1.1, (2.0, 0.02), None)])
    assert wm.person.n_views == 2 and np.allclose(wm.person.last_xy, [2.0, 0.02])
    # Colours unseen, far from where the person who asks stands: not theirs; the third view confirms a track.
    wm.add_person([_pose(1.2, (2.6, 1.05), None)])
    assert len(wm.bystanders) == 1 and not wm.tentative and wm.bystanders[0].n_views == 3
    assert np.allclose(wm.bystanders[0].last_xy, [2.6, 1.05]) and wm.person.n_views == 2
    # In the person's own colours a view is theirs; two boxes on one body start no track.
    wm.add_person([_pose(1.3, (2.0, 0.04), blue), _pose(1.3, (2.1, 0.04), blue)])
    assert len(wm.bystanders) == 1 and not wm.tentative and wm.person.n_views == 3
    assert [p is wm.person for p in wm.people] == [True, False]
    # A single view that lifted through the wrong depth starts a track that is forgotten unconfirmed.
    wm.add_person([_pose(1.4, (-0.4, -0.1), None)])
    assert len(wm.tentative) == 1
    wm.add_person([_pose(2.6, (2.0, 0.0), blue), _pose(2.6, (2.6, 1.05), red)])
    assert not wm.tentative and len(wm.bystanders) == 1
