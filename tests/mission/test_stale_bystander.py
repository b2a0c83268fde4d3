"""A bystander's track that no view joins any more, where the camera looks and sees no one, is forgotten
(`WorldModel.forget_unseen`): seed 179 of `eval --faults all` kept a track 0.8 m off where the bystander
stood (views lifted nearer) for good, and it shut every way to the person who asks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dronevla_cli.mission.launch import launch
from dronevla_cli.mission.world_model import BYSTANDER_EXPIRE_S, PersonEstimate
from dronevla_cli.record.reader import read_log

pytestmark = pytest.mark.timeout(300)


def test_a_stale_bystander_track_in_view_is_forgotten_and_the_mission_delivers(tmp_path, quick_mission):
    planted: list[tuple[float, np.ndarray]] = []

    def plant(runner):
        # On the approach leg, a track 1.5 m ahead of the drone, where no one stands: what a track left by
        # views lifted off a bystander is, once the bystander's views have gone to another track.
        ctx = runner.ctx
        if planted or runner.model.state != "approach_transit" or ctx.in_state_s < 1.0:
            return
        p_xy = ctx.p[:2] + 1.5 * np.array([math.cos(ctx.yaw), math.sin(ctx.yaw)])
        ctx.beliefs.wm.bystanders.append(PersonEstimate(
            p_xy=p_xy, facing_yaw=None, t=ctx.t, n_views=3, last_xy=p_xy.copy(), last_t=ctx.t,
            accepted_xy=p_xy.copy(), accepted_t=ctx.t))  # fmt: skip
        planted.append((ctx.t, p_xy))

    r = launch("bring me the red cup", seed=3, log_dir=tmp_path, mission_path=quick_mission, hooks=[plant],
               realism="ideal")  # fmt: skip
    assert planted
    t_planted, p_planted = planted[0]
    events = [(t, m) for t, m in read_log(r.log).json("/mission/event")]
    gone = [(t, m) for t, m in events if m["kind"] == "person_forgotten"]
    assert len(gone) == 1 and np.allclose(gone[0][1]["p_xy"], p_planted, atol=1e-3)
    assert BYSTANDER_EXPIRE_S <= gone[0][0] - t_planted < BYSTANDER_EXPIRE_S + 2.0
    assert r.success and not r.invariant_violations
