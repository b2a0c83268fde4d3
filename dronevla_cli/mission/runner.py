"""The mission loop: the one place that wires vehicle, camera, perception, planner, machine and log.

One loop at the control rate: read telemetry and (when the state needs it and a frame is due) a
camera frame; run the safety guards and the state timeout; tick the state's behaviour; send the
setpoint; record; sleep until the next tick on the mission Clock (sim time in a dry-run).
"""

from __future__ import annotations

import math
import re
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from dronevla_cli.config import MissionSpec, PlatformConfig, WorldSpec
from dronevla_cli.eval.invariants import InvariantChecker
from dronevla_cli.geometry import Geofence, camera_mount_transform
from dronevla_cli.mission.context import MissionContext, TableGeometry
from dronevla_cli.mission.guards import check_guards, state_timeout_s, timeout_event
from dronevla_cli.mission.phases import Phases
from dronevla_cli.mission.states import RESUMABLE, TERMINAL_STATES, MissionModel, build_machine
from dronevla_cli.record import metrics as log_metrics
from dronevla_cli.types import Path, Task, TaskKind
from dronevla_cli.vehicle.base import VehicleError

# Which states need camera frames: at the perception rate, or at a slower rate that only watches
# for people (transit legs). Other states render nothing: the sim is faster for it.
FULL_PERCEPTION = {"survey_scan", "approach_align", "grasp_servo", "grasp_close", "grasp_verify", "reacquire",
                   "handover_align", "handover_present", "handover_release"}  # fmt: skip
WATCH_PERCEPTION = {"survey_move", "approach_transit", "deliver_lift", "deliver_transit", "deliver_place",
                    "handover_retreat", "return_transit", "back_off", "hold", "failsafe"}  # fmt: skip
DETECT_TARGET = {"survey_scan", "approach_align", "grasp_servo", "grasp_close", "grasp_verify", "reacquire"}
WATCH_HZ = 5.0
TRANSIT_LEGS = {"approach_transit": "home_to_object", "deliver_transit": None, "return_transit": "to_home"}
TRUTH_HZ = 10.0
OVERRUN_LOG_S = 1.0  # a real-time loop that runs late logs it at most this often


@dataclass
class RunResult:
    """What `dronevla run` reports."""

    outcome: str
    reason: str
    success: bool
    seed: int
    prompt: str
    target: str | None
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
        } | ({} if self.tasks is None else {"tasks": self.tasks})


class Interrupts:
    """Ctrl-C handling: the first is an abort (return and land), the second lands where it is."""

    def __init__(self) -> None:
        self.count = 0
        self.handled = 0
        self._previous: Any = None

    def install(self) -> None:
        self._previous = signal.signal(signal.SIGINT, self._handler)

    def restore(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)

    def _handler(self, signum, frame) -> None:  # noqa: ARG002
        self.count += 1

    def pending(self) -> str | None:
        if self.count > self.handled:
            self.handled = self.count
            return "abort" if self.handled == 1 else "land_now"
        return None


@dataclass
class SimBackend:
    """The in-process MuJoCo world and everything built on it for one seeded mission."""

    sim: Any
    vehicle: Any
    clock: Any
    camera: Any
    detector: Any
    pose_estimator: Any
    actor: Any


INTERRUPTED_RETURN = "interrupted by the user: returned and landed"
INTERRUPTED_LAND = "interrupted by the user twice: landed where it was"


def _interrupt_reason(reason: str | None, action: str) -> str:
    """The summary's reason after a Ctrl-C: the first returns and lands, a second lands at once."""
    if action == "abort":
        return reason or INTERRUPTED_RETURN
    return INTERRUPTED_LAND if reason in (None, "", INTERRUPTED_RETURN) else reason


