"""Where things stand in a simulated world: objects on the table, the person and their heading.

    import numpy as np
    from dronevla_cli.config import WorldSpec, load_yaml_model
    from dronevla_cli.resources import shipped_world
    from dronevla_cli.sim.layout import sample_layout
    world = load_yaml_model(shipped_world("lab"), WorldSpec)
    layout = sample_layout(world, np.random.default_rng(7))
    layout.object("red_cup").p_world, layout.person_xy, layout.person_yaw_rad

The room is centred on the world origin: it spans x, y in [-size/2, +size/2] and z in [0, height].

Rules (all drawn from the one `rng`, so a seed gives one layout):

Objects
- Every object stands upright on the table top (its centre at table height + half its height).
- Graspable objects go in one row along each of the table's two long edges, so that a drone hovering just
  outside the table, facing it, reaches one with a gripper 0.24 m ahead of its centre: an object's
  centre is between `table.edge_band_m` - 0.05 m and `table.edge_band_m` in from its edge (further only
  when the object is so deep that it would overhang the edge; then it sits just clear of it). Keeping
  the row within 5 cm of one line keeps a tall neighbour out of the front rotors of a drone that is
  grasping.
- The order is a seeded shuffle; each object goes to the edge with less of its length used. Along an edge
  the objects keep at least `object_gap_m` between their footprints (room for the open fingers beside
  the one being grasped) and the rest of the edge's length is split at random between the gaps; the
  depth from the edge is jittered as above.
- Objects that cannot be grasped (the plant, the bowl) stand along the table's long centre line, out
  of the way of the open fingers.
- Footprints are circles of `ObjectSpec.footprint_radius_m` (any yaw fits), so no two objects overlap.
- A box is turned so that its narrower horizontal side runs along the edge (a gripper coming from
  outside the table closes across it), then jittered by up to `box_yaw_jitter_deg`; round objects get a
  random yaw.

Home
- The drone starts on the floor at `world.home_m`, facing the table centre (`home_yaw_rad`).

Person
- The person's axis stands `person.distance_from_table_m` +- `distance_jitter_m` from the table's
  edge (the paper: "a designated handover location approximately 2 m from the table"), drawn
  uniformly over the room where that holds, inside the room shrunk by 0.6 m, at least 1.5 m from home,
  at least `body_radius_m` + 0.3 m from the table and at least 1.0 m from every named place.
- The heading (`person_yaw_rad`, the direction the person faces: their front is (cos, sin) of it) is
  `person.yaw_deg` when given, else uniform. A heading is rejected when the handover point
  (`handover_distance_m` in front) or the pre-handover point (`clearance_m` + 0.3 m in front) is outside the
  room shrunk by `geofence_margin_m`, or within 0.8 m of the table; then another heading (and after enough
  tries another position) is drawn.

`LayoutError` says which rule a world cannot meet (too many objects for the table, a room too small).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dronevla_cli.config import ObjectSpec, WorldSpec
from dronevla_cli.geometry import distance_to_rectangle

PERSON_ROOM_MARGIN_M = 0.45  # a person may stand this close to a wall
PERSON_HOME_MIN_M = 1.5
PERSON_PLACE_MIN_M = 1.0
PERSON_TABLE_EXTRA_M = 0.3
HANDOVER_TABLE_MIN_M = 0.8
PRE_HANDOVER_EXTRA_M = (
    0.5  # the mission's pre-handover point: clearance + plan margin (0.15) + 0.3, and a bit
)
_EDGE_END_MARGIN_M = 0.04  # keep objects off the table's corners
_EDGE_INNER_CLEARANCE_M = 0.015  # an object's footprint stays this far inside the edge
_ROW_DEPTH_JITTER_M = 0.05  # how far in front of the band's inner line an object may stand
_POSITION_TRIES = 4000
_TALL_M = 0.15  # objects this tall reach the rotors' height when a neighbour is grasped
_TALL_PAD_M = 0.06
_HEADING_TRIES = 64


class LayoutError(ValueError):
    """The world cannot be laid out under the rules; the message says which rule and why."""


@dataclass(frozen=True)
class PlacedObject:
    """One object's ground-truth placement: its centre (m, world), yaw about +z (rad), and its table edge."""

    name: str
    p_world: tuple[float, float, float]
    yaw_rad: float
    edge: str  # "south", "north", "west" or "east": the long edge it stands along; "middle" if not graspable
    approach_yaw_rad: float | None  # the heading of a drone outside that edge facing the table (None: middle)


