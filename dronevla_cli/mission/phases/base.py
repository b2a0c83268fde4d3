"""What every state behaviour is, and the helpers several phases share.

A behaviour's `enter()` runs once when its state is entered, `tick()` every control tick after: a tick
sets `ctx.setpoint` (or `ctx.velocity_cmd`) and returns the event to fire, or None. Memory a state
keeps between ticks lives in the behaviour's own small dataclass, made afresh by `enter()`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

import numpy as np

from dronevla_cli.control.grasp_geometry import grasp_pose, pre_grasp_position
from dronevla_cli.geometry import Geofence, quat_to_rotmat, wrap_angle
from dronevla_cli.mission.context import MissionContext
from dronevla_cli.perception.human import handover_pose
from dronevla_cli.planning.grid import OccupancyGrid
from dronevla_cli.planning.planner import build_room_grid
from dronevla_cli.types import TaskKind

POS_TOL_M = 0.05
YAW_TOL_RAD = math.radians(6)
PRE_HANDOVER_EXTRA_M = 0.3  # deliver leg ends this far beyond the clearance, in front of the person
PRE_HANDOVER_OFFSETS_DEG = (15, -15, 30, -30, 45, -45, 60, -60)  # bearings tried when in front is taken
# A handover pose this far beyond the clearance from every bystander: the guard's S for a bystander who
# stands (the clearance and its 0.08 m margin) and 0.07 m for the hover's drift and the estimate's jitter.
BYSTANDER_HANDOVER_MARGIN_M = 0.15
# The delivery leg's end, where the drone hovers and turns to the person, this far beyond the clearance from
# every bystander, where a bearing has room: seed 7473's bystander views read them 0.12-0.33 m nearer the
# drone than they stood (five back-offs at S = 1.08 m, hovering 1.19 m from their track, 1.20-1.27 m from
# them). As the back-off's end keeps from anyone else (separation.BACK_OFF_OTHERS_MARGIN_M).
BYSTANDER_PRE_HANDOVER_MARGIN_M = 0.3
# A leg that flies with what hangs below the drone this far above the tops of the table's objects may pass
# beside the table nearer than the table margin (`table_inflate_above_m`): the largest tracking error of
# the flown legs, 0.098 m (seed 7473's home_to_object leg), so the load never dips to the objects' tops.
OBJECTS_CLEAR_M = 0.1


class Behaviour:
    """One state's behaviour over the shared mission context."""

    def __init__(self, ctx: MissionContext) -> None:
        self.ctx = ctx

    def enter(self) -> None:
        """Once, on entering the state (after ctx.entry was reset)."""

    def tick(self) -> str | None:
        """Every control tick in the state: the event to fire, or None."""
        return None


def yaw_to(p_from: np.ndarray, p_to: np.ndarray) -> float:
    d = np.asarray(p_to[:2]) - np.asarray(p_from[:2])
    return math.atan2(d[1], d[0])


def settled(
    ctx: MissionContext, p_goal: np.ndarray, yaw_goal: float | None, tol_m: float = POS_TOL_M
) -> bool:
    """At `p_goal` (within `tol_m`), nearly still and, when given, facing `yaw_goal`."""
    ok = bool(np.linalg.norm(ctx.p - p_goal) < tol_m and np.linalg.norm(ctx.telemetry.v_world) < 0.12)
    if yaw_goal is not None:
        ok = ok and abs(float(wrap_angle(ctx.yaw - yaw_goal))) < YAW_TOL_RAD
    return ok


def room_grid(ctx: MissionContext, footprint_xy: np.ndarray | None = None,
              people_margin_m: float | None = None,
              table_inflate_m: float | None = None) -> OccupancyGrid:  # fmt: skip
    """The occupancy grid every leg is planned on: room, table (inflated by the table margin and the body, or
    by `table_inflate_m` where given: `table_inflate_above_m`) and every person (and, given, where the
    walking person is predicted to be: `separation.predicted_footprint`), each inflated by the clearance plus
    `people_margin_m` (default: the mission's planning margin)."""
    m = ctx.mission.safety
    room = ctx.world.room.size_m
    bounds = (-room[0] / 2, room[0] / 2, -room[1] / 2, room[1] / 2)
    keep_m = m.clearance_m + (m.plan_margin_m if people_margin_m is None else people_margin_m)
    people: list[tuple[Sequence[float], float]] = []
    for person in ctx.beliefs.wm.people:  # the person who asks and every bystander
        people.append((cast("Sequence[float]", person.p_xy), keep_m))
    for q in () if footprint_xy is None else footprint_xy:
        people.append((cast("Sequence[float]", q), keep_m))
    t = ctx.world.table
    inflate = table_inflate_m
    if inflate is None:
        inflate = m.table_margin_m + ctx.platform.vehicle.body_radius_m
    table = (t.center_m, t.size_m, 0.0, inflate)
    return build_room_grid(bounds, ctx.mission.planning.grid_resolution_m, m.geofence_margin_m, table, people)


