"""What can exist and fly: the geometry and masses of a platform, a world and a mission, checked before
anything is built or flies.

    from dronevla_cli.feasibility import check_world
    check_world(platform, world, "config/worlds/lab.yaml")   # ConfigError: file:line: field: message

Each rule returns (field path, message); the caller adds the file and the field's line. Comparisons are
written so that a NaN fails them (`not (x <= limit)`), though the loaders refuse NaN already.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import suppress
from pathlib import Path

from dronevla_cli.config import ConfigError, MissionSpec, ObjectSpec, PlatformConfig, WorldSpec
from dronevla_cli.geometry import FENCE_CEILING_M, Geofence
from dronevla_cli.yaml_load import YamlError, read_yaml

GRAVITY_M_S2 = 9.81
THRUST_MARGIN = 1.5  # the motors' total thrust over the loaded weight: room to climb, tilt and reject a gust
ROOM_MIN_M, ROOM_MAX_M = 2.5, 200.0  # each side of the room
ROOM_HEIGHT_MIN_M = 1.8
BODY_RADIUS_MAX_M = 1.0
VEHICLE_MASS_MAX_KG = 25.0  # a "small UAV": the sim and controller are tuned for 0.5-5 kg
OBJECT_HEIGHT_MAX_M = 0.6

Problem = tuple[tuple, str]


def _inside(xy, half_x: float, half_y: float) -> bool:
    return abs(xy[0]) <= half_x and abs(xy[1]) <= half_y  # False for NaN


def _grasp_width_m(o: ObjectSpec) -> float:
    """The width the fingers close across: a box is turned so they close across its narrower side."""
    return min(o.size_m[0], o.size_m[1]) if o.shape == "box" else 2 * o.size_m[0]


def platform_problems(p: PlatformConfig) -> Iterator[Problem]:
    v = p.vehicle
    if not v.mass_kg <= VEHICLE_MASS_MAX_KG:
        yield ("vehicle", "mass_kg"), f"{v.mass_kg:g} kg is more than the {VEHICLE_MASS_MAX_KG:g} kg allowed"
    total_n, weight_n = 4 * v.max_thrust_per_motor_n, v.mass_kg * GRAVITY_M_S2
    if not total_n >= THRUST_MARGIN * weight_n:
        yield (("vehicle", "max_thrust_per_motor_n"),
               f"4 motors x {v.max_thrust_per_motor_n:g} N = {total_n:.3g} N cannot lift {v.mass_kg:g} kg "
               f"({weight_n:.3g} N) with the {THRUST_MARGIN:g}x margin a controller needs")  # fmt: skip
    if not v.body_radius_m <= BODY_RADIUS_MAX_M:
        yield ("vehicle", "body_radius_m"), f"{v.body_radius_m:g} m is more than {BODY_RADIUS_MAX_M:g} m"
    if not v.arm_length_m <= v.body_radius_m:
        yield ("vehicle", "arm_length_m"), f"{v.arm_length_m:g} m is longer than body_radius_m"
    yield from _frame_problems(p)
    near, far = p.camera.depth_range_m
    if not 0 < near < far:
        yield ("camera", "depth_range_m"), f"needs 0 < near < far, got [{near:g}, {far:g}]"


def _frame_problems(p: PlatformConfig) -> Iterator[Problem]:
    """The gripper where the frame can carry it: ahead of the body, and close enough that the simulated
    frame's mass distribution exists (its inertia satisfies the triangle inequality, as MuJoCo requires)."""
    from dronevla_cli.airframe import DroneGeometry

    gx = p.gripper.offset_m[0]
    if not 0 < gx <= 0.6:
        yield ("gripper", "offset_m"), f"the grasp point must be 0-0.6 m ahead of the body, not {gx:g} m"
        return
    try:
        g = DroneGeometry.from_config(p.vehicle, p.gripper, p.camera)
    except ValueError as exc:
        yield ("vehicle", "mass_kg"), str(exc)
        return
    a, b, c = g.body_inertia
    if not (a + b >= c and b + c >= a and a + c >= b):
        yield (
            ("gripper", "offset_m"),
            f"{list(p.gripper.offset_m)} m is too far from the body for a "
            f"{p.vehicle.mass_kg:g} kg frame (no such mass distribution)",
        )


def world_problems(w: WorldSpec, p: PlatformConfig) -> Iterator[Problem]:
    sx, sy = w.room.size_m
    if not (ROOM_MIN_M <= sx <= ROOM_MAX_M and ROOM_MIN_M <= sy <= ROOM_MAX_M):
        yield ("room", "size_m"), f"each side must be {ROOM_MIN_M:g}-{ROOM_MAX_M:g} m, got [{sx:g}, {sy:g}]"
        return  # everything else is measured against the room
    if not w.room.height_m >= ROOM_HEIGHT_MIN_M:
        yield ("room", "height_m"), f"{w.room.height_m:g} m is lower than {ROOM_HEIGHT_MIN_M:g} m"
        return
    r = p.vehicle.body_radius_m
    if not _inside(w.home_m, sx / 2 - r, sy / 2 - r):
        yield ("home_m",), f"{list(w.home_m)} is not inside the room ({sx:g} x {sy:g} m, centred) by {r:g} m"
    for name, xy in w.places.items():
        if not _inside(xy, sx / 2 - r, sy / 2 - r):
            yield ("places", name), f"{list(xy)} is not inside the room ({sx:g} x {sy:g} m, centred)"
    yield from _table_problems(w, p)