@dataclass(frozen=True)
class SceneLayout:
    """A sampled world layout. `objects` follows `WorldSpec.objects` order."""

    objects: tuple[PlacedObject, ...]
    person_xy: tuple[float, float]
    person_yaw_rad: float  # the direction the person faces
    home_m: tuple[float, float]
    home_yaw_rad: float  # the drone starts at home facing the table centre

    def object(self, name: str) -> PlacedObject:
        for placed in self.objects:
            if placed.name == name:
                return placed
        raise KeyError(f"no object named {name!r} in the layout")

    def person_front_xy(self, distance_m: float) -> tuple[float, float]:
        """The point `distance_m` in front of the person (the handover side)."""
        x, y = self.person_xy
        return (
            x + distance_m * math.cos(self.person_yaw_rad),
            y + distance_m * math.sin(self.person_yaw_rad),
        )


def _inside_room(xy: tuple[float, float], room_size: tuple[float, float], margin_m: float) -> bool:
    return abs(xy[0]) <= 0.5 * room_size[0] - margin_m and abs(xy[1]) <= 0.5 * room_size[1] - margin_m


def _half_depth(spec: ObjectSpec) -> float:
    """Half the object's extent across the edge once placed (boxes: their wider horizontal side)."""
    if spec.shape == "box":
        return 0.5 * max(spec.size_m[0], spec.size_m[1])
    return spec.size_m[0]


def _edges(world: WorldSpec) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray, float]]:
    """The two long edges: (name, midpoint xy, unit direction along it, unit inward normal, length)."""
    cx, cy = world.table.center_m
    sx, sy = world.table.size_m
    if sx >= sy:
        return [
            ("south", np.array([cx, cy - 0.5 * sy]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), sx),
            ("north", np.array([cx, cy + 0.5 * sy]), np.array([1.0, 0.0]), np.array([0.0, -1.0]), sx),
        ]
    return [
        ("west", np.array([cx - 0.5 * sx, cy]), np.array([0.0, 1.0]), np.array([1.0, 0.0]), sy),
        ("east", np.array([cx + 0.5 * sx, cy]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]), sy),
    ]


