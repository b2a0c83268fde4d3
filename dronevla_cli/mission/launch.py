"""Set up and fly one mission from what the user typed: config, world, mission file, prompt, backend, log.

>>> # result = launch("bring me the red cup", seed=7)
"""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

from dronevla_cli.config import PROJECT_ROOT, ConfigError, load_mission, load_platform, load_world
from dronevla_cli.mission.intent import IntentError, parse_prompt
from dronevla_cli.mission.runner import (
    DEFAULT_MISSIONS,
    MissionRunner,
    RunResult,
    build_sim_backend,
    default_log_path,
    task_allowed,
)


class LaunchError(Exception):
    """The mission cannot start: a usage, config, mission-file or prompt error (one clear line)."""


def _metadata(prompt, task, seed, backend, mission_path, platform, world, mission) -> dict:
    return {
        "prompt": prompt, "task": task.kind.value, "target_query": task.target_query, "place": task.place,
        "seed": seed, "backend": backend, "mission_file": str(mission_path), "mission": mission.model_dump(mode="json"),
        "platform": platform.model_dump(mode="json"), "world": world.model_dump(mode="json"),
    }  # fmt: skip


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
    sensors: dict | None = None,
) -> RunResult:
    """Load everything, fly the mission and return its result; LaunchError before anything flies.

    `sensors` holds the command line's perception choices (detector, detector_model, pose,
    pose_model, camera: see `perception.factory.with_sensor_choices`).
    """
    if backend != "sim":
        raise LaunchError(
            f"backend {backend!r} is not available yet; the built-in MuJoCo simulation is 'sim'"
        )
    try:
        platform, platform_file = load_platform(config_path)
        if sensors:
            from dronevla_cli.perception.factory import with_sensor_choices

            try:
                platform = with_sensor_choices(platform, **sensors)
            except ValueError as exc:
                raise LaunchError(str(exc)) from None
        world = load_world(platform, platform_file, world_path)
        task = parse_prompt(prompt, tuple(world.places))
        if mission_path is None:
            mission_path = PROJECT_ROOT / "missions" / DEFAULT_MISSIONS[task.kind]
        mission = load_mission(mission_path)
    except ConfigError as exc:
        raise LaunchError("\n".join(exc.problems)) from None
    except IntentError as exc:
        raise LaunchError(str(exc)) from None
    why_not = task_allowed(mission, task)
    if why_not:
        raise LaunchError(why_not)
    if task.place is None and mission.place is not None:
        from dataclasses import replace

        task = replace(task, place=mission.place)
    if task.place is not None and task.place not in world.places:
        raise LaunchError(f"unknown place {task.place!r}; the world has: {', '.join(world.places) or 'none'}")

    from dronevla_cli.record.recorder import McapRecorder
    from dronevla_cli.sim.gl import RenderBackendError

    out_dir = (
        Path(log_dir)
        if log_dir is not None
        else (
            PROJECT_ROOT / platform.log_dir
            if not Path(platform.log_dir).is_absolute()
            else Path(platform.log_dir)
        )
    )
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LaunchError(f"cannot create the log folder {out_dir}: {exc.strerror}") from None
    if platform.camera.type != "sim":
        raise LaunchError(
            f"camera {platform.camera.type!r} needs a real vehicle backend: the sim backend renders its own "
            "camera (to run perception on a recorded flight: dronevla replay LOG --reprocess --detector ...)"
        )
    real_detector, real_pose = _real_perception(platform)  # before the sim: a missing model fails fast
    try:
        sim_backend = build_sim_backend(platform, world, mission, seed)
    except RenderBackendError as exc:
        raise LaunchError(str(exc)) from None
    sim_backend.detector = real_detector or sim_backend.detector
    sim_backend.pose_estimator = real_pose or sim_backend.pose_estimator
    log_path = default_log_path(out_dir, mission, seed)
    metadata = _metadata(prompt, task, seed, backend, mission_path, platform, world, mission)
    metadata["faults"] = list(faults or [])
    if faults:
        from dronevla_cli.eval.faults import build_fault

        hooks = [*(hooks or []), *(build_fault(name, seed) for name in faults)]
    with sim_backend.sim, McapRecorder(log_path, metadata) as recorder:  # frees the GL context at the end
        if real_detector is not None:
            real_detector.on_result = lambda info: recorder.log("/perception/detector", info, info["frame_t"])
        panel = None
        if live and console is not None and console.is_terminal:
            from dronevla_cli.ui import LivePanel

            panel = LivePanel(console, prompt, seed)
        runner = MissionRunner(platform, world, mission, task, seed, sim_backend, recorder,
                               on_status=panel.update if panel else None, hooks=hooks)  # fmt: skip
        if panel:
            with panel:
                return runner.run()
        return runner.run()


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
