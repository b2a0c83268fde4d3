"""The handover releases when the person's hand reaches the object, wrist hidden or not."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.mission.launch import launch
from dronevla_cli.mission.phases.handover import HAND_KEYPOINTS
from dronevla_cli.record.reader import read_log
from dronevla_cli.types import LANDMARK_INDEX

pytestmark = pytest.mark.timeout(300)


def test_fingers_around_the_can_release_it_while_the_wrist_is_hidden(tmp_path, quick_mission):
    # Seed 0: the person's hand closes on the soda can from behind; the can hides the wrist from the camera.
    r = launch("bring me the soda can", seed=0, log_dir=tmp_path, mission_path=quick_mission,
               policy="geometric")
    assert r.success
    log = read_log(r.log)
    (t_hand, hand), = [(t, m) for t, m in log.json("/mission/event") if m["kind"] == "hand_at_object"]
    assert hand["keypoint"] in HAND_KEYPOINTS and not hand["keypoint"].endswith("wrist")
    assert hand["distance_m"] <= 0.2
    # The pose it was decided on: that finger seen, and neither wrist both seen and within reach.
    _, pose = [(t, m) for t, m in log.json("/perception/human") if t <= t_hand][-1]
    vis = np.asarray(pose["visibility"])
    assert vis[LANDMARK_INDEX[hand["keypoint"]]] >= 0.5
    assert min(vis[LANDMARK_INDEX["left_wrist"]], vis[LANDMARK_INDEX["right_wrist"]]) < 0.5
