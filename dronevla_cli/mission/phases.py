"""What the drone does in each state: `enter_<state>(ctx)` once, then `tick_<state>(ctx)` every control tick.

A tick sets `ctx.setpoint` (or `ctx.velocity_cmd`) and returns the name of an event to fire, or None.
Phases use only perception outputs, the world model and telemetry: never the simulator.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from dronevla_cli.control.ibvs import ibvs_velocity
from dronevla_cli.control.pbvs import pbvs_velocity
from dronevla_cli.control.trajectory import PathFollower
from dronevla_cli.geometry import Geofence, quat_to_rotmat, transform_points, wrap_angle
from dronevla_cli.mission.context import MissionContext
from dronevla_cli.mission.graspability import refusal_for_label, refusal_for_query
from dronevla_cli.mission.guards import GUARD_MARGIN_M, landing_bound_s, takeover_bound_s
from dronevla_cli.mission.separation import back_off_velocity, slow_factor
from dronevla_cli.mission.separation import for_context as separation_for
from dronevla_cli.mission.world_model import box_half_width_m
from dronevla_cli.perception.human import handover_pose, torso_center
from dronevla_cli.perception.localize import deproject, robust_box_depth
from dronevla_cli.planning.planner import PlanningError, build_room_grid
from dronevla_cli.record.metrics import GRASP_DECISION
from dronevla_cli.types import GripperCommand, Path, Setpoint, TaskKind

POS_TOL_M = 0.05
YAW_TOL_RAD = math.radians(6)
GRASP_STANDOFF_M = 0.25  # pre-grasp pose: this far back from the grasp pose, along the approach
PRE_HANDOVER_EXTRA_M = 0.3  # deliver leg ends this far beyond the clearance, in front of the person


def _yaw_to(p_from: np.ndarray, p_to: np.ndarray) -> float:
    d = np.asarray(p_to[:2]) - np.asarray(p_from[:2])
    return math.atan2(d[1], d[0])


MAX_BACK_OFFS = 4  # person-too-close back-offs in one mission before it gives up and returns

HAND_KEYPOINTS = tuple(
    f"{side}_{part}" for side in ("left", "right") for part in ("wrist", "index", "pinky", "thumb")
)


def _settled(
    ctx: MissionContext, p_goal: np.ndarray, yaw_goal: float | None, tol_m: float = POS_TOL_M
) -> bool:
    ok = np.linalg.norm(ctx.p - p_goal) < tol_m and np.linalg.norm(ctx.tel.v_world) < 0.12
    if yaw_goal is not None:
        ok = ok and abs(wrap_angle(ctx.yaw - yaw_goal)) < YAW_TOL_RAD
    return bool(ok)


class Phases:
    """The behaviour of every state of the mission machine."""

    def __init__(self, ctx: MissionContext):
        self.ctx = ctx

    # ---- helpers -----------------------------------------------------------------------------------

    def grid(self):
        ctx = self.ctx
        m = ctx.mission.safety
        room = ctx.world.room.size_m
        bounds = (-room[0] / 2, room[0] / 2, -room[1] / 2, room[1] / 2)
        people = []
        if ctx.wm.person is not None:
            people.append((ctx.wm.person.p_xy, m.clearance_m + m.plan_margin_m))
        t = ctx.world.table
        inflate = m.table_margin_m + ctx.platform.vehicle.body_radius_m
        table = (t.center_m, t.size_m, 0.0, inflate)
        res_m = ctx.mission.planning.grid_resolution_m
        return build_room_grid(bounds, res_m, m.geofence_margin_m, table, people)

    def plan_leg(self, leg: str, goal_xy: np.ndarray, final_yaw: float | None = None) -> PathFollower | None:
        """Plan from here to `goal_xy` at transit altitude and start following it; None if impossible."""
        ctx = self.ctx
        alt = ctx.mission.altitudes.transit_m
        start = np.array([ctx.p[0], ctx.p[1], alt])
        goal = np.array([goal_xy[0], goal_xy[1], alt])
        try:
            path = ctx.planner.plan(self.grid(), start, goal, alt, leg)
        except PlanningError as exc:
            ctx.log_event("planning_failed", leg=leg, reason=str(exc))
            ctx.model.reason = ctx.model.reason or f"no safe path for the {leg} leg: {exc}"
            return None
        # The planned polyline starts at transit altitude; begin it from where the drone is.
        wps = (
            np.vstack([ctx.p, path.waypoints])
            if np.linalg.norm(ctx.p - path.waypoints[0]) > 0.02
            else path.waypoints
        )
        path = Path(leg=leg, waypoints=wps, cost_m=path.cost_m)
        ctx.log_path(path)
        ctx.scratch["person_at_plan"] = None if ctx.wm.person is None else ctx.wm.person.p_xy.copy()
        ctx.active_leg = (leg, path.waypoints)
        return PathFollower(path, ctx.t, ctx.mission.speeds.cruise_m_s, final_yaw_rad=final_yaw)

    def follow(self, leg: str, goal_xy: np.ndarray, final_yaw: float | None = None) -> str | None:
        """Tick of a transit leg: follow the plan, replan when the person moved, `next` at the end."""
        ctx = self.ctx
        follower: PathFollower | None = ctx.scratch.get("follower")
        moved = False
        if follower is not None and ctx.wm.person is not None:
            at_plan = ctx.scratch.get("person_at_plan")
            moved = at_plan is None or float(np.linalg.norm(ctx.wm.person.p_xy - at_plan)) > 0.3
        # The goal itself can move (the person turned, so the point in front of them did).
        goal_moved = (
            follower is not None and float(np.linalg.norm(ctx.scratch["goal_at_plan"] - goal_xy)) > 0.3
        )
        if follower is None or moved or goal_moved:
            if moved or goal_moved:
                ctx.log_event("replan", leg=leg, reason="the person moved" if moved else "the goal moved")
            ctx.scratch["goal_at_plan"] = np.asarray(goal_xy, dtype=float).copy()
            follower = self.plan_leg(leg, goal_xy, final_yaw)
            if follower is None:
                return "abort"
            ctx.scratch["follower"] = follower
            ctx.scratch["follow_lag_s"], ctx.scratch["follow_last_t"] = 0.0, ctx.t
        # The leg's own clock runs slower near the separation distance: the drone slows rather than trip it.
        scale = slow_factor(ctx, GUARD_MARGIN_M, ctx.scratch.get("follow_scale", 1.0))
        ctx.scratch["follow_scale"] = scale
        if scale < 1.0:
            ctx.scratch["follow_lag_s"] += (ctx.t - ctx.scratch["follow_last_t"]) * (1.0 - scale)
        ctx.scratch["follow_last_t"] = ctx.t
        t_leg = ctx.t - ctx.scratch["follow_lag_s"]
        sp = follower.setpoint(t_leg)
        ctx.setpoint = sp if scale >= 1.0 or sp.v_world is None else replace(sp, v_world=sp.v_world * scale)
        if follower.finished(t_leg):
            # Settle on the pose the plan ends in: the goal's yaw keeps drifting with the person's
            # estimated facing, and chasing it here would never settle (the alignment phase does).
            end = follower.path.waypoints[-1]
            if _settled(ctx, end, follower.final_yaw, tol_m=0.08):
                ctx.active_leg = None
                return "next"
        return None

    def target_xyz(self) -> np.ndarray | None:
        return self.ctx.wm.target_position()

    def grasp_geometry(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(grasp pose p (3,), outward normal of the approach edge (2,), approach yaw) for the target."""
        ctx = self.ctx
        p_obj = self.target_xyz()
        if p_obj is None or ctx.table is None:
            return None
        if ctx.approach_normal is None:
            # Across the nearer long edge: the other one is out of the gripper's reach.
            ctx.approach_normal = ctx.table.nearest_edges(p_obj[:2])[0][1]
        n = ctx.approach_normal
        g = ctx.platform.gripper.offset_m
        p_grasp = np.array([p_obj[0] + n[0] * g[0], p_obj[1] + n[1] * g[0], p_obj[2] - g[2]])
        return p_grasp, n, math.atan2(-n[1], -n[0])

    def pre_grasp(self) -> tuple[np.ndarray, float] | None:
        geo = self.grasp_geometry()
        if geo is None:
            return None
        p_grasp, n, yaw = geo
        p = p_grasp.copy()
        p[:2] += n * GRASP_STANDOFF_M
        return p, yaw

    def handover_target(self) -> tuple[np.ndarray, float] | None:
        ctx = self.ctx
        person = ctx.wm.person
        if person is None or person.facing_yaw is None:
            return None
        h = ctx.mission.handover
        return handover_pose(person.p_xy, person.facing_yaw, h.distance_m, h.chest_height_m)

    def pre_handover(self) -> tuple[np.ndarray, float] | None:
        ctx = self.ctx
        person = ctx.wm.person
        if person is None or person.facing_yaw is None:
            return None
        d = ctx.mission.safety.clearance_m + ctx.mission.safety.plan_margin_m + PRE_HANDOVER_EXTRA_M
        p, yaw = handover_pose(person.p_xy, person.facing_yaw, d, ctx.mission.altitudes.transit_m)
        return p, yaw

    def held_object_world(self) -> np.ndarray:
        """Where the held object is: the grasp point, from the vehicle's pose."""
        ctx = self.ctx
        R = quat_to_rotmat(ctx.tel.q_world_body)  # noqa: N806
        return ctx.p + R @ np.asarray(ctx.platform.gripper.offset_m)

    def target_seen_recently(self, within_s: float | None = None) -> bool:
        ctx = self.ctx
        within = ctx.mission.safety.detection_stale_s if within_s is None else within_s
        return ctx.t - ctx.wm.target_last_seen_t <= within

    # ---- phases ------------------------------------------------------------------------------------

    def enter_preflight(self) -> None:
        self.ctx.log_event("preflight", battery=self.ctx.tel.battery_frac)

    def tick_preflight(self) -> str | None:
        ctx = self.ctx
        reserve = ctx.mission.safety.battery_reserve_frac
        if ctx.tel.battery_frac <= reserve + 0.05:
            ctx.log_event("preflight_failed", reason=f"battery {ctx.tel.battery_frac:.0%} is at the reserve")
            return "abort"
        if ctx.queue is None and ctx.task.target_query:  # the world's layout names the object: check it now
            why = refusal_for_query(ctx.task.target_query, ctx.world, ctx.platform)
            if why is not None:
                ctx.log_event("refused", target=ctx.task.target_query, reason=why)
                return self._refuse(why)
        ctx.home_xy = ctx.p[:2].copy()
        check_gripper = getattr(ctx.vehicle, "check_gripper", None)
        if check_gripper is not None and not ctx.scratch.get("gripper_checked"):
            problem = check_gripper()  # on the ground, before arming: a mission that cannot grasp never flies
            if problem:
                ctx.log_event("preflight_failed", reason=problem)
                ctx.model.reason = problem
                return "abort"
            ctx.scratch["gripper_checked"] = True
        ctx.vehicle.arm()
        return "next"

    def enter_takeoff(self) -> None:
        self.ctx.vehicle.takeoff(self.ctx.mission.altitudes.takeoff_m)

    def tick_takeoff(self) -> str | None:
        ctx = self.ctx
        goal = np.array([ctx.home_xy[0], ctx.home_xy[1], ctx.mission.altitudes.takeoff_m])
        return "next" if _settled(ctx, goal, None, tol_m=0.1) else None

    # survey: a full turn at the first view, a sweep facing the table at each further view
    def enter_survey_scan(self) -> None:
        ctx = self.ctx
        ctx.scratch["p"] = np.array([ctx.p[0], ctx.p[1], ctx.mission.altitudes.survey_m])
        ctx.scratch["yaw0"] = ctx.yaw
        ctx.scratch["turned"] = 0.0
        ctx.scratch["last_yaw"] = ctx.yaw
        if ctx.survey_view == 0:
            ctx.scratch["span"] = 2 * math.pi
            ctx.scratch["start_yaw"] = ctx.yaw
        else:
            face = _yaw_to(ctx.p, np.array(ctx.world.table.center_m))
            ctx.scratch["span"] = math.radians(100)
            ctx.scratch["start_yaw"] = face - 0.5 * ctx.scratch["span"]
        ctx.log_event("survey_view", view=ctx.survey_view, at=ctx.scratch["p"].round(2).tolist())

    def tick_survey_scan(self) -> str | None:
        ctx = self.ctx
        s = ctx.scratch
        if not s.get("at_start"):
            ctx.setpoint = Setpoint(s["p"], s["start_yaw"])
            if _settled(ctx, s["p"], s["start_yaw"], tol_m=0.1):
                s["at_start"] = True
                s["t_scan"] = ctx.t
            return None
        rate = ctx.mission.speeds.survey_yaw_rate_rad_s
        progress = min(s["span"], rate * (ctx.t - s["t_scan"]))
        ctx.setpoint = Setpoint(s["p"], float(wrap_angle(s["start_yaw"] + progress)))
        if progress >= s["span"]:
            ctx.survey_view += 1
            if ctx.survey_view < ctx.mission.survey_views and self.next_view_xy() is not None:
                return "next"
            ctx.log_event(
                "survey_done",
                seen=ctx.wm.seen_summary(),
                person=None if ctx.wm.person is None else ctx.wm.person.p_xy.round(2).tolist(),
            )
            if ctx.task.kind == TaskKind.SURVEY:
                ctx.model.delivered = True
                ctx.model.outcome = "surveyed"
            return "surveyed"
        return None

    def next_view_xy(self) -> np.ndarray | None:
        """The next survey viewpoint: 1.8 m from the table centre, clear of the person, far from views so far."""
        ctx = self.ctx
        c = np.array(ctx.world.table.center_m)
        fence = Geofence.from_world(ctx.world, ctx.mission)
        candidates = []
        for k in range(16):
            a = 2 * math.pi * k / 16
            p = c + 1.9 * np.array([math.cos(a), math.sin(a)])
            if not fence.contains_xy(p, inset_m=0.2):
                continue
            if (
                ctx.person_distance(p)
                < ctx.mission.safety.clearance_m + ctx.mission.safety.plan_margin_m + 0.3
            ):
                continue
            spread = float(np.linalg.norm(p - ctx.home_xy))
            candidates.append((spread, p))
        if not candidates:
            return None
        return max(candidates, key=lambda c: c[0])[1]

    def enter_survey_move(self) -> None:
        self.ctx.scratch["goal"] = self.next_view_xy()

    def tick_survey_move(self) -> str | None:
        ctx = self.ctx
        goal = ctx.scratch["goal"]
        if goal is None:  # no viewpoint clear of the person: scan from here
            return "next_view"
        face = _yaw_to(goal, np.array(ctx.world.table.center_m))
        event = self.follow("survey", goal, final_yaw=face)
        return "next_view" if event == "next" else event

    def enter_locate(self) -> None:
        pass

    def tick_locate(self) -> str | None:
        ctx = self.ctx
        queue = ctx.queue
        label = queue.locate(ctx) if queue is not None else ctx.wm.choose_target()
        seen = ctx.wm.seen_summary()
        if label is None:
            query = ctx.task.target_query if queue is None else queue.current.request.phrase
            ctx.log_event("target_not_found", query=query, seen=seen)
            # Another viewpoint may see what this one could not (an object hidden behind another).
            if ctx.resurvey_count < ctx.mission.retries.resurvey:
                ctx.resurvey_count += 1
                return "resurvey"
            if queue is not None:
                ctx.model.reason = ctx.model.reason or queue.current.resolution.reason
                if queue.finish_current(ctx, "not_found"):
                    return None  # locate the next task on the next tick
                return "not_found" if not ctx.model.delivered else "abort"
            ctx.model.reason = (f"nothing seen matches {ctx.task.target_query!r}; seen: "
                                + (", ".join(seen) if seen else "nothing"))  # fmt: skip
            return "not_found"
        why = refusal_for_label(label, ctx.world, ctx.platform)
        if why is not None:  # seen now, and not an object the gripper can take: no approach is flown
            ctx.log_event("refused", target=label, reason=why)
            if queue is not None and queue.finish_current(ctx, "refused"):
                ctx.model.reason = ctx.model.reason or why
                return None  # locate the next task on the next tick
            return self._refuse(why)
        if queue is not None:
            ctx.task = queue.task_for(ctx, label)
        needs_person = ctx.task.kind == TaskKind.FETCH_TO_PERSON
        if needs_person and (ctx.wm.person is None or ctx.wm.person.facing_yaw is None):
            ctx.log_event("person_not_found")
            if ctx.resurvey_count < ctx.mission.retries.resurvey:
                ctx.resurvey_count += 1
                return "resurvey"
            ctx.model.reason = "no person seen to hand the object to"
            return "abort"
        ctx.wm.target_label = label
        est = ctx.wm.objects.estimate(label)
        ctx.target_estimate_at_locate = est[0].copy()
        ctx.log_event("target_located", label=label, query=ctx.task.target_query, p_world=est[0],
                      views=est[1], sigma_m=round(est[2], 4))  # fmt: skip
        return "next"

    def _refuse(self, why: str) -> str:
        ctx = self.ctx
        ctx.model.outcome = ctx.model.outcome or "refused"
        ctx.model.reason = ctx.model.reason or why
        return "abort"

    def enter_plan(self) -> None:
        pass

    def tick_plan(self) -> str | None:
        """Plan every leg once for the record (each transit replans from where the drone is)."""
        ctx = self.ctx
        pre = self.pre_grasp()
        if pre is None:
            return "abort"
        grid = self.grid()
        alt = ctx.mission.altitudes.transit_m
        legs = [("home_to_object", ctx.p[:2], pre[0][:2])]
        last = pre[0][:2]
        if ctx.task.kind == TaskKind.FETCH_TO_PERSON:
            ph = self.pre_handover()
            if ph is None:
                return "abort"
            legs.append(("object_to_person", last, ph[0][:2]))
            last = ph[0][:2]
        elif ctx.task.kind == TaskKind.FETCH_TO_PLACE:
            place = np.array(ctx.world.places[ctx.task.place])
            legs.append(("object_to_place", last, place))
            last = place
        legs.append(("to_home", last, ctx.home_xy))
        for leg, a, b in legs:
            try:
                path = ctx.planner.plan(grid, np.array([*a, alt]), np.array([*b, alt]), alt, leg)
            except PlanningError as exc:
                ctx.log_event("planning_failed", leg=leg, reason=str(exc))
                ctx.model.reason = str(exc)
                return "abort"
            ctx.log_event("planned", leg=leg, length_m=round(path.length_m, 3), waypoints=len(path.waypoints))
        return "next"

    def enter_approach_transit(self) -> None:
        pass

    def tick_approach_transit(self) -> str | None:
        pre = self.pre_grasp()
        if pre is None:
            return "abort"
        return self.follow("home_to_object", pre[0][:2], final_yaw=pre[1])

    def enter_approach_align(self) -> None:
        pass

    def tick_approach_align(self) -> str | None:
        """PBVS to the pre-grasp pose, refining the target's position from every fresh view."""
        ctx = self.ctx
        if not self.target_seen_recently() and ctx.in_state_s > ctx.mission.safety.detection_stale_s:
            return "target_lost"
        pre = self.pre_grasp()
        if pre is None:
            return "target_lost"
        p_goal, yaw_goal = pre
        ctx.velocity_cmd = pbvs_velocity(ctx.p, ctx.yaw, p_goal, yaw_goal, gain=1.2,
                                         max_speed_m_s=ctx.mission.speeds.approach_m_s)  # fmt: skip
        if _settled(ctx, p_goal, yaw_goal) and self.target_seen_recently(0.5):
            return "next"
        return None

    def enter_grasp_servo(self) -> None:
        self.ctx.vehicle.gripper(GripperCommand.OPEN)
        self.ctx.scratch["v_align"] = np.zeros(3)

    def tick_grasp_servo(self) -> str | None:
        """Creep in along the approach; IBVS keeps the target on the grasp point's line; close on policy."""
        ctx = self.ctx
        if not self.target_seen_recently():
            return "target_lost"
        geo = self.grasp_geometry()
        if geo is None:
            return "target_lost"
        p_grasp, n, yaw = geo
        forward = -np.array([n[0], n[1], 0.0])
        det, frame = ctx.wm.target_detection, ctx.wm.target_frame
        if ctx.frame is not None and frame is ctx.frame and det is not None:
            action = ctx.grasp_policy.act(frame, ctx.task.target_query or "", detection=det)
            ctx.log_message(GRASP_DECISION, {"frame_t": frame.t, "command": action.command.value,
                                                "confidence": action.confidence, "reason": action.reason,
                                                "box_xyxy": det.box_xyxy, "label": det.label,
                                                "score": det.score, "query": det.query,
                                                **action.details})  # fmt: skip
            if action.details.get("veto"):
                ctx.log_event("grasp_veto", vla_command="close", reason=action.reason)
            if action.command == GripperCommand.CLOSE:
                ctx.log_event("grasp_decision", command="close", confidence=round(action.confidence, 3),
                              reason=action.reason, **action.details)  # fmt: skip
                return "next"
            p_g = self.target_in_gripper(frame, det)
            if p_g is not None:
                ctx.scratch["along_m"] = float(p_g[0])
                # s* is where the target appears once it is dead ahead of the grasp point at its
                # current distance: e = s - s* is then zero exactly when only forward motion remains.
                p_star_cam = transform_points(self.T_cam_gripper, np.array([p_g[0], 0.0, 0.0]))
                s_star = (frame.intrinsics.fx * p_star_cam[0] / p_star_cam[2] + frame.intrinsics.cx,
                          frame.intrinsics.fy * p_star_cam[1] / p_star_cam[2] + frame.intrinsics.cy)  # fmt: skip
                depth = robust_box_depth(frame.depth_m, det.box_xyxy)
                if depth is not None:
                    v_ibvs, _ = ibvs_velocity(
                        [det.center_px],
                        [s_star],
                        [depth],
                        frame.intrinsics,
                        frame.T_world_cam,
                        gain=0.8,
                        max_speed_m_s=0.12,
                        use_yaw=False,
                    )
                    ctx.scratch["v_align"] = v_ibvs - forward * float(np.dot(v_ibvs, forward))
        along = ctx.scratch.get("along_m")
        if along is None:
            ctx.hold_here(yaw)
            return None
        # Whatever the image says, never creep past the grasp pose the map and the fused estimate give.
        past = float(np.dot(ctx.p - p_grasp, forward))
        if past > 0.04:
            ctx.log_event("grasp_overshoot", past_grasp_pose_m=round(past, 3))
            return "grasp_missed"
        v_fwd = forward * float(np.clip(0.8 * along, -0.05, 0.5 * ctx.mission.speeds.approach_m_s))
        v_align = self._corridor(ctx.scratch["v_align"], ctx.p - p_grasp, forward)
        ctx.velocity_cmd = (v_fwd + v_align, 0.0)
        if along < -0.06:  # went past the object without the policy agreeing: back off and retry
            ctx.log_event("grasp_overshoot", along_m=round(along, 3))
            return "grasp_missed"
        return None

    @staticmethod
    def _corridor(v: np.ndarray, offset: np.ndarray, forward: np.ndarray,
                  lateral_m: float = 0.05, vertical_m: float = 0.04) -> np.ndarray:  # fmt: skip
        """Keep image-based corrections inside a corridor around the planned grasp line.

        IBVS trusts the image; a partly hidden or misdetected target can ask for a dive into the
        table. Outside the corridor, any component that would take the drone further out is dropped.
        """
        v = v.copy()
        side = np.array([-forward[1], forward[0], 0.0])
        e_side = float(np.dot(offset, side))
        if abs(e_side) > lateral_m and np.sign(np.dot(v, side)) == np.sign(e_side):
            v -= side * float(np.dot(v, side))
        if abs(offset[2]) > vertical_m and np.sign(v[2]) == np.sign(offset[2]):
            v[2] = 0.0
        return v

    @property
    def T_cam_gripper(self) -> np.ndarray:  # noqa: N802
        T_body_gripper = np.eye(4)  # noqa: N806
        T_body_gripper[:3, 3] = self.ctx.platform.gripper.offset_m
        return np.linalg.inv(self.ctx.T_body_cam) @ T_body_gripper

    def target_in_gripper(self, frame, det) -> np.ndarray | None:
        """The target's centre in the gripper frame from depth (visible surface + half the box width)."""
        depth = robust_box_depth(frame.depth_m, det.box_xyxy)
        if depth is None:
            return None
        u, v = det.center_px
        p_cam = deproject(u, v, depth, frame.intrinsics)
        p_cam = p_cam + box_half_width_m(frame, det) * p_cam / np.linalg.norm(p_cam)
        return transform_points(np.linalg.inv(self.T_cam_gripper), p_cam)

    def enter_grasp_close(self) -> None:
        ctx = self.ctx
        ctx.grasp_attempts += 1
        ctx.vehicle.gripper(GripperCommand.CLOSE)
        ctx.log_event("gripper", command="close", attempt=ctx.grasp_attempts)

    def tick_grasp_close(self) -> str | None:
        ctx = self.ctx
        ctx.hold_here()
        if ctx.in_state_s >= ctx.platform.gripper.close_time_s + 0.2:
            return "next"
        return None

    def enter_grasp_verify(self) -> None:
        ctx = self.ctx
        det = ctx.wm.target_detection
        ctx.scratch["ref"] = None if det is None else det.center_px
        ctx.scratch["p0"] = ctx.p.copy()

    def tick_grasp_verify(self) -> str | None:
        """Lift 8 cm: a held object stays put in the image; one left on the table drops away."""
        ctx = self.ctx
        p_up = ctx.scratch["p0"] + np.array([0.0, 0.0, 0.08])
        ctx.setpoint = Setpoint(p_up, ctx.yaw)
        if ctx.in_state_s < 1.2:
            return None
        det = ctx.wm.target_detection
        ref = ctx.scratch["ref"]
        fresh = self.target_seen_recently(0.3)
        if ref is None or det is None or not fresh:
            ctx.log_event("grasp_verify", held=False, reason="target not in view after lifting")
            return "grasp_missed"
        shift = float(np.hypot(det.center_px[0] - ref[0], det.center_px[1] - ref[1]))
        held = shift < 12.0
        ctx.log_event("grasp_verify", held=held, image_shift_px=round(shift, 1))
        return "next" if held else "grasp_missed"

    def enter_grasp_back_off(self) -> None:
        ctx = self.ctx
        ctx.grasp_failures += 1
        # `attempt` counts tries (a try may miss before the fingers ever close); `closes` the closings.
        ctx.log_event(
            "grasp_missed",
            attempt=ctx.grasp_failures,
            closes=ctx.grasp_attempts,
            retries_left=max(0, ctx.mission.retries.grasp - ctx.grasp_failures),
        )
        pre = self.pre_grasp()
        ctx.scratch["goal"] = (pre[0] + np.array([0, 0, 0.1])) if pre else ctx.p + np.array([0, 0, 0.2])
        ctx.scratch["yaw"] = pre[1] if pre else ctx.yaw
        # Last: a refused gripper command (VehicleError) must not leave the state without its goal.
        ctx.vehicle.gripper(GripperCommand.OPEN)

    def tick_grasp_back_off(self) -> str | None:
        ctx = self.ctx
        ctx.setpoint = Setpoint(ctx.scratch["goal"], ctx.scratch["yaw"])
        if ctx.in_state_s > 1.0 and _settled(ctx, ctx.scratch["goal"], None, tol_m=0.1):
            if ctx.grasp_failures > ctx.mission.retries.grasp:
                ctx.model.reason = f"grasp missed {ctx.grasp_failures} times"
                return "give_up"
            return "retry"
        return None

    def enter_deliver_lift(self) -> None:
        ctx = self.ctx
        pre = self.pre_grasp()
        goal = pre[0] if pre else ctx.p.copy()
        goal[2] = ctx.mission.altitudes.transit_m
        ctx.scratch["goal"] = goal
        ctx.scratch["yaw"] = ctx.yaw
        ctx.log_event("grasped", label=ctx.wm.target_label)

    def tick_deliver_lift(self) -> str | None:
        ctx = self.ctx
        goal = ctx.scratch["goal"]
        # Back straight out first, then climb: the object never sweeps across the table.
        back = np.array([goal[0], goal[1], ctx.p[2]])
        target = back if np.linalg.norm(ctx.p[:2] - goal[:2]) > 0.05 else goal
        ctx.velocity_cmd = pbvs_velocity(ctx.p, ctx.yaw, target, ctx.scratch["yaw"], max_speed_m_s=0.3)
        return "next" if _settled(ctx, goal, None, tol_m=0.08) else None

    def enter_deliver_transit(self) -> None:
        pass

    def tick_deliver_transit(self) -> str | None:
        ctx = self.ctx
        if ctx.task.kind == TaskKind.FETCH_TO_PLACE:
            return self.follow("object_to_place", np.array(ctx.world.places[ctx.task.place]))
        ph = self.pre_handover()
        if ph is None:
            return "abort"
        return self.follow("object_to_person", ph[0][:2], final_yaw=ph[1])

    def enter_deliver_place(self) -> None:
        ctx = self.ctx
        ctx.scratch["p_low"] = np.array([ctx.p[0], ctx.p[1], 0.35])
        ctx.scratch["yaw"] = ctx.yaw

    def tick_deliver_place(self) -> str | None:
        ctx = self.ctx
        s = ctx.scratch
        if not s.get("released"):
            ctx.setpoint = Setpoint(s["p_low"], s["yaw"])
            if _settled(ctx, s["p_low"], None, tol_m=0.05):
                ctx.vehicle.gripper(GripperCommand.OPEN)
                s["released"] = ctx.t
                ctx.log_event("released", where=ctx.task.place, p_world=ctx.p.round(3).tolist())
            return None
        climb = np.array([ctx.p[0], ctx.p[1], ctx.mission.altitudes.transit_m])
        ctx.setpoint = Setpoint(climb, s["yaw"])
        if ctx.t - s["released"] > 0.8 and _settled(ctx, climb, None, tol_m=0.1):
            ctx.model.delivered = True
            ctx.model.outcome = ctx.model.outcome or "delivered"
            return self.after_delivery()
        return None

    def enter_handover_align(self) -> None:
        pass

    def tick_handover_align(self) -> str | None:
        """PBVS to the paper's handover pose; IBVS on the torso keeps the person centred in yaw.

        If the person has moved since the delivery leg was planned (the approach no longer starts
        from in front of them), plan the leg again rather than cut across to them."""
        ctx = self.ctx
        pre = self.pre_handover()
        if pre is not None and ctx.in_state_s < 0.5 and np.linalg.norm(ctx.p[:2] - pre[0][:2]) > 0.4:
            ctx.log_event("replan", leg="object_to_person", reason="the person moved")
            return "person_moved"
        target = self.handover_target()
        if target is None:
            return "abort"
        p_goal, yaw_goal = target
        yaw_cmd = yaw_goal + self.torso_yaw_correction()
        ctx.velocity_cmd = pbvs_velocity(ctx.p, ctx.yaw, p_goal, yaw_cmd, gain=1.0,
                                         max_speed_m_s=ctx.mission.speeds.approach_m_s)  # fmt: skip
        return "next" if _settled(ctx, p_goal, yaw_goal, tol_m=0.06) else None

    def torso_yaw_correction(self) -> float:
        """Small yaw offset that puts the torso centre on the image's centre column (bounded)."""
        ctx = self.ctx
        person = ctx.wm.person
        if ctx.frame is None or person is None or person.pose is None or person.pose.t != ctx.frame.t:
            return ctx.scratch.get("yaw_corr", 0.0)
        centre = torso_center(person.pose)
        if centre is None or not np.all(np.isfinite(centre[1])):
            return ctx.scratch.get("yaw_corr", 0.0)
        err_px = centre[1][0] - ctx.frame.intrinsics.cx
        corr = float(np.clip(-0.5 * math.atan2(err_px, ctx.frame.intrinsics.fx), -0.1, 0.1))
        ctx.scratch["yaw_corr"] = corr
        return corr

    def enter_handover_present(self) -> None:
        self.ctx.log_event("presenting", p_world=self.ctx.p.round(3).tolist())

    def tick_handover_present(self) -> str | None:
        """Hold the handover pose; release when the person's hand reaches the object.

        The hand is its wrist or finger keypoints (MediaPipe's index, pinky, thumb): a hand closing on
        the object often hides the wrist behind it while the fingers around it stay in view."""
        ctx = self.ctx
        target = self.handover_target()
        if target is None:
            return "abort"
        ctx.setpoint = Setpoint(target[0], target[1] + self.torso_yaw_correction())
        person = ctx.wm.person
        if person is not None and person.pose is not None and ctx.t - person.pose.t < 0.5:
            p_obj = self.held_object_world()
            for keypoint in HAND_KEYPOINTS:
                if person.pose.visible(keypoint):
                    d = float(np.linalg.norm(person.pose.world(keypoint) - p_obj))
                    if d <= ctx.mission.handover.release_reach_m + 0.05:
                        ctx.log_event("hand_at_object", keypoint=keypoint, distance_m=round(d, 3))
                        return "next"
        if ctx.in_state_s > ctx.mission.timeouts_s.handover_release:
            return "no_hand"
        return None

    def enter_handover_release(self) -> None:
        ctx = self.ctx
        ctx.vehicle.gripper(GripperCommand.OPEN)
        ctx.released_at = {"t": ctx.t, "p_world": ctx.p.copy(), "yaw": ctx.yaw}
        ctx.log_event("released", where="person", p_world=ctx.p.copy(), yaw=ctx.yaw)

    def tick_handover_release(self) -> str | None:
        ctx = self.ctx
        ctx.hold_here()
        if ctx.in_state_s > 0.8:
            ctx.model.delivered = True
            ctx.model.outcome = ctx.model.outcome or "delivered"
            return "next"
        return None

    def enter_handover_retreat(self) -> None:
        pre = self.pre_handover()
        ctx = self.ctx
        ctx.scratch["goal"] = pre[0] if pre else ctx.p + np.array([0, 0, 0.2])
        ctx.scratch["yaw"] = pre[1] if pre else ctx.yaw

    def tick_handover_retreat(self) -> str | None:
        ctx = self.ctx
        goal = ctx.scratch["goal"]
        ctx.velocity_cmd = pbvs_velocity(ctx.p, ctx.yaw, goal, ctx.scratch["yaw"], max_speed_m_s=0.3)
        if not _settled(ctx, goal, None, tol_m=0.1):
            return None
        return self.after_delivery()

    def after_delivery(self) -> str:
        """`next_task` when the queue has another object and this one was released, else `next`."""
        ctx = self.ctx
        queue = ctx.queue
        if queue is None:
            return "next"
        t0 = queue.current.t_start if queue.current is not None else None
        released = ctx.released_at is not None and t0 is not None and ctx.released_at["t"] >= t0
        if ctx.task.kind == TaskKind.FETCH_TO_PLACE:
            released = True  # deliver_place only ends after opening the gripper at the place
        more = queue.finish_current(ctx, "delivered" if released else "aborted")
        return "next_task" if more and released else "next"

    def enter_return_transit(self) -> None:
        pass

    def tick_return_transit(self) -> str | None:
        return self.follow("to_home", self.ctx.home_xy)

    def enter_land(self) -> None:
        ctx = self.ctx
        ctx.scratch["timeout_s"] = landing_bound_s(ctx.mission.timeouts_s.land, float(ctx.tel.p_world[2]))
        ctx.vehicle.land()

    # ---- the autopilot took over ---------------------------------------------------------------------

    def enter_yielded(self) -> None:
        """No more targets, no commands: log it and watch until the vehicle is landed and disarmed."""
        ctx = self.ctx
        mode = getattr(ctx.vehicle, "takeover_mode", None) or ctx.tel.mode
        ctx.scratch["timeout_s"] = takeover_bound_s(float(ctx.tel.p_world[2]))
        ctx.scratch["mode"] = mode
        took_over = f"the autopilot took over ({mode})"
        ctx.model.reason = f"{ctx.model.reason}; {took_over}" if ctx.model.reason else took_over
        ctx.log_event("autopilot_took_over", mode=mode, p_world=ctx.tel.p_world.round(2).tolist(),
                      armed=ctx.tel.armed, watch_s=round(ctx.scratch["timeout_s"], 1))  # fmt: skip
        release = getattr(ctx.vehicle, "yield_control", None)
        if release is not None:
            release()

    def tick_yielded(self) -> str | None:
        ctx = self.ctx
        if ctx.tel.mode != ctx.scratch["mode"]:  # e.g. RTL, then its own LAND: logged, never countered
            ctx.scratch["mode"] = ctx.tel.mode
            ctx.log_event("autopilot_mode", mode=ctx.tel.mode)
        return "landed" if ctx.tel.landed and not ctx.tel.armed else None

    def tick_land(self) -> str | None:
        ctx = self.ctx
        if (
            not ctx.tel.landed
            and ctx.tel.mode != "LAND"
            and ctx.in_state_s - ctx.scratch.get("asked_t", 0.0) > 1.0
        ):
            ctx.scratch["asked_t"] = ctx.in_state_s
            ctx.vehicle.land()  # the first request was lost (link down): ask again
        if ctx.tel.landed and not ctx.tel.armed:
            if ctx.model.outcome is None and not ctx.model.delivered:
                ctx.model.outcome = "aborted"
            if (ctx.task.kind == TaskKind.FETCH_TO_PERSON and ctx.mission.handover.on_timeout == "set_down"
                    and ctx.tel.gripper_closed):  # fmt: skip
                ctx.vehicle.gripper(GripperCommand.OPEN)  # set the kept object down here, far from the person
            return "landed"
        return None

    # ---- recoveries --------------------------------------------------------------------------------

    def enter_reacquire(self) -> None:
        ctx = self.ctx
        ctx.reacquire_count += 1
        ctx.log_event("reacquire", attempt=ctx.reacquire_count)
        # Back out to the pre-grasp pose (clear of the table and its objects) and scan from there.
        pre = self.pre_grasp()
        ctx.scratch["p"] = pre[0] if pre is not None else ctx.p.copy()
        p_obj = self.target_xyz()
        ctx.scratch["yaw_c"] = _yaw_to(ctx.scratch["p"], p_obj) if p_obj is not None else ctx.yaw
        ctx.scratch["hits"] = 0

    def tick_reacquire(self) -> str | None:
        """Hover and scan ±0.4 rad around the last known bearing; bounded by count and time."""
        ctx = self.ctx
        s = ctx.scratch
        yaw = s["yaw_c"] + 0.4 * math.sin(0.8 * ctx.in_state_s)
        ctx.setpoint = Setpoint(s["p"], float(wrap_angle(yaw)))
        if ctx.frame is not None and self.target_seen_recently(0.05):
            s["hits"] += 1
            if s["hits"] >= 2:
                return "reacquired"
        if ctx.in_state_s > ctx.mission.timeouts_s.reacquire:
            if ctx.reacquire_count <= ctx.mission.retries.reacquire:
                ctx.log_event("reacquire_timeout", attempt=ctx.reacquire_count)
                self.enter_reacquire()
                ctx.state_t0 = ctx.t
                return None
            if ctx.resurvey_count < ctx.mission.retries.resurvey:
                ctx.resurvey_count += 1
                ctx.reacquire_count = 0
                ctx.wm.target_hits.clear()
                return "resurvey"
            ctx.model.reason = "lost the target and could not find it again"
            return "abort"
        return None

    def enter_back_off(self) -> None:
        ctx = self.ctx
        ctx.back_off_count += 1
        ctx.log_event("back_off", distance_m=round(ctx.person_distance(), 3), resume=ctx.model.resume_state,
                      count=ctx.back_off_count)  # fmt: skip

    def tick_back_off(self) -> str | None:
        """Move straight away from the person until the clearance plus margin is restored.

        Low down (at the table), climb while backing off: straight away from the person can run along
        the table top. A person who keeps standing where the mission must fly (next to the object, say)
        ends it after MAX_BACK_OFFS back-offs rather than in an endless approach / back-off loop."""
        ctx = self.ctx
        where = ctx.person_xy_nearest()
        if where is None:
            return "clear"
        away = ctx.p[:2] - where
        dist = float(np.linalg.norm(away))
        want = ctx.mission.safety.clearance_m + ctx.mission.safety.plan_margin_m + 0.1
        sep = separation_for(ctx, GUARD_MARGIN_M)
        want = want if sep is None else max(want, sep.s_m + 0.1)  # never resume while the guard would fire
        if dist >= want:
            ctx.scratch.pop("hold_p", None)
            if ctx.back_off_count > MAX_BACK_OFFS and ctx.model.resume_state != "return_transit":
                ctx.model.reason = ctx.model.reason or (
                    f"the person stayed within the clearance of where the drone must fly "
                    f"({MAX_BACK_OFFS} back-offs)"
                )
                return "abort"
            return "clear"
        v_xy = back_off_velocity(ctx, where)  # faster than the person closes, along the safest direction
        climb = 0.3 if ctx.p[2] < ctx.mission.altitudes.transit_m - 0.1 else 0.0
        ctx.velocity_cmd = (np.array([v_xy[0], v_xy[1], climb]), 0.0)
        return None

    def enter_hold(self) -> None:
        self.ctx.vehicle.hold()
        self.ctx.log_event("hold", reason="link degraded")

    def tick_hold(self) -> str | None:
        ctx = self.ctx
        ctx.hold_here()
        if ctx.tel.link_age_s < ctx.mission.safety.link_degraded_s:
            return "link_restored"
        return None

    def enter_failsafe(self) -> None:
        ctx = self.ctx
        ctx.log_event("failsafe", action=ctx.mission.safety.failsafe, link_age_s=round(ctx.tel.link_age_s, 2))
        ctx.model.reason = ctx.model.reason or "link lost"

    def tick_failsafe(self) -> str | None:
        ctx = self.ctx
        ctx.hold_here()
        if ctx.tel.link_age_s < ctx.mission.safety.link_degraded_s:
            # The autopilot's own failsafe may have brought it home and down while the link was gone:
            # then there is nothing to fly back, only the landing to confirm.
            return "land_now" if ctx.tel.landed else "next"
        return None