def build_sim_backend(
    platform: PlatformConfig, world: WorldSpec, mission: MissionSpec, seed: int
) -> SimBackend:
    """Construct the simulation, its vehicle, clock, camera, detector and pose estimator."""
    from dronevla_cli.clock import SimClock
    from dronevla_cli.perception.human import SimPoseEstimator
    from dronevla_cli.perception.oracle import OracleDetector
    from dronevla_cli.sim.actors import HandoverActor
    from dronevla_cli.sim.simulation import Simulation
    from dronevla_cli.vehicle.sim_vehicle import SimVehicle

    sim = Simulation(platform, world, seed, handover_reach_m=mission.handover.release_reach_m)
    rngs = np.random.default_rng([seed, 1]).spawn(2)  # [1]: the pose estimator's noise
    det_cfg = platform.perception.sim_detector
    # Seeded per frame (not one stream): `dronevla replay --reprocess` can re-run it on logged frames.
    detector = OracleDetector(seed=seed, box_noise_px=det_cfg.box_noise_px, miss_rate=det_cfg.miss_rate,
                              false_positive_rate=det_cfg.false_positive_rate)  # fmt: skip
    pose_cfg = platform.perception.sim_pose_estimator
    pose = SimPoseEstimator(sim.person_keypoints_world, rngs[1], noise_px=pose_cfg.noise_px,
                            noise_world_m=pose_cfg.noise_world_m)  # fmt: skip
    failsafe = "RTL" if mission.safety.failsafe == "return" else "LAND"
    vehicle = SimVehicle(sim, geofence=Geofence.from_world(world, mission), gcs_failsafe_action=failsafe)
    return SimBackend(sim, vehicle, SimClock(sim), sim, detector, pose, HandoverActor(sim, mission.handover))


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
        backend: SimBackend,
        recorder: Any,
        on_status: Callable[[dict], None] | None = None,
        hooks: list[Callable[[MissionRunner], None]] | None = None,
        queue: Any = None,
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
        self.metrics = log_metrics.MissionMetrics.for_mission(mission.model_dump(mode="json"))
        fence_xy = Geofence.from_world(world, mission).xy_box
        self.invariants = InvariantChecker(mission.safety.clearance_m, mission.handover.distance_m, fence_xy)
        self._commanded = False
        self.model = MissionModel(RESUMABLE)
        self.machine = build_machine(mission, self.model)
        mount = platform.camera.mount
        T_body_cam = camera_mount_transform(mount.offset_m, math.radians(mount.pitch_down_deg))  # noqa: N806
        self.ctx = MissionContext(
            mission=mission, platform=platform, world=world, task=task, vehicle=backend.vehicle,
            detector=backend.detector, pose_estimator=backend.pose_estimator,
            grasp_policy=build_grasp_policy(platform.perception.grasp_policy, platform.gripper, T_body_cam,
                                            # A real-time backend runs it on a worker thread.
                                            asynchronous=getattr(backend, "realtime", False)),
            planner=GridPlanner(search=mission.planning.search),
            T_body_cam=T_body_cam, log_event=self.log_event, log_path=self.log_path, log_message=self._log,
            table=TableGeometry.from_world(world), model=self.model, queue=queue,
        )  # fmt: skip
        self.phases = Phases(self.ctx)
        self.interrupts = Interrupts()
        self.events: list[dict] = []
        self.last_event: str = ""
        self._last_command: Any = None
        self._frames = 0
        self._next_frame_t = 0.0
        self._next_truth_t = 0.0
        self._ignored: set[tuple[str, str]] = set()
        self._collisions_seen = 0
        self._triggers: dict[str, set[str]] = {}
        self._truth_target_logged: str | None = None  # the label whose truth was logged (a queue has several)
        self._truth_handover_logged: dict | None = None  # the release it was logged for
        # A real vehicle (no simulation): no ground truth, and the loop keeps to the wall clock.
        self.realtime = backend.sim is None
        self._overruns = 0
        self._overrun_max_s = 0.0
        self._next_overrun_log_t = 0.0

    # ---- recording -----------------------------------------------------------------------------

    def _log(self, topic: str, msg: dict) -> None:
        """Record a message and let the metrics see exactly what the log holds."""
        self.recorder.log(topic, msg, self.ctx.t)
        self.metrics.on_message(topic, msg)
        if topic == log_metrics.GRASP_DECISION:
            self._log_grasp_truth(msg)

    def _log_grasp_truth(self, decision: dict) -> None:
        """Whether the target really was in the capture zone when the grasp policy decided (metrics only)."""
        sim, label = self.backend.sim, self.ctx.wm.target_label
        known = label in sim.object_names
        self._log(log_metrics.TRUTH_GRASP, {
            "frame_t": decision["frame_t"], "label": label, "command": decision["command"],
            "vla_command": decision.get("vla_command"), "veto": decision.get("veto"),
            "in_zone": bool(known and sim.capture_zone_contains(label)),
            "margin_m": sim.capture_margin_m(label) if known else None})  # fmt: skip

    def log_event(self, kind: str, **details: Any) -> None:
        msg = {"kind": kind, "state": self.model.state, **details}
        self.events.append({"t": self.ctx.t, **msg})
        self.last_event = kind
        self._log(log_metrics.EVENT, msg)

    def log_path(self, path: Path) -> None:
        self._log(log_metrics.PATH, {"leg": path.leg, "waypoints": path.waypoints, "length_m": path.length_m})

    # ---- the loop -------------------------------------------------------------------------------

    def fire(self, event: str, source: str, **details: Any) -> bool:
        state = self.model.state
        if event not in self.triggers(state):
            if (state, event) not in self._ignored:
                self._ignored.add((state, event))
                self.log_event("ignored_event", event=event, source=source)
            return False
        if event in ("person_too_close", "link_degraded"):
            self.model.resume_state = state if state in RESUMABLE else None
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

    def _enter(self, state: str) -> None:
        ctx = self.ctx
        ctx.state_t0 = ctx.t
        ctx.scratch = {}
        enter = getattr(self.phases, f"enter_{state}", None)
        if enter is not None:
            self._call_phase(enter, state)

    def _call_phase(self, fn: Callable[[], str | None], state: str) -> str | None:
        """Run a phase callback; a command the vehicle refused is logged, and the guards and state
        timeouts deal with what follows (e.g. a link that stays down)."""
        try:
            return fn()
        except VehicleError as exc:
            self.log_event("vehicle_error", result=exc.result, where=exc.where, detail=str(exc))
            return "abort" if state == "preflight" else None

    def _perceive(self, state: str) -> None:
        ctx = self.ctx
        ctx.frame = None
        ctx.detections = []
        if state in FULL_PERCEPTION:
            period = 1.0 / self.platform.rates.perception_hz
        elif state in WATCH_PERCEPTION:
            period = 1.0 / WATCH_HZ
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
            dets = ctx.detector.detect(frame, [query])
            # A detector in a worker thread answers for an earlier frame: localise with that one.
            det_frame = getattr(ctx.detector, "result_frame", None) or frame
            calls.append(([query], dets))
        if state == "survey_scan":
            inventory = ctx.detector.detect(frame, [])
            calls.append(([], inventory))
            ctx.wm.add_detections(getattr(ctx.detector, "result_frame", None) or frame, inventory, None)
        if state in DETECT_TARGET and dets:
            if ctx.wm.target_label is None:
                ctx.wm.add_detections(det_frame, dets, query)
            else:
                # Near the target, fuse only its own views: they refine the grasp pose.
                mine = [d for d in dets if d.label == ctx.wm.target_label]
                ctx.wm.add_detections(det_frame, mine, query)
                ctx.wm.update_target(det_frame, dets)
        ctx.detections = dets
        poses = ctx.pose_estimator.estimate(frame)
        ctx.wm.add_person(poses)
        self._record_frame(state, frame, calls, poses)

    def _record_frame(self, state: str, frame, calls, poses) -> None:
        rec, ctx = self.recorder, self.ctx
        rec.log_image("/camera/rgb", frame.rgb, frame.t)
        k = frame.intrinsics
        info = {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                "T_world_cam": frame.T_world_cam}  # fmt: skip
        if k.distortion != "none":  # a real camera's lens model, for LogCamera and replay
            info.update(distortion=k.distortion, coeffs=k.coeffs)
        rec.log("/camera/info", info, frame.t)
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
            est = ctx.wm.person
            rec.log("/perception/human", {
                "keypoints_world": p.keypoints_world, "keypoints_px": p.keypoints_px, "visibility": p.visibility,
                "estimate_xy": None if est is None else est.p_xy,
                "facing_yaw": None if est is None else est.facing_yaw}, frame.t)  # fmt: skip

    def _send(self) -> None:
        ctx = self.ctx
        if ctx.velocity_cmd is not None:
            v, yaw_rate = ctx.velocity_cmd
            self.backend.vehicle.set_velocity_target(np.asarray(v, dtype=float), float(yaw_rate))
            self._last_command = ("velocity", np.asarray(v, dtype=float), float(yaw_rate))
            self.recorder.log(
                "/vehicle/setpoint", {"mode": "velocity", "v_world": v, "yaw_rate": yaw_rate}, ctx.t
            )
            return
        sp = ctx.setpoint
        if sp is None:
            # A tick that changed state set nothing: hold where we are rather than stop streaming.
            if self._last_command is None or self._last_command[0] == "velocity":
                ctx.hold_here()
                sp = ctx.setpoint
            else:
                sp = self._last_command[1]
        sent = self.backend.vehicle.set_position_target(sp.p_world, sp.yaw_rad, sp.v_world)
        clamped = bool(getattr(sent, "clamped", False))
        sp_sent = getattr(sent, "setpoint", sp)
        if clamped:
            self.log_event("setpoint_clamped", requested=sp.p_world, sent=sp_sent.p_world)
        self._last_command = ("position", sp_sent)
        self.recorder.log("/vehicle/setpoint", {"mode": "position", "p_world": sp_sent.p_world,
                                                "v_world": sp_sent.v_world, "yaw": sp_sent.yaw_rad,
                                                "clamped": clamped}, ctx.t)  # fmt: skip

    def _record_tick(self, state: str) -> None:
        ctx, tel, sim = self.ctx, self.ctx.tel, self.backend.sim
        self.recorder.log_pose("/vehicle/pose", tel.p_world, tel.q_world_body, ctx.t)
        leg = ctx.active_leg[0] if state in TRANSIT_LEGS and ctx.active_leg is not None else None
        telemetry = {
            "p_world": tel.p_world, "v_world": tel.v_world, "yaw": tel.yaw_rad, "armed": tel.armed,
            "mode": tel.mode, "landed": tel.landed, "battery_frac": tel.battery_frac, "link_age_s": tel.link_age_s,
            "gripper_closed": tel.gripper_closed, "state": state, "leg": leg}  # fmt: skip
        self.recorder.log(log_metrics.TELEMETRY, telemetry, ctx.t)
        if sim is None:  # a real flight: no truth; of the invariants only the geofence can be checked
            self.metrics.on_tick(telemetry, None)
            self.invariants.tick(
                ctx.t, state, tel.p_world, tel.landed, (math.inf, math.inf), self._commanded, 0
            )
            return
        # Ground truth from the simulator: for metrics and replay only, never for decisions.
        person = {"p_xy": np.asarray(sim.person_position(), dtype=float), "yaw": float(sim.person_yaw())}
        self.recorder.log(log_metrics.TRUTH_PERSON, person, ctx.t)
        self.metrics.on_tick(telemetry, person)
        # Measured on the vehicle side where it can say (the sim vehicle), not from our own flag.
        age_s = getattr(self.backend.vehicle, "setpoint_age_s", None)
        self.invariants.tick(ctx.t, state, tel.p_world, tel.landed, person["p_xy"], self._commanded,
                             len(sim.collisions), setpoint_age_s=age_s, link_age_s=tel.link_age_s)  # fmt: skip
        if ctx.t + 1e-9 >= self._next_truth_t:
            self._next_truth_t = ctx.t + 1.0 / TRUTH_HZ
            self.recorder.log(
                "/truth/person_keypoints", {"keypoints_world": sim.person_keypoints_world()}, ctx.t
            )
            if self._frames % 5 == 0:
                self.recorder.log("/truth/objects", {"objects": {n: sim.object_position(n) for n in sim.object_names},
                                                     "held": sim.held_object()}, ctx.t)  # fmt: skip
        collisions = sim.collisions
        for c in collisions[self._collisions_seen :]:
            self.log_event("collision", **(c if isinstance(c, dict) else vars(c)))
        self._collisions_seen = len(collisions)

    def status(self) -> dict:
        ctx, tel = self.ctx, self.ctx.tel
        return {
            "state": self.model.state, "t": ctx.t, "p_world": None if tel is None else tel.p_world,
            "target": ctx.wm.target_label, "target_p": ctx.wm.target_position(),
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
            if self.backend.sim is not None:
                self.recorder.log("/truth/objects", {"objects": {n: self.backend.sim.object_position(n)
                                                                 for n in self.backend.sim.object_names}}, ctx.t)  # fmt: skip
            self.recorder.log(
                "/mission/state", {"from": None, "to": self.model.state, "event": "start"}, ctx.t
            )
            if ctx.queue is not None:
                ctx.queue.log_queue(ctx)
            self._enter(self.model.state)
            tick = 0
            hard_stop = self.mission.max_mission_s + 60.0
            while self.model.state not in TERMINAL_STATES:
                ctx.t = clock.now()
                ctx.tel = vehicle.telemetry()
                ctx.setpoint = None
                ctx.velocity_cmd = None
                state = self.model.state
                for hook in self.hooks:
                    hook(self)
                if self.backend.actor is not None:
                    self.backend.actor.update(ctx.t)
                if self.realtime and hasattr(self.backend.camera, "add_pose"):
                    self.backend.camera.add_pose(ctx.t, ctx.tel.p_world, ctx.tel.q_world_body)
                self._perceive(state)
                fired = False
                pending = self.interrupts.pending()
                if pending:
                    self.log_event("interrupt", action=pending)
                    self.model.reason = _interrupt_reason(self.model.reason, pending)
                    fired = self.fire(pending, "operator")
                # Landing, or watching the autopilot land: only the state's own bound may end it.
                on_the_way_down = state in ("land", "yielded")
                if not fired and ctx.t > self.mission.max_mission_s and not on_the_way_down:
                    self.model.reason = (
                        self.model.reason or f"mission time limit {self.mission.max_mission_s:g} s"
                    )
                    fired = self.fire("land_now", "mission_timeout")
                if not fired and ctx.t > hard_stop and not on_the_way_down:
                    fired = self.fire("fail", "mission_timeout")
                if not fired:
                    guard = check_guards(ctx, self.triggers(state))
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
                    tick_fn = getattr(self.phases, f"tick_{state}", None)
                    event = self._call_phase(tick_fn, state) if tick_fn is not None else None
                    if event is not None:
                        self.fire(event, "phase")
                # On the ground before take-off and while landing, the autopilot flies its own mode.
                idle = (
                    ctx.setpoint is None
                    and ctx.velocity_cmd is None
                    and state in ("preflight", "takeoff", "land", "yielded")
                )
                self._commanded = self.model.state not in TERMINAL_STATES and not idle
                if self._commanded:
                    self._send()
                self._record_tick(state)
                self.capture_truth()
                if self.on_status is not None and tick % status_every == 0:
                    self.on_status(self.status())
                tick += 1
                if self.realtime:
                    self._check_overrun(clock.now() - (ctx.t + dt), state)
                clock.sleep_until(ctx.t + dt)
        finally:
            self.interrupts.restore()
            if hasattr(ctx.grasp_policy, "close"):  # an asynchronous policy's worker thread
                ctx.grasp_policy.close(timeout_s=2.0)
        return self._finish(time.perf_counter() - wall0)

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
        metrics = self.metrics.as_dict()
        if self.realtime:
            self.log_event("loop_timing", control_hz=self.platform.rates.control_hz, overruns=self._overruns,
                           max_late_s=round(self._overrun_max_s, 4))  # fmt: skip
        final = self.backend.vehicle.telemetry()
        self.invariants.finish(ctx.t, bool(final.landed), bool(final.armed))
        success = model.state == "done" and outcome in ("delivered", "surveyed")
        tasks = None
        if ctx.queue is not None:
            ctx.queue.close_open(ctx.t, "aborted" if model.outcome != "not_found" else "not_found")
            tasks = ctx.queue.summary()
            if outcome == "delivered" and not ctx.queue.all_delivered:
                outcome, success = "partial", False
                model.reason = model.reason or "not every task was delivered"
        result = RunResult(
            outcome=outcome, reason=model.reason, success=success, seed=self.seed, prompt=self.task.prompt,
            target=ctx.wm.target_label, sim_time_s=ctx.t, wall_time_s=wall_s, log=str(self.recorder.path),
            metrics=metrics, final_state=model.state, seen=ctx.wm.seen_summary(), events=len(self.events),
            invariant_violations=self.invariants.violations,
            faults=[e for e in self.events if e["kind"] == "fault"], tasks=tasks,
        )  # fmt: skip
        self.recorder.log("/metrics", metrics, ctx.t)
        self.recorder.log("/mission/summary", result.as_dict(), ctx.t)
        return result

    def capture_truth(self) -> None:
        """Log the ground truth the metrics compare against: the target when located, the person at release."""
        sim, ctx = self.backend.sim, self.ctx
        if sim is None:
            return
        label = ctx.wm.target_label
        if self._truth_target_logged != label and ctx.target_estimate_at_locate is not None and label:
            self._truth_target_logged = label
            if label not in sim.object_names:  # the mission took a false positive for the target
                self._log(log_metrics.TRUTH_TARGET, {"label": label, "p_world": None, "exists": False})
                return
            self._log(
                log_metrics.TRUTH_TARGET,
                {
                    "label": ctx.wm.target_label,
                    "p_world": np.asarray(sim.object_position(ctx.wm.target_label), dtype=float),
                },
            )
        if ctx.released_at is not None and self._truth_handover_logged is not ctx.released_at:
            self._truth_handover_logged = ctx.released_at
            self._log(log_metrics.TRUTH_HANDOVER, {"p_xy": np.asarray(sim.person_position(), dtype=float),
                                         "yaw": float(sim.person_yaw())})  # fmt: skip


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