def _place_objects(
    world: WorldSpec, rng: np.random.Generator, object_gap_m: float, box_yaw_jitter_deg: float
) -> tuple[PlacedObject, ...]:
    specs = world.objects
    edges = _edges(world)
    usable = [length - 2.0 * _EDGE_END_MARGIN_M for (_, _, _, _, length) in edges]
    # A tall object is given extra room on both sides: the rotors pass over short neighbours of the
    # object being grasped, but would strike a tall one standing close.
    width = [2.0 * s.footprint_radius_m + (2 * _TALL_PAD_M if s.height_m >= _TALL_M else 0.0) for s in specs]

    rows: list[list[int]] = [[], []]
    used = [0.0, 0.0]
    order = rng.permutation(len(specs)).tolist()
    # What cannot be grasped stands in the middle of the table, out of the open fingers' way.
    interior = [i for i in order if not specs[i].graspable]
    for i in [i for i in order if specs[i].graspable]:
        need = [used[k] + width[i] + (object_gap_m if rows[k] else 0.0) for k in (0, 1)]
        k = 0 if need[0] - usable[0] < need[1] - usable[1] else 1
        rows[k].append(i)
        used[k] = need[k]
    for k, (name, *_rest) in enumerate(edges):
        if used[k] > usable[k] + 1e-9:
            raise LayoutError(
                f"the table's {name} edge needs {used[k]:.2f} m for its objects but has {usable[k]:.2f} m: "
                f"use fewer or smaller objects, a longer table, or a smaller gap ({object_gap_m:.2f} m)"
            )

    placed: dict[int, PlacedObject] = {}
    band = world.table.edge_band_m
    top = world.table.height_m
    for k, (name, mid, along, inward, _) in enumerate(edges):
        row = rows[k]
        if not row:
            continue
        free = usable[k] - used[k]
        # n + 1 random shares of the spare length: before the first object, between each pair, after the last.
        shares = rng.dirichlet(np.ones(len(row) + 1)) * free
        s = -0.5 * usable[k] + shares[0]
        edge_yaw = math.atan2(along[1], along[0])
        approach_yaw = math.atan2(inward[1], inward[0])
        for j, i in enumerate(row):
            spec = specs[i]
            s += 0.5 * width[i]
            d_min = max(_half_depth(spec) + _EDGE_INNER_CLEARANCE_M, band - _ROW_DEPTH_JITTER_M)
            depth = float(rng.uniform(d_min, max(band, d_min)))
            xy = mid + s * along + depth * inward
            if spec.shape == "box":
                narrow_along_x = spec.size_m[0] <= spec.size_m[1]
                yaw = edge_yaw + (0.0 if narrow_along_x else 0.5 * math.pi)
                yaw += math.radians(float(rng.uniform(-box_yaw_jitter_deg, box_yaw_jitter_deg)))
            else:
                yaw = float(rng.uniform(-math.pi, math.pi))
            yaw = math.atan2(math.sin(yaw), math.cos(yaw))
            placed[i] = PlacedObject(
                name=spec.name,
                p_world=(float(xy[0]), float(xy[1]), top + 0.5 * spec.height_m),
                yaw_rad=yaw,
                edge=name,
                approach_yaw_rad=approach_yaw,
            )
            s += 0.5 * width[i] + object_gap_m + (shares[j + 1] if j + 1 < len(row) else 0.0)
    placed.update(_place_interior(world, rng, interior))
    return tuple(placed[i] for i in range(len(specs)))


def _place_interior(world: WorldSpec, rng: np.random.Generator, idx: list[int]) -> dict[int, PlacedObject]:
    """Non-graspable objects spread along the table's long centre line, jittered a little."""
    if not idx:
        return {}
    specs = world.objects
    cx, cy = world.table.center_m
    sx, sy = world.table.size_m
    along = np.array([1.0, 0.0]) if sx >= sy else np.array([0.0, 1.0])
    across = np.array([-along[1], along[0]])
    length = max(sx, sy) - 2.0 * _EDGE_END_MARGIN_M
    slot = length / len(idx)
    free_across = 0.5 * min(sx, sy) - world.table.edge_band_m - 0.05
    out = {}
    for k, i in enumerate(idx):
        spec = specs[i]
        r = spec.footprint_radius_m
        if 2 * r > slot or r > free_across:
            raise LayoutError(f"no room in the middle of the table for {spec.name!r} ({2 * r:.2f} m wide)")
        s = -0.5 * length + (k + 0.5) * slot + float(rng.uniform(-1, 1)) * 0.5 * (slot - 2 * r)
        t = float(rng.uniform(-1, 1)) * max(0.0, free_across - r)
        xy = np.array([cx, cy]) + s * along + t * across
        out[i] = PlacedObject(
            name=spec.name,
            p_world=(float(xy[0]), float(xy[1]), world.table.height_m + 0.5 * spec.height_m),
            yaw_rad=float(rng.uniform(-math.pi, math.pi)),
            edge="middle",
            approach_yaw_rad=None,
        )
    return out


