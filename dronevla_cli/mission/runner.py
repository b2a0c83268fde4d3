"""The mission loop: perceive, tick the state machine, send the setpoint, record.

One loop at the control rate: read telemetry and (when the state needs it and a frame is due) a
camera frame; run the safety guards and the state timeout; tick the state's behaviour; send the
setpoint; record; sleep until the next tick on the mission Clock (sim time in a dry-run).

The runner flies a `Backend` (backends/) and knows nothing of what is behind it: ground truth, the
metrics and the safety invariants are the backend's observers, fed every tick and every message.
"""

from __future__ import annotations

import math
import re
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from functools import partial
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from dronevla_cli.backends.base import Backend
from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec
from dronevla_cli.control.grasp_geometry import TableGeometry
from dronevla_cli.geometry import camera_mount_transform
from dronevla_cli.mission.context import Components, MissionContext, MissionLog
from dronevla_cli.mission.guards import check_guards, state_timeout_s, timeout_event
from dronevla_cli.mission.phases import Phases
from dronevla_cli.mission.phases.transit import keeps_watch
from dronevla_cli.mission.state_table import CONDITIONAL_GUARD_EVENTS, STATE_TABLE
from dronevla_cli.mission.states import RESUMABLE, TERMINAL_STATES, MissionModel, build_machine
from dronevla_cli.mission.world_model import association_for
from dronevla_cli.record import topics as T  # noqa: N812 - the project's name for it
from dronevla_cli.types import Path, Task, TaskKind, Telemetry
from dronevla_cli.vehicle.base import VehicleError

# Which states need camera frames (mission/state_table.py): at the perception rate, or at a slower rate
# that only watches for people (transit legs). Other states render nothing: the sim is faster for it.
FULL_PERCEPTION = {s.name for s in STATE_TABLE.values() if s.perception == "full"}
WATCH_PERCEPTION = {s.name for s in STATE_TABLE.values() if s.perception == "watch"}
DETECT_TARGET = {s.name for s in STATE_TABLE.values() if s.detects_target}
WATCH_HZ = 5.0
TRANSIT_LEGS = {s.name for s in STATE_TABLE.values() if s.transit}  # telemetry names the leg flown
AUTOPILOT_FLIES = ("preflight", "takeoff", "land", "yielded")  # states that may send no setpoint
OVERRUN_LOG_S = 1.0  # a real-time loop that runs late logs it at most this often


def delivered_the_wrong_object(outcome: str, metrics: dict, several_tasks: bool) -> bool:
    """Whether a delivery handed over what was not asked for: the sim's truth says the located target does
    not answer the query (a confusion or a false positive taken for it). A task queue's tasks are each
    their own."""
    return outcome == "delivered" and not several_tasks and metrics.get("target_answers_query") is False


@dataclass
class RunResult:
    """What `dronevla run` reports."""

    outcome: str
    reason: str
    success: bool
    seed: int
    prompt: str
    target: str | None  # the target's track (named after its first view: "white_bowl#12" may be the red cup)
    sim_time_s: float
    wall_time_s: float
    log: str
    metrics: dict
    final_state: str
    seen: list[str] = field(default_factory=list)
    events: int = 0
    invariant_violations: list[dict] = field(default_factory=list)
    faults: list[dict] = field(default_factory=list)
    tasks: list[dict] | None = None  # per-task outcomes, in flight order, when the prompt made a task queue
    realism: str | None = None  # the sim's realism profile (config/realism.py); None on a real vehicle
    target_seen_as: str | None = None  # what most views of the target's track called it ("red cup")

    @property
    def broken_invariants(self) -> list[str]:
        """The kinds of invariant that broke (collision, clearance, ...), each once, in order."""
        return list(dict.fromkeys(v["kind"] for v in self.invariant_violations))

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def as_dict(self) -> dict:
        return {
            "outcome": self.outcome,
            "success": self.success,
            "reason": self.reason,
            "seed": self.seed,
            "prompt": self.prompt,
            "target": self.target,
            "target_seen_as": self.target_seen_as,
            "sim_time_s": round(self.sim_time_s, 3),
            "wall_time_s": round(self.wall_time_s, 3),
            "realtime_factor": round(self.realtime_factor, 2),
            "log": self.log,
            "final_state": self.final_state,
            "seen": self.seen,
            "metrics": self.metrics,
            "invariant_violations": self.invariant_violations,
            "broken_invariants": self.broken_invariants,
            "faults": self.faults,
            "realism": self.realism,
        } | ({} if self.tasks is None else {"tasks": self.tasks})