def _table_problems(w: WorldSpec, p: PlatformConfig) -> Iterator[Problem]:
    t, (sx, sy) = w.table, w.room.size_m
    (cx, cy), (tx, ty) = t.center_m, t.size_m
    if not (tx > 0 and ty > 0):
        yield ("table", "size_m"), f"must be positive, got [{tx:g}, {ty:g}]"
        return
    if not (abs(cx) + tx / 2 <= sx / 2 and abs(cy) + ty / 2 <= sy / 2):
        yield ("table", "center_m"), "the table does not fit inside the room there"
    if not t.height_m <= w.room.height_m - 1.0:
        yield (("table", "height_m"),
               f"{t.height_m:g} m leaves less than 1 m under the {w.room.height_m:g} m ceiling")  # fmt: skip
    if not t.edge_band_m < min(tx, ty) / 2:
        yield ("table", "edge_band_m"), f"{t.edge_band_m:g} m is more than half the table's depth"
    from dronevla_cli.geometry import distance_to_rectangle

    if not distance_to_rectangle(w.home_m, t.center_m, t.size_m) > p.vehicle.body_radius_m:
        yield ("home_m",), "home is under (or touching) the table"
    for i, o in enumerate(w.objects):
        yield from (((("objects", i, *f)), m) for f, m in _object_problems(o, w, p))


def _object_problems(o: ObjectSpec, w: WorldSpec, p: PlatformConfig) -> Iterator[Problem]:
    t = w.table
    if not 2 * o.footprint_radius_m < min(t.size_m):
        yield ("size_m",), f"{o.name}: {2 * o.footprint_radius_m:.3g} m across does not fit on the table"
    if not o.height_m <= min(OBJECT_HEIGHT_MAX_M, w.room.height_m - t.height_m - 0.5):
        yield ("size_m",), f"{o.name}: {o.height_m:.3g} m tall does not fit between the table and the ceiling"
    if not o.graspable:
        return
    if not _grasp_width_m(o) <= p.gripper.max_opening_m - 0.01:
        yield (("size_m",), f"{o.name}: {_grasp_width_m(o):.3g} m wide does not fit the gripper's "
                            f"{p.gripper.max_opening_m:g} m opening (or set graspable: false)")  # fmt: skip
    total_n = 4 * p.vehicle.max_thrust_per_motor_n
    loaded_n = (p.vehicle.mass_kg + o.mass_kg) * GRAVITY_M_S2
    if not total_n >= THRUST_MARGIN * loaded_n:
        yield (("mass_kg",), f"{o.name}: {o.mass_kg:g} kg is too heavy: the vehicle's {total_n:.3g} N cannot "
                             f"lift {loaded_n:.3g} N with the {THRUST_MARGIN:g}x margin")  # fmt: skip


def mission_problems(m: MissionSpec, w: WorldSpec, p: PlatformConfig) -> Iterator[Problem]:
    sx, sy = w.room.size_m
    fence = m.safety.geofence_margin_m
    if not fence + p.vehicle.body_radius_m < min(sx, sy) / 2 - 0.5:
        yield (("safety", "geofence_margin_m"),
               f"{fence:g} m leaves less than 1 m of the {sx:g} x {sy:g} m room to fly in")  # fmt: skip
    elif not Geofence.from_world(w, m).contains_xy(w.home_m):
        yield ("safety", "geofence_margin_m"), f"home {list(w.home_m)} is outside the fence ({fence:g} m in)"
    # The geofence's top, not the ceiling: an altitude above it would be clamped down in flight.
    top = Geofence.from_world(w, m).z_max
    for key in ("takeoff_m", "survey_m", "transit_m"):
        z = getattr(m.altitudes, key)
        if not z <= top:
            yield (
                ("altitudes", key),
                f"{z:g} m is above the geofence's top, {FENCE_CEILING_M:g} m under the ceiling",
            )
    if not m.altitudes.survey_m > w.table.height_m + 0.3:
        yield ("altitudes", "survey_m"), f"{m.altitudes.survey_m:g} m is not 0.3 m above the table"


def _raise(problems: list[Problem], path: Path | str | None) -> None:
    if not problems:
        return
    lines: dict[tuple, int] = {}
    if path is not None:
        with suppress(YamlError):  # it was read once already; a line number is all we want here
            lines = read_yaml(path).lines
    out = []
    for field, msg in problems:
        key = tuple(field)
        while key and key not in lines:
            key = key[:-1]
        where = f"{path}:{lines.get(key, 1)}" if path is not None else "(defaults)"
        out.append(f"{where}: {'.'.join(str(f) for f in field)}: {msg}")
    raise ConfigError(path or "", out)


def check_platform(p: PlatformConfig, path: Path | str | None) -> None:
    _raise(list(platform_problems(p)), path)


def check_world(p: PlatformConfig, w: WorldSpec, path: Path | str | None) -> None:
    _raise(list(world_problems(w, p)), path)


def check_mission(m: MissionSpec, w: WorldSpec, p: PlatformConfig, path: Path | str | None) -> None:
    _raise(list(mission_problems(m, w, p)), path)
