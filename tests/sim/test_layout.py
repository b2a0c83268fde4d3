"""Seeded world layouts: determinism and the placement rules of dronevla_cli/sim/layout.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dronevla_cli.config import WorldSpec, load_yaml_model
from dronevla_cli.resources import CONFIG_DIR
from dronevla_cli.sim.layout import (
    HANDOVER_TABLE_MIN_M,
    PERSON_HOME_MIN_M,
    PERSON_ROOM_MARGIN_M,
    PRE_HANDOVER_EXTRA_M,
    LayoutError,
    distance_to_rectangle,
    sample_layout,
)

CLEARANCE_M, HANDOVER_M, FENCE_M = 1.0, 0.7, 0.4


@pytest.fixture(scope="module")
def world() -> WorldSpec:
    return load_yaml_model(CONFIG_DIR / "worlds" / "lab.yaml", WorldSpec)


def test_same_seed_same_layout(world):
    assert sample_layout(world, np.random.default_rng(11)) == sample_layout(world, np.random.default_rng(11))


def test_different_seeds_differ(world):
    a = sample_layout(world, np.random.default_rng(1))
    b = sample_layout(world, np.random.default_rng(2))
    assert a.person_xy != b.person_xy
    assert [o.p_world for o in a.objects] != [o.p_world for o in b.objects]


@pytest.mark.parametrize("seed", range(50))
def test_rules_hold(world, seed):
    layout = sample_layout(world, np.random.default_rng(seed), CLEARANCE_M, HANDOVER_M, FENCE_M)
    table = world.table
    specs = {o.name: o for o in world.objects}
    assert [o.name for o in layout.objects] == [o.name for o in world.objects]

    for placed in layout.objects:
        spec = specs[placed.name]
        x, y, z = placed.p_world
        assert z == pytest.approx(table.height_m + 0.5 * spec.height_m)  # upright on the top
        if not spec.graspable:
            # Out of the way in the middle of the table, clear of the edge rows.
            assert placed.edge == "middle"
            assert abs(x - table.center_m[0]) + spec.footprint_radius_m <= 0.5 * table.size_m[0]
            assert 0.5 * table.size_m[1] - abs(y - table.center_m[1]) >= table.edge_band_m + 0.05
            continue
        # Inside the table, and within the band of a long edge (or just clear of it if deeper than the band).
        depth_from_edge = 0.5 * table.size_m[1] - abs(y - table.center_m[1])
        assert abs(x - table.center_m[0]) + spec.footprint_radius_m <= 0.5 * table.size_m[0]
        half_depth = 0.5 * max(spec.size_m[:2]) if spec.shape == "box" else spec.size_m[0]
        assert half_depth < depth_from_edge <= max(table.edge_band_m, half_depth + 0.015) + 1e-9
        # Reachable: a drone just outside the edge, facing the table, has its gripper (0.24 m) on it.
        assert 0.24 - depth_from_edge >= 0.0
        assert placed.edge == ("south" if y < table.center_m[1] else "north")
        assert placed.approach_yaw_rad == pytest.approx(
            math.pi / 2 if placed.edge == "south" else -math.pi / 2
        )

    for i, a in enumerate(layout.objects):  # no overlaps
        for b in layout.objects[i + 1 :]:
            gap = math.dist(a.p_world[:2], b.p_world[:2])
            assert gap >= specs[a.name].footprint_radius_m + specs[b.name].footprint_radius_m
            if a.edge == b.edge != "middle":
                # Room beside a grasped object for the open fingers: its neighbours' footprints stay
                # at least the layout's gap away.
                assert (
                    gap >= specs[a.name].footprint_radius_m + specs[b.name].footprint_radius_m + 0.085 - 1e-9
                )

    px, py = layout.person_xy
    r = distance_to_rectangle(layout.person_xy, table.center_m, table.size_m)
    person = world.person
    assert abs(r - person.distance_from_table_m) <= person.distance_jitter_m + 1e-9
    assert abs(px) <= 0.5 * world.room.size_m[0] - PERSON_ROOM_MARGIN_M
    assert abs(py) <= 0.5 * world.room.size_m[1] - PERSON_ROOM_MARGIN_M
    assert math.dist(layout.person_xy, world.home_m) >= PERSON_HOME_MIN_M
    for d in (HANDOVER_M, CLEARANCE_M + PRE_HANDOVER_EXTRA_M):
        fx, fy = layout.person_front_xy(d)
        assert abs(fx) <= 0.5 * world.room.size_m[0] - FENCE_M
        assert abs(fy) <= 0.5 * world.room.size_m[1] - FENCE_M
        assert distance_to_rectangle((fx, fy), table.center_m, table.size_m) >= HANDOVER_TABLE_MIN_M
    assert layout.home_m == tuple(world.home_m)


def test_boxes_turn_their_narrow_side_along_the_edge(world):
    layout = sample_layout(world, np.random.default_rng(3))
    phone = layout.object("phone")  # 0.035 x 0.075: the narrow x side runs along the (east-west) edge
    assert abs(math.remainder(phone.yaw_rad, math.pi)) <= math.radians(10.0) + 1e-9


def test_fixed_heading_is_used(world):
    fixed = world.model_copy(update={"person": world.person.model_copy(update={"yaw_deg": 90.0})})
    layout = sample_layout(fixed, np.random.default_rng(4))
    assert layout.person_yaw_rad == pytest.approx(math.pi / 2)


def test_too_many_objects_is_a_clear_error(world):
    many = [o.model_copy(update={"name": f"{o.name}_{k}"}) for k in range(3) for o in world.objects]
    crowded = world.model_copy(update={"objects": many})
    with pytest.raises(LayoutError, match="edge needs"):
        sample_layout(crowded, np.random.default_rng(0))


def test_room_too_small_for_the_person_is_a_clear_error(world):
    small = world.model_copy(update={"room": world.room.model_copy(update={"size_m": (3.0, 3.0)})})
    with pytest.raises(LayoutError, match="no place for the person"):
        sample_layout(small, np.random.default_rng(0))
