"""Set up and fly one mission from what the user typed: config, world, mission file, prompt, backend, log.

>>> # result = launch("bring me the red cup", seed=7)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.console import Console

from dronevla_cli.config import ConfigError, load_mission, load_platform, load_world
from dronevla_cli.feasibility import check_mission
from dronevla_cli.mission.intent import IntentError, parse_prompt
from dronevla_cli.mission.intent_plan import plan_tasks
from dronevla_cli.mission.runner import (
    DEFAULT_MISSIONS,
    MissionRunner,
    RunResult,
    build_sim_backend,
    default_log_path,
    task_allowed,
)
from dronevla_cli.resources import resolve_log_dir, resolve_mission, shipped_mission
from dronevla_cli.vehicle.base import VehicleError


class LaunchError(Exception):
    """The mission cannot start: a usage, config, mission-file or prompt error (one clear line), or
    (`exit_code` 3) a vehicle that does not answer or fails its pre-flight checks."""

    def __init__(self, message: str, exit_code: int = 2):
        super().__init__(message)
        self.exit_code = exit_code


def _metadata(prompt, task, seed, backend, mission_path, platform, world, mission) -> dict:
    return {
        "prompt": prompt, "task": task.kind.value, "target_query": task.target_query, "place": task.place,
        "seed": seed, "backend": backend, "mission_file": str(mission_path), "mission": mission.model_dump(mode="json"),
        "platform": platform.model_dump(mode="json"), "world": world.model_dump(mode="json"),
    }  # fmt: skip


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
            raise LaunchError(f"the TinyVLA grasp policy needs the vla extra (pip install 'dronevla[vla]'), "
                              f"or use --policy geometric: {exc}") from None
        except (ValueError, OSError, CompileError) as exc:
            raise LaunchError(f"cannot load the TinyVLA grasp policy: {exc}") from None
    return platform


def launch(
    prompt: str,
    seed: int = 0,
    mission_path: Path | None = None,
    config_path: Path | None = None,
    world_path: Path | None = None,
    backend: str = "sim",
    log_dir: Path | None = None,
    live: bool = False,
    console: Console | None = None,
    hooks: list | None = None,
    faults: list[str] | None = None,
    choose=None,
    autopilot: str = "auto",
    mavlink_out: str | None = None,
    signing_key: bytes | None = None,
    require_signing: bool = False,
    sensors: dict | None = None,
    connect: str | None = None,
    policy: str | None = None,
    foxglove_port: int | None = None,
    ardupilot_sitl: str | None = None,
    sitl_params: dict | None = None,
    position_source: str = "gps",
) -> RunResult:
    """Load everything, fly the mission and return its result; LaunchError before anything flies.

    `backend` "sitl" flies the sim through the MAVLink bridge imitating `autopilot` (px4 | ardupilot).
    `sensors` holds the command line's perception choices (detector, detector_model, pose,
    pose_model, camera: see `perception.factory.with_sensor_choices`).
    `backend` "mavlink" flies the real vehicle on `connect` in real time (see mission.real_backend).
    `policy` ("vla" or "geometric") overrides the platform config's grasp policy.
    `foxglove_port`: stream the log live over Foxglove's WebSocket protocol on that port.
    `backend` "ardupilot" has the real ArduCopter SITL firmware (`ardupilot_sitl`, else
    $DRONEVLA_ARDUPILOT_SITL) fly the sim drone (sim.ardupilot_backend); `sitl_params` are set on it.
    """
    if backend not in ("sim", "sitl", "ardupilot", "mavlink"):
        raise LaunchError(
            f"backend {backend!r} is not available; use 'sim' (the built-in MuJoCo simulation), 'sitl' "
            "(the same, through a real MAVLink socket), 'ardupilot' (the real ArduCopter SITL firmware "
            "flying the simulation) or 'mavlink' (a real vehicle, with --connect)"
        )
    _check_ardupilot_args(backend, autopilot, ardupilot_sitl, bool(faults or mavlink_out))
    if position_source not in ("gps", "mocap"):
        raise LaunchError(f"--position-source {position_source!r}: use gps or mocap")
    if position_source == "mocap" and backend != "ardupilot":
        raise LaunchError("--position-source mocap flies the simulated Vicon into the real firmware: "
                          "use it with --backend ardupilot (a lab runs: dronevla mocap forward)")
    if (backend == "mavlink") != (connect is not None):
        raise LaunchError(
            "--backend mavlink needs --connect (e.g. udpin:0.0.0.0:14550)"
            if backend == "mavlink"
            else "--connect is for --backend mavlink (a real vehicle)"
        )
    if backend == "mavlink" and (faults or mavlink_out):
        raise LaunchError(
            "--faults are injected into the simulation" if faults else "--mavlink-out is for --backend sitl"
        )
    if backend == "sitl" and autopilot not in ("px4", "ardupilot"):
        raise LaunchError("--backend sitl imitates an autopilot: add --autopilot px4 or ardupilot")
    if mavlink_out is not None:
        from dronevla_cli.vehicle.mavlink_io import ConnectionStringError, parse_connection

        try:
            parse_connection(mavlink_out)
        except ConnectionStringError as exc:
            raise LaunchError(f"--mavlink-out: {exc}") from None
    try:
        platform, platform_file = load_platform(config_path)
        if sensors:
            from dronevla_cli.perception.factory import with_sensor_choices

            try:
                platform = with_sensor_choices(platform, **sensors)
            except ValueError as exc:
                raise LaunchError(str(exc)) from None
        world = load_world(platform, platform_file, world_path)
        planned = plan_tasks(prompt, world, console)
        task = parse_prompt(prompt, tuple(world.places)) if planned is None else planned.first_task
        mission_path = shipped_mission(DEFAULT_MISSIONS[task.kind]) if mission_path is None else (
            resolve_mission(mission_path))
        mission = load_mission(mission_path)
        check_mission(mission, world, platform, resolve_mission(mission_path))
    except ConfigError as exc:
        raise LaunchError("\n".join(exc.problems)) from None
    except IntentError as exc:
        raise LaunchError(str(exc)) from None
    platform = _with_policy(platform, policy)
    why_not = task_allowed(mission, task)
    if why_not:
        raise LaunchError(why_not)
    if task.place is None and mission.place is not None:
        from dataclasses import replace

        task = replace(task, place=mission.place)
    if task.place is not None and task.place not in world.places:
        raise LaunchError(f"unknown place {task.place!r}; the world has: {', '.join(world.places) or 'none'}")

    from dronevla_cli.record.recorder import McapRecorder, RecorderError
    from dronevla_cli.record.writer_thread import ThreadedRecorder
    from dronevla_cli.sim.gl import RenderBackendError

    out_dir = resolve_log_dir(log_dir, platform.log_dir, platform_file)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LaunchError(f"cannot create the log folder {out_dir}: {exc.strerror}") from None
    if platform.camera.type != "sim" and backend != "mavlink":
        raise LaunchError(
            f"camera {platform.camera.type!r} needs a real vehicle backend: the sim backend renders its own "
            "camera (to run perception on a recorded flight: dronevla replay LOG --reprocess --detector ...)"
        )
    from contextlib import ExitStack, nullcontext

    real_detector = real_pose = None
    if backend != "mavlink":
        real_detector, real_pose = _real_perception(platform)  # before the sim: a missing model fails fast
    cleanup = ExitStack()
    try:
        if backend == "mavlink":
            from dronevla_cli.mission.real_backend import RealBackendError, build_real_backend

            try:
                sim_backend = build_real_backend(
                    platform, world, mission, connect, autopilot=autopilot, seed=seed,
                    signing_key=signing_key, require_signing=require_signing,
                )  # fmt: skip
            except RealBackendError as exc:
                raise LaunchError(str(exc), exc.exit_code) from None
            cleanup.callback(sim_backend.close)
            from dronevla_cli.sim.sitl import statustext_hook

            hooks = [*(hooks or []), statustext_hook]
            real_detector = sim_backend.detector if hasattr(sim_backend.detector, "on_result") else None
        elif backend == "ardupilot":
            from dronevla_cli.sim.sitl import statustext_hook

            sim_backend = _ardupilot_backend(platform, world, mission, seed, console, ardupilot_sitl,
                                             sitl_params, signing_key, require_signing,
                                             position_source)  # fmt: skip
            cleanup.callback(sim_backend.close)
            hooks = [*(hooks or []), statustext_hook]
        elif backend == "sitl":
            from dronevla_cli.sim.sitl import build_sitl_backend, statustext_hook

            sim_backend = build_sitl_backend(
                platform, world, mission, seed, autopilot,
                mavlink_out=mavlink_out, signing_key=signing_key, require_signing=require_signing,
            )  # fmt: skip
            cleanup.callback(sim_backend.close)
            sim_backend.vehicle.connect()
            hooks = [*(hooks or []), statustext_hook]
        else:
            sim_backend = build_sim_backend(platform, world, mission, seed)
    except RenderBackendError as exc:
        cleanup.close()
        raise LaunchError(str(exc)) from None
    except (ValueError, VehicleError) as exc:  # a malformed --mavlink-out, a bridge that does not answer
        cleanup.close()
        raise LaunchError(str(exc)) from None
    sim_backend.detector = real_detector or sim_backend.detector
    sim_backend.pose_estimator = real_pose or sim_backend.pose_estimator
    log_path = default_log_path(out_dir, mission, seed)
    metadata = _metadata(prompt, task, seed, backend, mission_path, platform, world, mission)
    metadata["faults"] = list(faults or [])
    queue = None
    if planned is not None:
        from dronevla_cli.mission.task_queue import TaskQueue

        metadata["intent"] = {"requests": [r.as_dict() for r in planned.plan.requests]}
        queue = TaskQueue(planned.plan, planned.matcher)
    if backend in ("sitl", "mavlink"):
        metadata["autopilot"] = autopilot
    if backend == "ardupilot":
        metadata.update(autopilot="ardupilot", ardupilot_warmup_sim_s=round(sim_backend.warmup_sim_s, 3),
                        position_source=position_source)
    if backend == "mavlink":
        metadata["connect"] = connect
        metadata["preflight"] = sim_backend.check.as_dict()
    if faults:
        from dronevla_cli.eval.faults import build_fault

        hooks = [*(hooks or []), *(build_fault(name, seed) for name in faults)]
    # Frees the GL context (and for sitl the sockets) at the end.
    sim_context = nullcontext() if sim_backend.sim is None else sim_backend.sim
    try:
        recorder = McapRecorder(log_path, metadata, live_port=foxglove_port)
    except RecorderError as exc:
        cleanup.close()
        if sim_backend.sim is not None:
            sim_backend.sim.close()
        raise LaunchError(str(exc)) from None
    if recorder.live_port is not None and console is not None:
        url = f"ws://127.0.0.1:{recorder.live_port}"
        console.print(f"live view: in Foxglove, Open connection, {url}", highlight=False)
    # Camera images are encoded on a writer thread, off the mission loop (record/writer_thread.py).
    with cleanup, sim_context, ThreadedRecorder(recorder) as recorder:
        if real_detector is not None:
            real_detector.on_result = lambda info: recorder.log("/perception/detector", info, info["frame_t"])
        panel = None
        if live and console is not None and console.is_terminal:
            from dronevla_cli.ui import LivePanel

            panel = LivePanel(console, prompt, seed)
        if queue is not None and choose is not None:
            queue.choose = _paused(panel, choose)
        runner = MissionRunner(platform, world, mission, task, seed, sim_backend, recorder,
                               on_status=panel.update if panel else None, hooks=hooks,
                               queue=queue)  # fmt: skip
        if panel:
            with panel:
                result = runner.run()
        else:
            result = runner.run()
        _report_mocap(sim_backend, result, recorder, console)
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
        raise LaunchError(f"--backend ardupilot is the real ArduCopter firmware: --autopilot {autopilot} "
                          "does not apply (use --backend sitl --autopilot px4 for the PX4 imitation)")
    if sim_only:
        raise LaunchError("--faults and --mavlink-out are for --backend sim / sitl")
    from dronevla_cli.sim.ardupilot_sitl import SitlError, find_sitl_binary

    try:
        find_sitl_binary(sitl_path)
    except SitlError as exc:
        raise LaunchError(str(exc)) from None


def _ardupilot_backend(platform, world, mission, seed, console, sitl_path, params, signing_key,
                       require_signing, position_source="gps"):  # fmt: skip
    """The real firmware on the sim, warmed up (progress on the console); LaunchError if it cannot be."""
    from dronevla_cli.sim.ardupilot_backend import ArdupilotBackendError, build_ardupilot_backend

    progress = (lambda line: console.print(line, highlight=False)) if console is not None else None
    try:
        return build_ardupilot_backend(
            platform, world, mission, seed, sitl_path=sitl_path, params=params, signing_key=signing_key,
            require_signing=require_signing, progress=progress, position_source=position_source,
        )  # fmt: skip
    except ArdupilotBackendError as exc:
        raise LaunchError(str(exc), exc.exit_code) from None
    except KeyboardInterrupt:  # Ctrl-C on the pad: the firmware is already stopped, nothing flew
        raise LaunchError("interrupted during the ArduPilot start-up: nothing flew", 1) from None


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
