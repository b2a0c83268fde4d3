"""The lift check after a back-off: the same reference, from where the drone is."""

from types import SimpleNamespace

import numpy as np
import pytest

from dronevla_cli.mission.phases.grasp import GraspVerify
from dronevla_cli.mission.state_table import RESUMABLE
from dronevla_cli.types import Detection


def _det(u, v):
    return Detection((u - 10.0, v - 10.0, u + 10.0, v + 10.0), 0.9, "red_cup", "red cup")


def _ctx(p, center_px, resumed=False):
    events = []
    wm = SimpleNamespace(target_detection=_det(*center_px),
                         target_frame=None, target_last_seen_t=0.0)  # fmt: skip
    ctx = SimpleNamespace(p=np.array(p, dtype=float), yaw=0.3, t=0.0, in_state_s=0.0,
                          beliefs=SimpleNamespace(wm=wm), entry=SimpleNamespace(resumed=resumed),
                          log=SimpleNamespace(event=lambda kind, **kw: events.append((kind, kw))),
                          mission=SimpleNamespace(safety=SimpleNamespace(detection_stale_s=1.0)))  # fmt: skip
    return ctx, events


def test_a_verify_a_person_interrupted_resumes_with_the_reference_the_fingers_closed_on():
    # Seeds 142 and 145 of `eval --faults all`: a second person walked up during the lift check, which could
    # not be resumed, and the mission went home with the cup perhaps in the gripper.
    assert "grasp_verify" in RESUMABLE
    ctx, events = _ctx([0.0, 0.0, 0.9], (160.0, 200.0))
    verify = GraspVerify(ctx)
    verify.enter()
    assert verify.s.ref_px == (160.0, 200.0)
    # Backed off 0.6 m and up; the detector now sees the cup elsewhere in the image (left on the table).
    ctx.p, ctx.entry = np.array([-0.6, 0.2, 1.3]), SimpleNamespace(resumed=True)
    ctx.beliefs.wm.target_detection = _det(120.0, 90.0)
    verify.enter()
    assert verify.s.ref_px == (160.0, 200.0) and events[-1] == ("grasp_verify", {"resumed": True})
    verify.tick()
    assert ctx.setpoint.p_world == pytest.approx([-0.6, 0.2, 1.3])  # holds where it is
    ctx.in_state_s = 1.3
    assert verify.tick() == "grasp_missed"  # 113 px from where it was held: not in the gripper
    # A fresh entry (not resumed) takes a fresh reference.
    ctx.entry = SimpleNamespace(resumed=False)
    verify.enter()
    assert verify.s.ref_px == (120.0, 90.0)


def test_a_back_off_from_a_person_resumes_the_grasp_back_off_as_the_same_miss(specs):
    # Seeds 7921 and 8044 of `eval --faults all`: a person came too close while the drone backed off from a
    # missed grasp, which could not be resumed: the mission went home with a retry left.
    import dataclasses

    from dronevla_cli.mission.context import StateEntry
    from dronevla_cli.mission.phases.grasp import GraspBackOff
    from tests.contexts import bare_context

    assert "grasp_back_off" in RESUMABLE
    ctx = bare_context(specs, [0.0, 0.0, 1.0])
    opened = []
    ctx.parts = dataclasses.replace(ctx.parts, vehicle=SimpleNamespace(gripper=opened.append))
    back_off = GraspBackOff(ctx)
    ctx.entry = StateEntry(t0=0.0)
    back_off.enter()
    goal = back_off.s.goal.copy()
    ctx.tel = dataclasses.replace(ctx.tel, p_world=np.array([0.5, 0.3, 1.2]))  # where the person sent it
    ctx.entry = StateEntry(t0=4.0, resumed=True)
    back_off.enter()
    assert ctx.book.grasp_failures == 1 and len(opened) == 1  # one miss, counted and opened once
    assert np.array_equal(back_off.s.goal, goal)  # to the same goal, then retry or give up as before
    ctx.entry = StateEntry(t0=9.0)  # a second miss, entered afresh
    back_off.enter()
    assert ctx.book.grasp_failures == 2