class Interrupts:
    """Ctrl-C handling: the first is an abort (return and land), the second lands where it is."""

    def __init__(self) -> None:
        self.count = 0
        self.handled = 0
        self._previous: Any = None

    def install(self) -> None:
        """Take over Ctrl-C (again installing is a no-op: launch installs it as soon as the backend is up,
        so a Ctrl-C while the runner is still being built is the mission's first tick's abort)."""
        if self._previous is None:
            self._previous = signal.signal(signal.SIGINT, self._handler)

    def restore(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def _handler(self, signum, frame) -> None:  # noqa: ARG002
        self.count += 1

    def pending(self) -> str | None:
        if self.count > self.handled:
            self.handled = self.count
            return "abort" if self.handled == 1 else "land_now"
        return None


INTERRUPTED_RETURN = "interrupted by the user: returned and landed"
INTERRUPTED_LAND = "interrupted by the user twice: landed where it was"


def _interrupt_reason(reason: str | None, action: str) -> str:
    """The summary's reason after a Ctrl-C: the first returns and lands, a second lands at once."""
    if action == "abort":
        return reason or INTERRUPTED_RETURN
    return INTERRUPTED_LAND if reason in (None, "", INTERRUPTED_RETURN) else reason


def safe_file_stem(name: str, max_len: int = 64) -> str:
    """`name` as one file-name part: letters, digits, `-`, `_` and `.` only (no path separators, no `..`),
    at most `max_len` characters, never empty."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip(".-")
    stem = re.sub(r"\.{2,}", ".", stem)[:max_len].strip(".-")
    return stem or "mission"


def default_log_path(log_dir: FsPath, mission: MissionSpec, seed: int) -> FsPath:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    name = safe_file_stem(mission.name)
    path = log_dir / f"{stamp}_{name}_seed{seed}.mcap"
    k = 1
    while path.exists():
        path = log_dir / f"{stamp}_{name}_seed{seed}_{k}.mcap"
        k += 1
    return path


class MissionRunner:
    """Runs one mission on a backend, recording everything to one MCAP file."""

    def __init__(
        self,
        platform: PlatformConfig,
        world: WorldSpec,
        mission: MissionSpec,
        task: Task,
        seed: int,
        backend: Backend,
        recorder: Any,
        on_status: Callable[[dict], None] | None = None,
        hooks: list[Callable[[MissionRunner], None]] | None = None,
        queue: Any = None,
        interrupts: Interrupts | None = None,
    ):
        from dronevla_cli.planning import astar_jit
        from dronevla_cli.planning.planner import GridPlanner
        from dronevla_cli.vla.factory import build_grasp_policy

        astar_jit.warm_up()  # numba compiles (or loads its cache) here, never inside the control loop

        self.platform, self.world, self.mission, self.task, self.seed = platform, world, mission, task, seed
        self.backend = backend
        self.recorder = recorder
        self.on_status = on_status
        self.hooks = hooks or []
        self.observers = list(backend.observers)
        self.model = MissionModel(RESUMABLE)
        self.machine = build_machine(mission, self.model)
        mount = platform.camera.mount
        T_body_cam = camera_mount_transform(mount.offset_m, math.radians(mount.pitch_down_deg))  # noqa: N806
        parts = Components(
            vehicle=backend.vehicle, detector=backend.detector, pose_estimator=backend.pose_estimator,
            grasp_policy=build_grasp_policy(platform.perception.grasp_policy, platform.gripper, T_body_cam,
                                            # A real-time backend runs it on a worker thread.
                                            asynchronous=backend.realtime),
            planner=GridPlanner(search=mission.planning.search), T_body_cam=T_body_cam,
            table=TableGeometry.from_world(world),
        )  # fmt: skip
        self.ctx = MissionContext(mission=mission, platform=platform, world=world, task=task, parts=parts,
                                  log=MissionLog(self.log_event, self.log_path, self.log), model=self.model,
                                  queue=queue)  # fmt: skip
        self.ctx.beliefs.wm.associate_by = association_for(backend.detector)
        placed = getattr(backend.pose_estimator, "places_hidden_joints", False)
        self.ctx.beliefs.wm.pose_hidden_joints_placed = placed is True
        self.phases = Phases(self.ctx)
        self.interrupts = interrupts or Interrupts()
        self.events: list[dict] = []
        self.last_event: str = ""
        self._last_command: Any = None
        self._frames = 0
        self._next_frame_t = 0.0
        self._ignored: set[tuple[str, str]] = set()
        self._triggers: dict[str, set[str]] = {}
        # A real vehicle: the loop keeps to the wall clock, and says when it runs late.
        self.realtime = backend.realtime
        self._overruns = 0
        self._overrun_max_s = 0.0
        self._next_overrun_log_t = 0.0

    # ---- recording -----------------------------------------------------------------------------

    def log(self, topic: str, msg: dict, t: float | None = None) -> None:
        """Record a message (at the mission's time unless `t`) and show it to every observer: the metrics
        see exactly what the log holds."""
        t = self.ctx.t if t is None else t
        self.recorder.log(topic, msg, t)
        for observer in self.observers:
            observer.on_message(topic, msg, t)

    def log_event(self, kind: str, **details: Any) -> None:
        msg = {"kind": kind, "state": self.model.state, **details}
        self.events.append({"t": self.ctx.t, **msg})
        self.last_event = kind
        self.log(T.EVENT, msg)

    def log_path(self, path: Path) -> None:
        self.log(T.PLANNED_PATH, {"leg": path.leg, "waypoints": path.waypoints, "length_m": path.length_m})

    # ---- the loop -------------------------------------------------------------------------------

    def fire(self, event: str, source: str, **details: Any) -> bool:
        state = self.model.state
        if event not in self.triggers(state):
            if (state, event) not in self._ignored:
                self._ignored.add((state, event))
                self.log_event("ignored_event", event=event, source=source)
            return False
        # A back-off from a hold resumes what the hold interrupted (the link may be back by then).
        from_hold = event == "person_too_close" and state == "hold"
        if event in ("person_too_close", "link_degraded") and not from_hold:
            resume_as = STATE_TABLE[state].resume_as if event == "person_too_close" else None
            self.model.resume_state = resume_as or (state if state in RESUMABLE else None)
            if event == "person_too_close" and self.model.resume_state is None:
                # The back-off's `clear` then returns home: say why, or the mission ends without a reason.
                why = f"a person came too close in {state}, which cannot be resumed"
                self.model.reason = self.model.reason or why
        self.model.trigger(event)
        new = self.model.state
        self.recorder.log("/mission/state", {"from": state, "to": new, "event": event, "source": source,
                                             **details}, self.ctx.t)  # fmt: skip
        self.last_event = f"{event} ({source})"
        if event in ("clear", "link_restored"):
            self.model.resume_state = None
        self._enter(new)
        return True

    def triggers(self, state: str) -> set[str]:
        """The events `state` accepts (cached: the machine's structure never changes during a run)."""
        if state not in self._triggers:
            self._triggers[state] = set(self.machine.get_triggers(state))
        return self._triggers[state]

    def _guard_triggers(self, state: str) -> set[str]:
        """The events `state` accepts now: less those whose transition's condition fails (a low battery in a
        back-off that resumes the way home), so that the next guard in priority may trip instead."""
        accepted = self.triggers(state)
        blocked = {e for e in accepted & CONDITIONAL_GUARD_EVENTS if not self.model.may_trigger(e)}
        return accepted - blocked if blocked else accepted

    def _enter(self, state: str) -> None:
        self._call_phase(partial(self.phases.enter, state), state)

    def _call_phase(self, fn: Callable[[], str | None], state: str) -> str | None:
        """Run a phase callback; a command the vehicle refused is logged, and the guards and state
        timeouts deal with what follows (e.g. a link that stays down)."""
        try:
            return fn()
        except VehicleError as exc:
            self.log_event("vehicle_error", result=exc.result, where=exc.where, detail=str(exc))
            return "abort" if state == "preflight" else None

    def _watch_hz(self) -> float:
        """How often a transit leg looks for people: WATCH_HZ, or the full perception rate while someone is
        within the watch range or walked a moment ago (phases/transit.keeps_watch). The separation
        distance and the walking faults assume a walk is seen at the perception rate; at 5 Hz it is read
        up to 0.2 s later, about 0.3 m of a brisk walk."""
        return self.platform.rates.perception_hz if keeps_watch(self.ctx) else WATCH_HZ

    def _perceive(self, state: str) -> None:
        ctx = self.ctx
        ctx.frame = None
        if state in FULL_PERCEPTION:
            period = 1.0 / self.platform.rates.perception_hz
        elif state in WATCH_PERCEPTION:
            period = 1.0 / self._watch_hz()
        else:
            return
        if ctx.t + 1e-9 < self._next_frame_t:
            return
        self._next_frame_t = ctx.t + period
        # Watching for people needs no segmentation: the sim skips that render pass.
        frame = self.backend.camera.render(segmentation=state in FULL_PERCEPTION)
        if frame is None:  # a dropped frame: nothing to perceive this tick
            return
        ctx.frame = frame
        self._frames += 1
        query = ctx.task.target_query
        calls: list[tuple[list[str], list]] = []
        dets = []
        det_frame = frame
        if state in DETECT_TARGET and query:
            dets = ctx.parts.detector.detect(frame, [query])
            # A detector in a worker thread answers for an earlier frame: localise with that one.
            det_frame = getattr(ctx.parts.detector, "result_frame", None) or frame
            calls.append(([query], dets))
        if state == "survey_scan":
            inventory = ctx.parts.detector.detect(frame, [])
            calls.append(([], inventory))
            inventory_frame = getattr(ctx.parts.detector, "result_frame", None) or frame
            ctx.beliefs.wm.add_detections(inventory_frame, inventory, None)
        if state in DETECT_TARGET and dets:
            if ctx.beliefs.wm.target_label is None:
                ctx.beliefs.wm.add_detections(det_frame, dets, query)
            else:
                # Near the target, fuse only its own views: they refine the grasp pose (not while it is
                # held: it has left the table).
                if not ctx.beliefs.wm.holding_target:
                    mine = ctx.beliefs.wm.of_target(det_frame, dets)
                    ctx.beliefs.wm.add_detections(det_frame, mine, query)
                ctx.beliefs.wm.update_target(det_frame, dets)
        poses = ctx.parts.pose_estimator.estimate(frame)
        n_bystanders = len(ctx.beliefs.wm.bystanders)
        ctx.beliefs.wm.add_person(poses, p_camera_xy=frame.T_world_cam[:2, 3])
        for other in ctx.beliefs.wm.bystanders[n_bystanders:]:  # someone else came into view
            self.log_event("person_tracked", who="bystander", p_xy=[round(float(v), 3) for v in other.p_xy])
        for gone in ctx.beliefs.wm.forget_unseen(frame):  # their spot looked at, long enough, and empty
            self.log_event("person_forgotten", who="bystander", p_xy=[round(float(v), 3) for v in gone.p_xy],
                           unseen_s=round(frame.t - gone.t, 2), empty_looks=gone.empty_looks)  # fmt: skip
        self._record_frame(state, frame, calls, poses)

    def _record_frame(self, state: str, frame, calls, poses) -> None:
        rec, ctx = self.recorder, self.ctx
        rec.log_image("/camera/rgb", frame.rgb, frame.t)
        k = frame.intrinsics
        info = {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                "T_world_cam": frame.T_world_cam}  # fmt: skip
        if k.distortion != "none":  # a real camera's lens model, for LogCamera and replay
            info.update(distortion=k.distortion, coeffs=k.coeffs)
        self.log(T.CAMERA_INFO, info, frame.t)
        if self._frames % 3 == 1:
            rec.log_depth("/camera/depth", frame.depth_m, frame.t, decimate=2)
        if state == "grasp_servo":
            # Full-resolution depth wherever the grasp policy decides: enough to re-run it on the log.
            rec.log_depth("/camera/depth_grasp", frame.depth_m, frame.t, decimate=1)
            # And the exact colour image: a learned grasp policy re-run on a JPEG would see other pixels.
            rec.log_image("/camera/rgb_grasp", frame.rgb, frame.t, lossless=True)
        if frame.segmentation is not None:
            rec.log_labels("/truth/segmentation", frame.segmentation + 1, frame.t)  # 0: no object

        def det_json(d):
            return {"box_xyxy": d.box_xyxy, "score": d.score, "label": d.label, "query": d.query}

        rec.log("/perception/detections", {
            "detections": [det_json(d) for _, ds in calls for d in ds],
            "calls": [{"queries": q, "detections": [det_json(d) for d in ds]} for q, ds in calls]}, frame.t)  # fmt: skip
        if poses:
            p = poses[0]
            est = ctx.beliefs.wm.person
            rec.log("/perception/human", {
                "keypoints_world": p.keypoints_world, "keypoints_px": p.keypoints_px, "visibility": p.visibility,
                "estimate_xy": None if est is None else est.p_xy,
                "facing_yaw": None if est is None else est.facing_yaw}, frame.t)  # fmt: skip

    def _send(self) -> Any:
        """Send this tick's command (or hold); what was sent."""
        ctx = self.ctx
        if ctx.velocity_cmd is not None:
            v, yaw_rate = ctx.velocity_cmd
            self.backend.vehicle.set_velocity_target(np.asarray(v, dtype=float), float(yaw_rate))
            self._last_command = ("velocity", np.asarray(v, dtype=float), float(yaw_rate))
            self.recorder.log(T.SETPOINT, {"mode": "velocity", "v_world": v, "yaw_rate": yaw_rate}, ctx.t)
            return self._last_command
        sp = ctx.setpoint
        if sp is None:
            # A tick that changed state set nothing: hold where we are rather than stop streaming.
            if self._last_command is None or self._last_command[0] == "velocity":
                ctx.hold_here()
                sp = ctx.setpoint
            else:
                sp = self._last_command[1]
        assert sp is not None  # hold_here always sets one
        sent = self.backend.vehicle.set_position_target(sp.p_world, sp.yaw_rad, sp.v_world)
        clamped = bool(getattr(sent, "clamped", False))
        sp_sent = getattr(sent, "setpoint", sp)
        if clamped:
            self.log_event("setpoint_clamped", requested=sp.p_world, sent=sp_sent.p_world)
        self._last_command = ("position", sp_sent)
        self.recorder.log(T.SETPOINT, {"mode": "position", "p_world": sp_sent.p_world,
                                       "v_world": sp_sent.v_world, "yaw": sp_sent.yaw_rad,
                                       "clamped": clamped}, ctx.t)  # fmt: skip
        return sp_sent

    def _record_tick(self, state: str, sent: Any) -> None:
        """The tick into the log, then to the observers (`sent`: the command sent, None if none was)."""
        ctx, tel = self.ctx, self.ctx.telemetry
        self.recorder.log_pose(T.POSE, tel.p_world, tel.q_world_body, ctx.t)
        leg = ctx.book.active_leg[0] if state in TRANSIT_LEGS and ctx.book.active_leg is not None else None
        telemetry = {
            "p_world": tel.p_world, "v_world": tel.v_world, "yaw": tel.yaw_rad, "armed": tel.armed,
            "mode": tel.mode, "landed": tel.landed, "battery_frac": tel.battery_frac, "link_age_s": tel.link_age_s,
            "gripper_closed": tel.gripper_closed, "state": state, "leg": leg}  # fmt: skip
        self.log(T.TELEMETRY, telemetry)
        for observer in self.observers:
            observer.on_tick(ctx.t, state, tel, sent)

    def status(self) -> dict:
        ctx, tel = self.ctx, self.ctx.tel
        return {
            "state": self.model.state, "t": ctx.t, "p_world": None if tel is None else tel.p_world,
            "target": ctx.beliefs.wm.target_label, "target_p": ctx.beliefs.wm.target_position(),
            "person_distance_m": ctx.person_distance() if tel is not None else math.inf,
            "link_age_s": None if tel is None else tel.link_age_s,
            "battery_frac": None if tel is None else tel.battery_frac, "last_event": self.last_event,
            "gripper_closed": None if tel is None else tel.gripper_closed,
        }  # fmt: skip

    def run(self) -> RunResult:
        """Fly the mission to a terminal state (or the mission's time limit) and report."""
        ctx, clock, vehicle = self.ctx, self.backend.clock, self.backend.vehicle
        dt = 1.0 / self.platform.rates.control_hz
        wall0 = time.perf_counter()
        status_every = max(1, int(self.platform.rates.control_hz / 10))
        self.interrupts.install()
        try:
            vehicle.connect()
            ctx.t = clock.now()
            ctx.tel = vehicle.telemetry()
            for observer in self.observers:
                observer.on_start(ctx.t, self)
            self.recorder.log(T.STATE, {"from": None, "to": self.model.state, "event": "start"}, ctx.t)
            if ctx.queue is not None:
                ctx.queue.log_queue(ctx)
            self._enter(self.model.state)
            tick = 0
            while self.model.state not in TERMINAL_STATES:
                ctx.t = clock.now()
                ctx.tel = vehicle.telemetry()
                state = self._tick()
                if self.on_status is not None and tick % status_every == 0:
                    self.on_status(self.status())
                tick += 1
                if self.realtime:
                    self._check_overrun(clock.now() - (ctx.t + dt), state)
                clock.sleep_until(ctx.t + dt)
        finally:
            self.interrupts.restore()
            if hasattr(ctx.parts.grasp_policy, "close"):  # an asynchronous policy's worker thread
                ctx.parts.grasp_policy.close(timeout_s=2.0)
        return self._finish(time.perf_counter() - wall0)

    def _tick(self) -> str:
        """One control tick: the world steps, the state perceives and decides, the command goes out; the state
        the tick began in."""
        ctx = self.ctx
        ctx.setpoint = None
        ctx.velocity_cmd = None
        state = self.model.state
        for hook in self.hooks:
            hook(self)
        self.backend.step(ctx.t, state, ctx.telemetry, self)
        self._perceive(state)
        self._decide(state)
        # On the ground before take-off and while landing, the autopilot flies its own mode.
        idle = ctx.setpoint is None and ctx.velocity_cmd is None and state in AUTOPILOT_FLIES
        commanded = self.model.state not in TERMINAL_STATES and not idle
        sent = self._send() if commanded else None
        self._record_tick(state, sent)
        return state

    def _decide(self, state: str) -> None:
        """The operator, the mission's time limit, the guards, the state's timeout, then the state's own tick:
        the first that fires an event ends the decision."""
        ctx = self.ctx
        fired = False
        pending = self.interrupts.pending()
        if pending:
            self.log_event("interrupt", action=pending)
            self.model.reason = _interrupt_reason(self.model.reason, pending)
            fired = self.fire(pending, "operator")
        # Landing, or watching the autopilot land: only the state's own bound may end it.
        on_the_way_down = state in ("land", "yielded")
        if not fired and ctx.t > self.mission.max_mission_s and not on_the_way_down:
            self.model.reason = self.model.reason or f"mission time limit {self.mission.max_mission_s:g} s"
            fired = self.fire("land_now", "mission_timeout")
        if not fired and ctx.t > self.mission.max_mission_s + 60.0 and not on_the_way_down:
            fired = self.fire("fail", "mission_timeout")
        if not fired:
            guard = check_guards(ctx, self._guard_triggers(state))
            if guard is not None:
                self.log_event("guard", event=guard[0], **guard[1])
                fired = self.fire(guard[0], "guard", **guard[1])
        if not fired:
            event = timeout_event(ctx, state)
            if event is not None and event not in self.triggers(state):
                event = "abort"  # a timeout must always end the state
            if event is not None:
                limit = round(state_timeout_s(ctx, state), 1)
                self.log_event("timeout", timeout_s=limit, fires=event)
                if event == "fail" and on_the_way_down:  # the one way out while maybe armed
                    self.model.reason = _gave_up(self.model.reason, limit, ctx.tel)
                elif not self.model.reason and event in ("abort", "land_now", "fail"):
                    self.model.reason = f"state {state} timed out after {limit:g} s"
                fired = self.fire(event, "timeout")
        if not fired:
            event = self._call_phase(partial(self.phases.tick, state), state)
            if event is not None:
                self.fire(event, "phase")

    def _check_overrun(self, late_s: float, state: str) -> None:
        """A tick that took longer than the control period: counted, logged at most every OVERRUN_LOG_S."""
        if late_s <= 0.0:
            return
        self._overruns += 1
        self._overrun_max_s = max(self._overrun_max_s, late_s)
        if self.ctx.t >= self._next_overrun_log_t:
            self._next_overrun_log_t = self.ctx.t + OVERRUN_LOG_S
            self.log_event("loop_overrun", late_s=round(late_s, 4), overruns=self._overruns,
                           max_late_s=round(self._overrun_max_s, 4), where=state)  # fmt: skip

    def _finish(self, wall_s: float) -> RunResult:
        ctx, model = self.ctx, self.model
        outcome = model.outcome or ("delivered" if model.state == "done" else "aborted")
        if model.state == "done" and outcome in ("aborted", None):
            outcome = "delivered"
        if self.realtime:
            self.log_event("loop_timing", control_hz=self.platform.rates.control_hz, overruns=self._overruns,
                           max_late_s=round(self._overrun_max_s, 4))  # fmt: skip
        final: Telemetry = self.backend.vehicle.telemetry()
        report: dict[str, Any] = {"metrics": {}, "invariant_violations": []}
        for observer in self.observers:  # the metrics, the invariants broken
            report.update(observer.on_finish(ctx.t, final))
        success = model.state == "done" and outcome in ("delivered", "surveyed")
        if delivered_the_wrong_object(outcome, report["metrics"], ctx.queue is not None):
            outcome, success = "wrong_object", False
            model.reason = model.reason or f"delivered an object that is not the {self.task.target_query}"
        tasks = None
        if ctx.queue is not None:
            ctx.queue.close_open(ctx.t, "aborted" if model.outcome != "not_found" else "not_found")
            tasks = ctx.queue.summary()
            if outcome == "delivered" and not ctx.queue.all_delivered:
                outcome, success = "partial", False
                model.reason = model.reason or "not every task was delivered"
        result = RunResult(
            outcome=outcome, reason=model.reason, success=success, seed=self.seed, prompt=self.task.prompt,
            target=ctx.beliefs.wm.target_label, sim_time_s=ctx.t, wall_time_s=wall_s, log=str(self.recorder.path),
            metrics=report["metrics"], final_state=model.state, seen=ctx.beliefs.wm.seen_summary(),
            events=len(self.events),
            invariant_violations=report["invariant_violations"],
            faults=[e for e in self.events if e["kind"] == "fault"], tasks=tasks,
            realism=None if self.realtime else self.platform.realism.profile,
            target_seen_as=ctx.beliefs.wm.seen_descriptions.get(ctx.beliefs.wm.target_label or ""),
        )  # fmt: skip
        self.recorder.log(T.METRICS, result.metrics, ctx.t)
        self.recorder.log(T.SUMMARY, result.as_dict(), ctx.t)
        return result


def _gave_up(reason: str, limit_s: float, tel) -> str:
    """Why the run ends before the vehicle is down and disarmed (exit 3): said plainly."""
    where = f"{float(tel.p_world[2]):.1f} m up, {'armed' if tel.armed else 'disarmed'}, mode {tel.mode}"
    gave_up = f"giving up: not landed and disarmed after {limit_s:g} s and no longer descending ({where})"
    return f"{reason}; {gave_up}" if reason else gave_up


DEFAULT_MISSIONS = {
    TaskKind.FETCH_TO_PERSON: "fetch_and_handover.yaml",
    TaskKind.FETCH_TO_PLACE: "fetch_to_dropzone.yaml",
    TaskKind.SURVEY: "survey.yaml",
}


def task_allowed(mission: MissionSpec, task: Task) -> str | None:
    """Why `task` cannot run under `mission`, or None if it can."""
    if mission.task != task.kind.value:
        return (
            f"the prompt asks for a {task.kind.value} task but mission {mission.name!r} is a {mission.task} "
            f"mission; use missions/{DEFAULT_MISSIONS[task.kind]} (or leave --mission out)"
        )
    return None
