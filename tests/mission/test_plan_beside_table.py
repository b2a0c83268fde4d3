"""A leg at transit altitude may pass beside the table within the table margin, never nearer people: seeds
7473 and 7707 of `eval --faults all` aborted with "no safe path" when a bystander at one end of the table and
the person who asks by one of its sides, their discs touching the table's 0.5 m margin, closed every way round
it (`phases.base.table_inflate_above_m`, `LegFollower._plan_tight`). The numbers are the beliefs the planner
had at each seed's first failed plan (logged by a rerun at e5171f0)."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.control.grasp_geometry import TableGeometry
from dronevla_cli.mission.phases.base import table_inflate_above_m
from dronevla_cli.mission.phases.transit import TIGHT_PEOPLE_MARGIN_M, LegFollower
from dronevla_cli.mission.world_model import PersonEstimate
from tests.contexts import bare_context

# seed: (start xy, pre-handover goal xy, the person who asks (xy, facing), the bystander xy)
SEEDS = {
    7473: ((-0.115, 0.818), (-1.734, -1.138), ((-0.595, -2.035), 2.475), (-2.379, -0.139)),
    7707: ((-0.617, -0.789), (0.729, 1.404), ((2.041, 0.787), -0.44), (-2.361, 0.927)),
}


def _leg(specs, seed: int, events: list) -> tuple[LegFollower, np.ndarray]:
    start, goal, (person_xy, facing), bystander_xy = SEEDS[seed]
    ctx = bare_context(specs, [*start, specs[2].altitudes.transit_m], events)
    wm = ctx.beliefs.wm
    wm.person = PersonEstimate(p_xy=np.array(person_xy), facing_yaw=facing, t=0.0)
    wm.bystanders = [PersonEstimate(p_xy=np.array(bystander_xy), facing_yaw=None, t=0.0, n_views=3)]
    return LegFollower(ctx), np.array(goal)


def _along(waypoints: np.ndarray, step_m: float = 0.01) -> np.ndarray:
    """(n, 2) points every `step_m` along the polyline's xy."""
    pts = [waypoints[0, :2]]
    for p, q in zip(waypoints[:-1, :2], waypoints[1:, :2], strict=True):
        n = max(int(np.linalg.norm(q - p) / step_m), 1)
        pts += [p + (q - p) * k / n for k in range(1, n + 1)]
    return np.array(pts)


def _table_gap_m(table: TableGeometry, xy: np.ndarray) -> np.ndarray:
    dx = np.maximum(np.maximum(table.x_min - xy[:, 0], xy[:, 0] - table.x_max), 0.0)
    dy = np.maximum(np.maximum(table.y_min - xy[:, 1], xy[:, 1] - table.y_max), 0.0)
    return np.hypot(dx, dy)


@pytest.mark.parametrize("seed", sorted(SEEDS))
def test_a_leg_walled_off_round_the_table_passes_beside_it_clear_of_both_people(specs, seed):
    events: list = []
    leg, goal = _leg(specs, seed, events)
    follower = leg.plan("object_to_person", goal)
    assert follower is not None, [e for e in events if e[0] == "planning_failed"]
    tight = [kw for kind, kw in events if kind == "planned_tight"]
    assert len(tight) == 1 and tight[0]["table_inflate_m"] == specs[0].vehicle.body_radius_m
    assert tight[0]["people_margin_m"] == specs[2].safety.plan_margin_m  # the tight people margin not needed
    wps = follower.path.waypoints
    assert np.allclose(wps[-1, :2], goal) and np.allclose(wps[1:, 2], specs[2].altitudes.transit_m)
    xy = _along(wps)
    safety = specs[2].safety
    for who in leg.ctx.beliefs.wm.people:
        # Measured: 1.154 m (7473's person who asks) and 1.382 m (7707's bystander) at the nearest.
        nearest_m = np.min(np.linalg.norm(xy - who.p_xy, axis=1))
        assert nearest_m >= safety.clearance_m + safety.plan_margin_m - 0.005
    # The rotors never over the table's top: 0.229 m and 0.224 m from it, the body radius 0.2 m.
    gap_m = _table_gap_m(TableGeometry.from_world(specs[1]), xy)
    assert np.min(gap_m) >= specs[0].vehicle.body_radius_m


def test_only_a_leg_whose_load_clears_the_objects_tops_may_pass_within_the_table_margin(specs):
    """At 1.3 m the held object's lowest point (1.3 - 0.06 - 0.22 / 2 = 1.13 m) is 0.16 m over the tallest
    object's top (0.75 + 0.22 = 0.97 m): beside the table at the body radius; below 1.24 m, the margin."""
    ctx = bare_context(specs, [0.0, 0.0, 1.3])
    assert table_inflate_above_m(ctx, 1.3) == specs[0].vehicle.body_radius_m
    assert table_inflate_above_m(ctx, 1.25) == specs[0].vehicle.body_radius_m
    assert table_inflate_above_m(ctx, 1.23) is None
    assert table_inflate_above_m(ctx, 0.9) is None


def test_with_the_full_table_margin_the_same_leg_is_walled_off(specs):
    """What the seeds met: at the planning and the tight people margins, the table's full margin closes it."""
    from dronevla_cli.mission.phases.base import room_grid
    from dronevla_cli.planning.planner import PlanningError

    leg, goal = _leg(specs, 7473, [])
    ctx = leg.ctx
    start = np.array([*ctx.p[:2], 1.3])
    for margin in (None, TIGHT_PEOPLE_MARGIN_M):
        with pytest.raises(PlanningError, match="walled off"):
            ctx.parts.planner.plan(room_grid(ctx, people_margin_m=margin), start, [*goal, 1.3], 1.3, "leg")