def table_inflate_above_m(ctx: MissionContext, altitude_m: float) -> float | None:
    """How far from the table a leg at `altitude_m` may pass: the body radius (the rotors never over its top,
    whose light objects their wake would blow over: the paper's downwash), when the lowest thing the drone
    carries clears the tallest object's top by OBJECTS_CLEAR_M; None (the full table margin) when lower.

    The table margin keeps the body off the table's edge at the table's height; at transit altitude the
    body flies 0.55 m above its top, and the margin with the people's discs closed every way round the
    table (seeds 7473 and 7707 of --faults all: a bystander at one end, the person who asks by a side).
    What hangs lowest: the fingers, or the held object, gripped at its centre (`grasp_pose`), half its
    height below the grasp point; objects poke over the edge only by the gripper's reach past the body."""
    w, g = ctx.world, ctx.platform.gripper
    tops_z = w.table.height_m + max(o.height_m for o in w.objects)
    hang_m = max(g.finger_length_m, max((o.height_m for o in w.objects if o.graspable), default=0.0) / 2.0)
    lowest_z = altitude_m + float(g.offset_m[2]) - hang_m
    return ctx.platform.vehicle.body_radius_m if lowest_z - tops_z >= OBJECTS_CLEAR_M else None


def target_seen_recently(ctx: MissionContext, within_s: float | None = None) -> bool:
    within = ctx.mission.safety.detection_stale_s if within_s is None else within_s
    return ctx.t - ctx.beliefs.wm.target_last_seen_t <= within


