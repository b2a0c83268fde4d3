"""Set up and fly one mission from what the user typed: config, world, mission file, prompt, backend, log.

>>> # result = launch("bring me the red cup", seed=7)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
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


def _with_policy(platform, policy: str | None):
    """`platform` with its grasp policy set to `policy`, loaded once here so that a bad checkpoint is a
    LaunchError before anything flies."""
    from dronevla_cli.vla.factory import POLICIES, build_grasp_policy

    if policy is not None:
        if policy not in POLICIES:
            raise LaunchError(f"unknown grasp policy {policy!r}; choose one of: {', '.join(POLICIES)}")
        per = platform.perception
        platform = platform.model_copy(update={"perception": per.model_copy(
            update={"grasp_policy": per.grasp_policy.model_copy(update={"type": policy})})})  # fmt: skip
    if platform.perception.grasp_policy.type == "vla":
        try:
            build_grasp_policy(platform.perception.grasp_policy, platform.gripper, np.eye(4))
        except ImportError as exc:
            raise LaunchError(f"the TinyVLA grasp policy needs the vla extra (pip install 'dronevla[vla]'), "
                              f"or use --policy geometric: {exc}") from None
        except (ValueError, OSError) as exc:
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
    policy: str | None = None,
) -> RunResult:
    """Load everything, fly the mission and return its result; LaunchError before anything flies.

    `policy` ("vla" or "geometric") overrides the platform config's grasp policy."""
    if backend != "sim":
        raise LaunchError(
            f"backend {backend!r} is not available yet; the built-in MuJoCo simulation is 'sim'"
        )
    try:
        platform, platform_file = load_platform(config_path)
        world = load_world(platform, platform_file, world_path)
        task = parse_prompt(prompt, tuple(world.places))
        if mission_path is None:
            mission_path = PROJECT_ROOT / "missions" / DEFAULT_MISSIONS[task.kind]
        mission = load_mission(mission_path)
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
    try:
        sim_backend = build_sim_backend(platform, world, mission, seed)
    except RenderBackendError as exc:
        raise LaunchError(str(exc)) from None
    log_path = default_log_path(out_dir, mission, seed)
    metadata = _metadata(prompt, task, seed, backend, mission_path, platform, world, mission)
    metadata["faults"] = list(faults or [])
    if faults:
        from dronevla_cli.eval.faults import build_fault

        hooks = [*(hooks or []), *(build_fault(name, seed) for name in faults)]
    with sim_backend.sim, McapRecorder(log_path, metadata) as recorder:  # frees the GL context at the end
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
