"""The mission's beliefs from perception: target choice, person smoothing, what counts as seen."""

import numpy as np

from dronevla_cli.mission.world_model import WorldModel
from dronevla_cli.types import HumanPose


def test_seen_needs_two_views_and_target_is_the_most_frequent_answer():
    wm = WorldModel()
    for _ in range(3):
        wm.objects.add("red_cup", np.array([0.5, 0.0, 0.8]), 2.0)
        wm.target_hits["red_cup"] = wm.target_hits.get("red_cup", 0) + 1
    wm.objects.add("background", np.array([1.0, 1.0, 0.8]), 2.0)  # a one-off false positive
    wm.target_hits["background"] = 1
    wm.seen_scores.update({"red_cup": 0.9, "background": 0.4})
    wm.seen_descriptions.update({"red_cup": "red cup"})  # the inventory saw the cup, not the false positive
    assert wm.seen_summary() == ["red cup"]
    assert wm.choose_target() == "red_cup"
    assert WorldModel().choose_target() is None


def _pose(t, center_xy, facing):
    kp = np.zeros((33, 3))
    left = np.array([-np.sin(facing), np.cos(facing)]) * 0.2
    for i, off in ((11, left), (12, -left), (23, left * 0.8), (24, -left * 0.8)):
        kp[i, :2] = np.asarray(center_xy) + off
        kp[i, 2] = 1.4 if i < 20 else 0.95
    vis = np.zeros(33)
    vis[[11, 12, 23, 24]] = 1.0
    return HumanPose(t=t, keypoints_px=np.zeros((33, 2)), keypoints_world=kp, visibility=vis)


def test_person_estimate_converges_and_keeps_hands_when_torso_unseen():
    wm = WorldModel()
    for k in range(30):
        wm.add_person([_pose(k * 0.1, (1.0, 2.0), 0.5)])
    assert np.allclose(wm.person.p_xy, [1.0, 2.0], atol=1e-6)
    assert abs(wm.person.facing_yaw - 0.5) < 1e-6
    hidden = _pose(5.0, (9.0, 9.0), 0.5)
    hidden.visibility[:] = 0.0
    hidden.visibility[16] = 1.0  # only a wrist in view, as at the handover
    wm.add_person([hidden])
    assert wm.person.pose is hidden and np.allclose(wm.person.p_xy, [1.0, 2.0])