def grasp_geometry(ctx: MissionContext) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(grasp pose p (3,), outward normal of the approach edge (2,), approach yaw) for the target."""
    p_obj = ctx.beliefs.wm.target_position()
    if p_obj is None:
        return None
    if ctx.beliefs.approach_normal is None:
        # Across the nearer long edge: the other one is out of the gripper's reach.
        ctx.beliefs.approach_normal = ctx.parts.table.nearest_edges(p_obj[:2])[0][1]
    n = ctx.beliefs.approach_normal
    p_grasp, yaw = grasp_pose(p_obj, n, ctx.platform.gripper.offset_m)
    return p_grasp, n, yaw


def pre_grasp(ctx: MissionContext) -> tuple[np.ndarray, float] | None:
    """(pre-grasp position (3,), yaw): the grasp pose backed off along the approach."""
    geo = grasp_geometry(ctx)
    if geo is None:
        return None
    p_grasp, n, yaw = geo
    return pre_grasp_position(p_grasp, n), yaw


def handover_target(ctx: MissionContext) -> tuple[np.ndarray, float] | None:
    """The paper's handover pose in front of the person, or where a wall or a bystander leaves no room for it
    there, at the nearest bearing around them that has room; None while their facing is unknown or no
    bearing has room inside the fence (one with room only near a bystander: the nearest such).

    The fence would otherwise hold the drone short of a pose in the wall, beside the person and nearer than
    the handover distance: with the person 0.7 m from a wall and facing it, the fence held the drone 0.48 m
    from them, its rotors in them (seed 7018 of --faults all)."""
    person = ctx.beliefs.wm.person
    if person is None or person.facing_yaw is None:
        return None
    h = ctx.mission.handover
    fence = Geofence.from_world(ctx.world, ctx.mission)
    poses = [handover_pose(person.p_xy, yaw, h.distance_m, h.chest_height_m)
             for yaw in _bearings(person.facing_yaw, person.facing_square)]  # fmt: skip
    in_fence = [pose for pose in poses if fence.contains_xy(pose[0][:2])]
    # Of those, first one clear of everyone else: a bystander beside the person who asks is kept at the full
    # clearance, and a pose inside their S has the guard back off from it again and again until the mission
    # gives up (seed 7508: a bystander 1.12 m from the pose in front, four back-offs, then abort).
    keep_m = ctx.mission.safety.clearance_m + BYSTANDER_HANDOVER_MARGIN_M
    others = [b.p_xy for b in ctx.beliefs.wm.people if b is not person]
    clear = [pose for pose in in_fence if all(np.hypot(*(pose[0][:2] - q)) >= keep_m for q in others)]
    return clear[0] if clear else (in_fence[0] if in_fence else None)


def pre_handover(ctx: MissionContext) -> tuple[np.ndarray, float] | None:
    """Where the delivery leg ends: in front of the person, beyond the clearance, at transit altitude."""
    person = ctx.beliefs.wm.person
    if person is None or person.facing_yaw is None:
        return None
    safety = ctx.mission.safety
    d = safety.clearance_m + safety.plan_margin_m + PRE_HANDOVER_EXTRA_M
    alt = ctx.mission.altitudes.transit_m
    # No room straight in front of them (the table, a wall): the nearest free bearing around them at the
    # same distance. Else the planner would end the leg at the nearest free cell, the handover would find
    # the drone short of this point and plan the leg again, to the same cell, forever (seed 4).
    bearings = _bearings(person.facing_yaw, person.facing_square)
    poses = [handover_pose(person.p_xy, yaw, d, alt) for yaw in bearings]
    free = [pre for pre in poses if _reachable(ctx, pre[0])]
    # Of those, the first well clear of every bystander, where one is.
    keep_m = safety.clearance_m + BYSTANDER_PRE_HANDOVER_MARGIN_M
    others = [b.p_xy for b in ctx.beliefs.wm.people if b is not person]
    clear = [pre for pre in free if all(np.hypot(*(pre[0][:2] - q)) >= keep_m for q in others)]
    if clear or free:
        return clear[0] if clear else free[0]
    return handover_pose(person.p_xy, person.facing_yaw, d, alt)


def _bearings(facing_yaw: float, facing_square: bool) -> list[float]:
    """Bearings from the person to hand over at, in order: their facing; turned round where the facing is
    provisional (only side-on views so far: its sign is the doubtful part; flying there, the drone sees
    them from the front, and the facing follows); then PRE_HANDOVER_OFFSETS_DEG around it."""
    flipped = [] if facing_square else [float(wrap_angle(facing_yaw + math.pi))]
    around = [float(wrap_angle(facing_yaw + math.radians(off))) for off in PRE_HANDOVER_OFFSETS_DEG]
    return [float(facing_yaw), *flipped, *around]


def _reachable(ctx: MissionContext, p_xy: np.ndarray) -> bool:
    """A free cell of the planner's own map: inside the geofence, clear of the table and the person."""
    grid = room_grid(ctx)
    return grid.is_free(grid.world_to_cell((float(p_xy[0]), float(p_xy[1]))))


def place_xy(ctx: MissionContext) -> np.ndarray:
    """Where a fetch-to-place task sets the object down (the launch checks the place exists)."""
    if ctx.task.place is None:
        raise KeyError("the fetch-to-place task names no place")
    return np.array(ctx.world.places[ctx.task.place])


def held_object_world(ctx: MissionContext) -> np.ndarray:
    """Where the held object is: the grasp point, from the vehicle's pose."""
    R = quat_to_rotmat(ctx.telemetry.q_world_body)  # noqa: N806
    return np.asarray(ctx.p + R @ np.asarray(ctx.platform.gripper.offset_m), dtype=float)


def refuse(ctx: MissionContext, why: str) -> str:
    """End a mission that must not fly (or fly on) for `why`: outcome `refused`, then abort."""
    ctx.model.outcome = ctx.model.outcome or "refused"
    ctx.model.reason = ctx.model.reason or why
    return "abort"


def after_delivery(ctx: MissionContext) -> str:
    """`next_task` when the queue has another object and this one was released, else `next`."""
    queue = ctx.queue
    if queue is None:
        return "next"
    t0 = queue.current.t_start if queue.current is not None else None
    released = ctx.beliefs.released_at is not None and t0 is not None and ctx.beliefs.released_at.t >= t0
    if ctx.task.kind == TaskKind.FETCH_TO_PLACE:
        released = True  # deliver_place only ends after opening the gripper at the place
    more = queue.finish_current(ctx, "delivered" if released else "aborted")
    return "next_task" if more and released else "next"
