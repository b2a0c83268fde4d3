"""The delivery leg with a bystander in the room: its end kept well clear of them (`pre_handover`, seed 7473
of `eval --faults all`), and the hover of a leg with no path looking at whoever was seen longest ago
(`LegFollower._no_plan`, seed 7682). The numbers are the beliefs each seed's rerun at e5171f0 logged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dronevla_cli.mission.phases.base import BYSTANDER_PRE_HANDOVER_MARGIN_M, pre_handover
from dronevla_cli.mission.phases.transit import LegFollower
from dronevla_cli.mission.world_model import PersonEstimate
from tests.contexts import bare_context


def test_the_delivery_leg_ends_at_a_bearing_well_clear_of_a_bystander(specs):
    """Seed 7473: straight in front of the person who asks, the leg's end was 1.19 m from the bystander's
    track; their views, read 0.12-0.33 m nearer than they stood, had the guard back off from there five times
    and the mission give up. The next bearing round (15 degrees) is 1.40 m from them."""
    ctx = bare_context(specs, [-0.115, 0.818, 1.3])
    wm = ctx.beliefs.wm
    wm.person = PersonEstimate(p_xy=np.array([-0.595, -2.035]), facing_yaw=2.475, t=0.0)
    bystander = np.array([-2.379, -0.139])
    wm.bystanders = [PersonEstimate(p_xy=bystander, facing_yaw=None, t=0.0, n_views=3)]
    pre = pre_handover(ctx)
    assert pre is not None
    safety = specs[2].safety
    gap_m = float(np.hypot(*(pre[0][:2] - bystander)))
    assert gap_m >= safety.clearance_m + BYSTANDER_PRE_HANDOVER_MARGIN_M
    assert round(gap_m, 2) == 1.40
    bearing = math.atan2(pre[0][1] - wm.person.p_xy[1], pre[0][0] - wm.person.p_xy[0])
    assert math.degrees(bearing - wm.person.facing_yaw) == pytest.approx(15.0, abs=0.5)
    # Alone with them, the leg ends straight in front of them, as before.
    wm.bystanders = []
    alone = pre_handover(ctx)
    assert alone is not None
    front = math.atan2(alone[0][1] - wm.person.p_xy[1], alone[0][0] - wm.person.p_xy[0])
    assert abs(front - wm.person.facing_yaw) < 1e-9


def test_a_leg_with_no_path_looks_at_whoever_was_seen_longest_ago(specs):
    """Seed 7682: the bystander's first view was taken for the person who asks and pulled their track 0.92 m
    toward the bystander (t 58.78); the bystander's own track began at 59.02. The hover, facing the bystander,
    never saw the person again, and the track that walled the goal off stayed where no one stood."""
    ctx = bare_context(specs, [-0.235, -0.827, 1.3])
    wm = ctx.beliefs.wm
    wm.person = PersonEstimate(p_xy=np.array([0.942, -1.82]), facing_yaw=0.175, t=58.78)
    wm.bystanders = [PersonEstimate(p_xy=np.array([2.423, -0.319]), facing_yaw=None, t=59.02, n_views=3)]
    ctx.t = 59.1
    leg = LegFollower(ctx)
    assert leg._no_plan() is None  # hovering, to try again
    to_person = math.atan2(-1.82 - ctx.p[1], 0.942 - ctx.p[0])
    assert ctx.setpoint is not None and abs(ctx.setpoint.yaw_rad - to_person) < 1e-9
    # Seen as long ago, the bystander (seed 179: their stale track walled the goal off).
    wm.person.t = 59.02
    ctx.entry.hold = None
    leg._no_plan()
    to_bystander = math.atan2(-0.319 - ctx.p[1], 2.423 - ctx.p[0])
    assert abs(ctx.setpoint.yaw_rad - to_bystander) < 1e-9
