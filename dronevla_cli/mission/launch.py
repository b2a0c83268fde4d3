"""Set up and fly one mission from what the user typed: config, world, mission file, prompt, backend, log.

>>> # result = launch("bring me the red cup", seed=7)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from dronevla_cli.backends import build_backend
from dronevla_cli.backends.base import Backend, BackendError
from dronevla_cli.backends.config import BACKENDS, BackendConfig, backend_config
from dronevla_cli.config import (
    ConfigError,
    MissionSpec,
    PlatformConfig,
    WorldSpec,
    load_mission,
    load_platform,
    load_world,
    with_realism,
)
from dronevla_cli.feasibility import check_mission
from dronevla_cli.intent.grammar import IntentError, parse_prompt
from dronevla_cli.intent.preflight import plan_tasks
from dronevla_cli.mission.runner import (
    DEFAULT_MISSIONS,
    Interrupts,
    MissionRunner,
    RunResult,
    default_log_path,
    task_allowed,
)
from dronevla_cli.record import topics as T  # noqa: N812 - the project's name for it
from dronevla_cli.record.writer_thread import ThreadedRecorder
from dronevla_cli.resources import resolve_log_dir, resolve_mission, shipped_mission
from dronevla_cli.types import Task
from dronevla_cli.vehicle.base import VehicleError


class LaunchError(Exception):
    """The mission cannot start: a usage, config, mission-file or prompt error (one clear line), or
    (`exit_code` 3) a vehicle that does not answer or fails its pre-flight checks."""

    def __init__(self, message: str, exit_code: int = 2):
        super().__init__(message)
        self.exit_code = exit_code


def _with_policy(platform, policy: str | None):
    """`platform` with its grasp policy set to `policy`, loaded once here so that a bad checkpoint is a
    LaunchError before anything flies."""
    from dronevla_cli.vla.compiled import CompileError
    from dronevla_cli.vla.factory import build_grasp_policy, choose_policy

    if policy is not None:
        per = platform.perception
        try:
            chosen = choose_policy(per.grasp_policy, policy)  # vla, vla-only (no veto) or geometric
        except ValueError as exc:
            raise LaunchError(str(exc)) from None
        platform = platform.model_copy(update={"perception": per.model_copy(update={"grasp_policy": chosen})})
    if platform.perception.grasp_policy.type == "vla":
        try:
            build_grasp_policy(platform.perception.grasp_policy, platform.gripper, np.eye(4))
        except ImportError as exc:
            raise LaunchError(
                f"the TinyVLA grasp policy needs the vla extra (pip install 'dronevla[vla]'), "
                f"or use --policy geometric: {exc}"
            ) from None
        except (ValueError, OSError, CompileError) as exc:
            raise LaunchError(f"cannot load the TinyVLA grasp policy: {exc}") from None
    return platform


@dataclass
class LaunchRequest:
    """What the user asked for: the prompt and every `dronevla run` option (see `launch`)."""

    prompt: str
    seed: int = 0
    mission_path: Path | None = None
    config_path: Path | None = None
    world_path: Path | None = None
    backend: str = "sim"
    log_dir: Path | None = None
    live: bool = False
    console: Console | None = None
    hooks: list | None = None  # per-tick callables on the runner (tests)
    faults: list[str] | None = None
    choose: Callable | None = None  # asks which object was meant (the terminal chooser)
    autopilot: str = "auto"
    mavlink_out: str | None = None
    signing_key: bytes | None = None
    require_signing: bool = False
    sensors: dict | None = None
    connect: str | None = None
    policy: str | None = None
    realism: str | None = None  # a realism profile of the platform config; None: the config's
    foxglove_port: int | None = None
    ardupilot_sitl: str | None = None
    sitl_params: dict | None = None
    position_source: str = "gps"


@dataclass
class _Plan:
    """The loaded specs and the task, before anything is built."""

    platform: PlatformConfig
    platform_file: Path
    world: WorldSpec
    mission: MissionSpec
    mission_path: Path
    task: Task
    planned: Any  # intent_plan's PlannedTasks, or None for a single task


def launch(prompt: str, seed: int = 0, **options: Any) -> RunResult:
    """Load everything, fly the mission and return its result; LaunchError before anything flies.

    `backend` "sitl" flies the sim through the MAVLink bridge imitating `autopilot` (px4 | ardupilot).
    `sensors` holds the command line's perception choices (detector, detector_model, pose,
    pose_model, camera: see `perception.factory.with_sensor_choices`).
    `backend` "mavlink" flies the real vehicle on `connect` in real time (see backends.mavlink).
    `policy` ("vla" or "geometric") overrides the platform config's grasp policy.
    `realism` picks a realism profile of the platform config (config/realism.py) instead of its default.
    `foxglove_port`: stream the log live over Foxglove's WebSocket protocol on that port.
    `backend` "ardupilot" has the real ArduCopter SITL firmware (`ardupilot_sitl`, else
    $DRONEVLA_ARDUPILOT_SITL) fly the sim drone (backends.ardupilot); `sitl_params` are set on it.
    """
    return fly(LaunchRequest(prompt, seed, **options))


def fly(req: LaunchRequest) -> RunResult:
    """The composition root: check, load, build the backend with its faults, record, run."""
    _check_usage(req)
    plan = _load_plan(req)
    out_dir = _log_folder(req, plan)
    faults = _faults(req)
    backend = _build_backend(req, plan, faults)
    metadata = _metadata(req, plan, backend)
    queue = None
    if plan.planned is not None:
        from dronevla_cli.mission.task_queue import TaskQueue

        queue = TaskQueue(plan.planned.plan, plan.planned.matcher)
    # From here a Ctrl-C is the mission's: counted now, acted on at the first tick (an abort on the pad),
    # not a KeyboardInterrupt while the runner is still being built (numba, models, the log).
    interrupts = Interrupts()
    interrupts.install()
    try:
        with backend:
            recorder = _open_recorder(req, default_log_path(out_dir, plan.mission, req.seed), metadata)
            # Camera images are encoded on a writer thread, off the mission loop (record/writer_thread.py).
            with ThreadedRecorder(recorder) as recorder:
                return _run(req, plan, backend, recorder, queue, interrupts)
    finally:
        interrupts.restore()


def _check_usage(req: LaunchRequest) -> None:
    """Usage errors of the backend options, before anything is loaded."""
    backend, faults = req.backend, bool(req.faults)
    if backend not in BACKENDS:
        raise LaunchError(
            f"backend {backend!r} is not available; use 'sim' (the built-in MuJoCo simulation), 'sitl' "
            "(the same, through a real MAVLink socket), 'ardupilot' (the real ArduCopter SITL firmware "
            "flying the simulation) or 'mavlink' (a real vehicle, with --connect)"
        )
    _check_ardupilot_args(backend, req.autopilot, req.ardupilot_sitl, bool(faults or req.mavlink_out))
    if req.realism is not None and backend == "mavlink":
        raise LaunchError(
            "--realism sets the simulation's error models; a real vehicle (--backend mavlink) has its own"
        )
    if req.position_source not in ("gps", "mocap"):
        raise LaunchError(f"--position-source {req.position_source!r}: use gps or mocap")
    if req.position_source == "mocap" and backend != "ardupilot":
        raise LaunchError(
            "--position-source mocap flies the simulated Vicon into the real firmware: "
            "use it with --backend ardupilot (a lab runs: dronevla mocap forward)"
        )
    if (backend == "mavlink") != (req.connect is not None):
        raise LaunchError(
            "--backend mavlink needs --connect (e.g. udpin:0.0.0.0:14550)"
            if backend == "mavlink"
            else "--connect is for --backend mavlink (a real vehicle)"
        )
    if backend == "mavlink" and (faults or req.mavlink_out):
        raise LaunchError(
            "--faults are injected into the simulation" if faults else "--mavlink-out is for --backend sitl"
        )
    if backend == "sitl" and req.autopilot not in ("px4", "ardupilot"):
        raise LaunchError("--backend sitl imitates an autopilot: add --autopilot px4 or ardupilot")
    if backend == "mavlink" and req.autopilot not in ("auto", "px4", "ardupilot"):
        raise LaunchError(f"--autopilot must be auto, px4 or ardupilot, not {req.autopilot!r}")
    if req.mavlink_out is not None:
        from dronevla_cli.vehicle.mavlink_io import ConnectionStringError, parse_connection

        try:
            parse_connection(req.mavlink_out)
        except ConnectionStringError as exc:
            raise LaunchError(f"--mavlink-out: {exc}") from None


def _load_plan(req: LaunchRequest) -> _Plan:
    """Config, world, prompt and mission file, checked against each other; LaunchError if they do not fit."""
    try:
        platform, platform_file = load_platform(req.config_path)
        if req.sensors:
            from dronevla_cli.perception.factory import with_sensor_choices

            try:
                platform = with_sensor_choices(platform, **req.sensors)
            except ValueError as exc:
                raise LaunchError(str(exc)) from None
        world = load_world(platform, platform_file, req.world_path)
        planned = plan_tasks(req.prompt, world, req.console)
        task = parse_prompt(req.prompt, tuple(world.places)) if planned is None else planned.first_task
        mission_path = (
            shipped_mission(DEFAULT_MISSIONS[task.kind])
            if req.mission_path is None
            else (resolve_mission(req.mission_path))
        )
        mission = load_mission(mission_path)
        check_mission(mission, world, platform, resolve_mission(mission_path))
    except ConfigError as exc:
        raise LaunchError("\n".join(exc.problems)) from None
    except IntentError as exc:
        raise LaunchError(str(exc)) from None
    platform = _with_policy(platform, req.policy)
    try:
        platform = with_realism(platform, req.realism)
    except ValueError as exc:
        raise LaunchError(f"--realism: {exc}") from None
    why_not = task_allowed(mission, task)
    if why_not:
        raise LaunchError(why_not)
    if task.place is None and mission.place is not None:
        task = replace(task, place=mission.place)
    if task.place is not None and task.place not in world.places:
        raise LaunchError(f"unknown place {task.place!r}; the world has: {', '.join(world.places) or 'none'}")
    return _Plan(platform, platform_file, world, mission, mission_path, task, planned)


def _log_folder(req: LaunchRequest, plan: _Plan) -> Path:
    out_dir = resolve_log_dir(req.log_dir, plan.platform.log_dir, plan.platform_file)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LaunchError(f"cannot create the log folder {out_dir}: {exc.strerror}") from None
    if plan.platform.camera.type != "sim" and req.backend != "mavlink":
        raise LaunchError(
            f"camera {plan.platform.camera.type!r} needs a real vehicle backend: the sim backend renders "
            "its own camera (to run perception on a recorded flight: dronevla replay LOG --reprocess "
            "--detector ...)"
        )
    return out_dir


def _faults(req: LaunchRequest) -> list:
    """The named faults, each drawn from (seed, name): built before the backend, which wires them in."""
    if not req.faults:
        return []
    from dronevla_cli.eval.faults import build_faults

    return build_faults(list(req.faults), req.seed)


def _backend_config(req: LaunchRequest) -> BackendConfig:
    """The typed config of the backend the options name (checked by `_check_usage` already)."""
    link = {"signing_key": req.signing_key, "require_signing": req.require_signing}
    options: dict[str, dict[str, Any]] = {
        "sim": {},
        "sitl": {"autopilot": req.autopilot, "mavlink_out": req.mavlink_out, **link},
        "ardupilot": {"sitl_path": req.ardupilot_sitl, "params": req.sitl_params,
                      "position_source": req.position_source, **link},
        "mavlink": {"connect": req.connect, "autopilot": req.autopilot, **link},
    }  # fmt: skip
    return backend_config({"type": req.backend, **options[req.backend]})


def _build_backend(req: LaunchRequest, plan: _Plan, faults: list) -> Backend:
    """The backend, the config's real models in place of the sim's; LaunchError if it cannot be built."""
    from dronevla_cli.sim.gl import RenderBackendError

    detector = pose = None
    if req.backend != "mavlink":
        detector, pose = _real_perception(plan.platform)  # before the sim: a missing model fails fast
    console = req.console
    progress = (lambda line: console.print(line, highlight=False)) if console is not None else None
    try:
        specs = (plan.platform, plan.world, plan.mission)
        return build_backend(_backend_config(req), specs, req.seed, faults, detector=detector,
                             pose_estimator=pose, progress=progress)  # fmt: skip
    except BackendError as exc:
        raise LaunchError(str(exc), exc.exit_code) from None
    except (
        RenderBackendError,
        ValueError,
        VehicleError,
    ) as exc:  # a malformed --mavlink-out, a silent bridge
        raise LaunchError(str(exc)) from None
    except (
        KeyboardInterrupt
    ):  # Ctrl-C on the pad (the firmware's warm-up): everything is stopped, nothing flew
        raise LaunchError(f"interrupted during the {req.backend} start-up: nothing flew", 1) from None


def _metadata(req: LaunchRequest, plan: _Plan, backend: Backend) -> dict:
    task, mission = plan.task, plan.mission
    metadata: dict[str, Any] = {
        "prompt": req.prompt, "task": task.kind.value, "target_query": task.target_query, "place": task.place,
        "seed": req.seed, "backend": req.backend, "mission_file": str(plan.mission_path),
        "mission": mission.model_dump(mode="json"), "platform": plan.platform.model_dump(mode="json"),
        "world": plan.world.model_dump(mode="json"), "faults": list(req.faults or []),
        "realism": None if req.backend == "mavlink" else plan.platform.realism.profile,
    }  # fmt: skip
    if plan.planned is not None:
        metadata["intent"] = {"requests": [r.as_dict() for r in plan.planned.plan.requests]}
    if req.backend in ("sitl", "mavlink"):
        metadata["autopilot"] = req.autopilot
    if req.backend == "ardupilot":
        from dronevla_cli.backends.ardupilot import ArdupilotBackend

        assert isinstance(backend, ArdupilotBackend)
        metadata.update(autopilot="ardupilot", ardupilot_warmup_sim_s=round(backend.warmup_sim_s, 3),
                        position_source=req.position_source)  # fmt: skip
    if req.backend == "mavlink":
        from dronevla_cli.backends.mavlink import MavlinkBackend

        assert isinstance(backend, MavlinkBackend)
        metadata.update(connect=req.connect, preflight=backend.check.as_dict())
    return metadata


def _open_recorder(req: LaunchRequest, log_path: Path, metadata: dict) -> Any:
    from dronevla_cli.record.recorder import McapRecorder, RecorderError

    try:
        recorder = McapRecorder(log_path, metadata, live_port=req.foxglove_port)
    except RecorderError as exc:
        raise LaunchError(str(exc)) from None
    if recorder.live_port is not None and req.console is not None:
        url = f"ws://127.0.0.1:{recorder.live_port}"
        req.console.print(f"live view: in Foxglove, Open connection, {url}", highlight=False)
    return recorder


def _run(
    req: LaunchRequest, plan: _Plan, backend: Backend, recorder: Any, queue: Any, interrupts: Interrupts
) -> RunResult:
    """The runner on `backend`, with the live panel when asked for; the mocap report after it."""
    if hasattr(backend.detector, "on_result"):  # a real model's timings and failures into the log
        backend.detector.on_result = lambda info: recorder.log(T.DETECTOR, info, info["frame_t"])
    panel = None
    if req.live and req.console is not None and req.console.is_terminal:
        from dronevla_cli.ui import LivePanel

        panel = LivePanel(req.console, req.prompt, req.seed)
    if queue is not None and req.choose is not None:
        queue.choose = _paused(panel, req.choose)
    runner = MissionRunner(plan.platform, plan.world, plan.mission, plan.task, req.seed, backend, recorder,
                           on_status=panel.update if panel else None, hooks=req.hooks,
                           queue=queue, interrupts=interrupts)  # fmt: skip
    if panel:
        with panel:
            result = runner.run()
    else:
        result = runner.run()
    _report_mocap(backend, result, recorder, req.console)
    return result


def _report_mocap(backend, result, recorder, console) -> None:
    """--position-source mocap: the EKF's error against the truth into the metrics and the log."""
    feed = getattr(backend, "mocap_feed", None)
    if feed is None:
        return
    report = {**feed.meter.report(), "odometry_sent": feed.forwarder.stats.sent if feed.forwarder else 0}
    result.metrics["ekf_error_vs_truth"] = report
    recorder.log("/mocap/ekf_error", report, result.sim_time_s)
    if console is not None and report.get("samples"):
        console.print(f"EKF vs truth (mocap, GPS off): {report['rms_m'] * 100:.1f} cm RMS, "
                      f"{report['max_m'] * 100:.1f} cm max over {report['samples']} samples",
                      highlight=False)  # fmt: skip