def _heading_ok(
    world: WorldSpec, xy: tuple[float, float], yaw: float, distances: tuple[float, ...], margin_m: float
) -> bool:
    for d in distances:
        p = (xy[0] + d * math.cos(yaw), xy[1] + d * math.sin(yaw))
        if not _inside_room(p, world.room.size_m, margin_m):
            return False
        if distance_to_rectangle(p, world.table.center_m, world.table.size_m) < HANDOVER_TABLE_MIN_M:
            return False
    return True


def _place_person(
    world: WorldSpec,
    rng: np.random.Generator,
    clearance_m: float,
    handover_distance_m: float,
    geofence_margin_m: float,
) -> tuple[tuple[float, float], float]:
    person = world.person
    table = world.table
    distances = (handover_distance_m, clearance_m + PRE_HANDOVER_EXTRA_M)
    half = np.array(world.room.size_m) / 2 - PERSON_ROOM_MARGIN_M
    lo = person.distance_from_table_m - person.distance_jitter_m
    hi = person.distance_from_table_m + person.distance_jitter_m
    for _ in range(_POSITION_TRIES):
        # Uniform over the room, kept when it is the right distance from the table's edge.
        xy = (float(rng.uniform(-half[0], half[0])), float(rng.uniform(-half[1], half[1])))
        if not lo <= distance_to_rectangle(xy, table.center_m, table.size_m) <= hi:
            continue
        if math.dist(xy, world.home_m) < PERSON_HOME_MIN_M:
            continue
        if (
            distance_to_rectangle(xy, table.center_m, table.size_m)
            < person.body_radius_m + PERSON_TABLE_EXTRA_M
        ):
            continue
        if any(math.dist(xy, place) < PERSON_PLACE_MIN_M for place in world.places.values()):
            continue
        if person.yaw_deg is not None:
            yaw = math.radians(person.yaw_deg)
            if _heading_ok(world, xy, yaw, distances, geofence_margin_m):
                return xy, math.atan2(math.sin(yaw), math.cos(yaw))
            continue
        for _ in range(_HEADING_TRIES):
            yaw = float(rng.uniform(-math.pi, math.pi))
            if _heading_ok(world, xy, yaw, distances, geofence_margin_m):
                return xy, yaw
    raise LayoutError(
        f"no place for the person {person.distance_from_table_m:g} +- {person.distance_jitter_m:g} m "
        "from the "
        f"table centre in a {world.room.size_m[0]:g} x {world.room.size_m[1]:g} m room that is "
        f"{PERSON_HOME_MIN_M:g} m from home and leaves room in front for the handover "
        f"({handover_distance_m:g} m) and the approach ({clearance_m + PRE_HANDOVER_EXTRA_M:g} m)"
        + (f" with the fixed heading {person.yaw_deg:g} deg" if person.yaw_deg is not None else "")
    )


def sample_layout(
    world: WorldSpec,
    rng: np.random.Generator,
    clearance_m: float = 1.0,
    handover_distance_m: float = 0.7,
    geofence_margin_m: float = 0.4,
    *,
    object_gap_m: float = 0.085,
    box_yaw_jitter_deg: float = 10.0,
) -> SceneLayout:
    """Draw a layout of `world` from `rng` under the rules in this module's docstring."""
    objects = _place_objects(world, rng, object_gap_m, box_yaw_jitter_deg)
    person_xy, person_yaw = _place_person(world, rng, clearance_m, handover_distance_m, geofence_margin_m)
    return SceneLayout(
        objects=objects,
        person_xy=(float(person_xy[0]), float(person_xy[1])),
        person_yaw_rad=float(person_yaw),
        home_m=(float(world.home_m[0]), float(world.home_m[1])),
        home_yaw_rad=math.atan2(
            world.table.center_m[1] - world.home_m[1], world.table.center_m[0] - world.home_m[0]
        ),
    )