def _check_ardupilot_args(backend: str, autopilot: str, sitl_path: str | None, sim_only: bool) -> None:
    """Usage errors of --backend ardupilot, and a missing firmware binary, before anything is built."""
    if sitl_path is not None and backend != "ardupilot":
        raise LaunchError("--ardupilot-sitl is for --backend ardupilot")
    if backend != "ardupilot":
        return
    if autopilot not in ("auto", "ardupilot"):
        raise LaunchError(
            f"--backend ardupilot is the real ArduCopter firmware: --autopilot {autopilot} "
            "does not apply (use --backend sitl --autopilot px4 for the PX4 imitation)"
        )
    if sim_only:
        raise LaunchError("--faults and --mavlink-out are for --backend sim / sitl")
    from dronevla_cli.sim.ardupilot_sitl import SitlError, find_sitl_binary

    try:
        find_sitl_binary(sitl_path)
    except SitlError as exc:
        raise LaunchError(str(exc)) from None


def _paused(panel, choose):
    """The chooser with the live panel stopped while the user answers (else it redraws over the prompt)."""
    if panel is None:
        return choose

    def ask(request, candidates):
        with panel.paused():
            return choose(request, candidates)

    return ask


def _real_perception(platform):
    """(detector, pose estimator): the real models the config names in place of the sim's, else None.

    In the dry-run the detector runs in the control thread: the sim clock waits for it, so the
    mission stays deterministic however slow the model is on this machine.
    """
    from dronevla_cli.perception.errors import UnavailableError
    from dronevla_cli.perception.factory import build_detector, build_pose_estimator

    det_cfg, pose_cfg = platform.perception.detector, platform.perception.pose_estimator
    try:
        detector = build_detector(det_cfg, seed=0, threaded=False) if det_cfg.type != "oracle" else None
        pose = build_pose_estimator(pose_cfg) if pose_cfg.type != "sim" else None
    except UnavailableError as exc:
        raise LaunchError(str(exc)) from None
    return detector, pose
