"""The `dronevla` command line: thin; it parses, loads config and calls one function of a component.

dronevla run "bring me the red cup"
dronevla run "bring me the red cup" --seed 7 --json
dronevla missions validate missions/fetch_and_handover.yaml
dronevla missions show missions/fetch_and_handover.yaml --graph
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, NoReturn

import typer
from rich.console import Console
from rich.markup import escape

if TYPE_CHECKING:
    from rich.progress import TaskID

from dronevla_cli import __version__, intent_cli
from dronevla_cli.record import export_cli

app = typer.Typer(
    rich_markup_mode="rich",
    no_args_is_help=True,
    help="Language-commanded aerial manipulation: fetch an object named in plain language and hand it over.",
)
missions_app = typer.Typer(
    rich_markup_mode="rich", no_args_is_help=True, help="Check and inspect mission files."
)
app.add_typer(missions_app, name="missions")
_LOGS_HELP = "Find recorded mission logs; export them (ROS 2 bag, LeRobot dataset)."
logs_app = typer.Typer(rich_markup_mode="rich", no_args_is_help=True, help=_LOGS_HELP)
app.add_typer(logs_app, name="logs")
from dronevla_cli.mavlink_cli import sim_app, vehicle_app  # noqa: E402 - the MAVLink commands (issue 6)

app.add_typer(sim_app, name="sim")
app.add_typer(vehicle_app, name="vehicle")

from dronevla_cli.vla.commands import app as vla_app  # noqa: E402 - no torch on import

app.add_typer(vla_app, name="vla")

from dronevla_cli.mocap_cli import mocap_app  # noqa: E402 - indoor flight (issue 24)

app.add_typer(mocap_app, name="mocap")

err = Console(stderr=True, soft_wrap=True)

EXIT_OK, EXIT_NOT_DELIVERED, EXIT_USAGE, EXIT_FAILED = 0, 1, 2, 3
EXIT_INTERNAL = 4  # a bug in dronevla: the one line says what; --debug shows the traceback
_debug = {"on": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"dronevla {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
    debug: Annotated[
        bool, typer.Option("--debug", help="On an unexpected error, show the Python traceback.")
    ] = False,
) -> None:
    """dronevla: dry-run in MuJoCo, fly over MAVLink, explain afterwards.

    Exit codes: 0 done; 1 ended safely without delivering; 2 usage, config or input-file error;
    3 the mission or the vehicle failed; 4 an internal error (please report it with --debug's output).
    """
    _debug["on"] = debug


def _fail_usage(message: str) -> NoReturn:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(EXIT_USAGE)


# The options of `dronevla run` (kept out of its signature, so the command reads as what it does).
RunPrompt = Annotated[str, typer.Argument(help='What to do, e.g. "bring me the red cup".')]
RunSeed = Annotated[
    int, typer.Option(min=0, max=2**32 - 1, help="Fixes the object arrangement, the person and all noise")
]
RunMission = Annotated[
    Path | None,
    typer.Option(help="Mission file, or a shipped mission's name (survey); default: from the prompt."),
]
RunConfig = Annotated[
    Path | None, typer.Option(help="Platform config; default: the shipped one (copy it: dronevla init)")
]
RunWorld = Annotated[Path | None, typer.Option(help="World file; default: the config's world.")]
RunBackend = Annotated[
    str,
    typer.Option(
        help="Where to fly: 'sim' (the MuJoCo dry-run), 'sitl' (the same, over MAVLink), 'ardupilot' "
        "(the real ArduCopter SITL firmware flying the MuJoCo drone) or 'mavlink' (a real vehicle on "
        "--connect, in real time)."
    ),
]
RunConnect = Annotated[
    str | None, typer.Option(help="For --backend mavlink: the vehicle's link, e.g. udpin:0.0.0.0:14550.")
]
RunAutopilot = Annotated[
    str,
    typer.Option(help="For --backend sitl: px4 or ardupilot; for mavlink also auto (the heartbeat's)."),
]
RunMavlinkOut = Annotated[
    str | None, typer.Option(help="For --backend sitl: copy the MAVLink stream here (udpout:HOST:PORT).")
]
RunSigningKeyFile = Annotated[
    Path | None, typer.Option(help="MAVLink 2 signing key file (default: $DRONEVLA_MAVLINK_KEY).")
]
RunRequireSigning = Annotated[bool, typer.Option(help="Refuse to arm on an unsigned link.")]
RunLogDir = Annotated[
    Path | None,
    typer.Option(help="Folder for the mission log; default: $DRONEVLA_LOG_DIR, config's log_dir, ./logs"),
]
RunAsJson = Annotated[bool, typer.Option("--json", help="Print exactly one JSON object on stdout.")]
RunLive = Annotated[bool, typer.Option(help="Show the live panel (on a terminal).")]
RunFaults = Annotated[
    str,
    typer.Option(
        help="Faults to inject in the sim: none, all, or a list "
        "(detection_dropout,link_loss,...); see `dronevla eval --help`."
    ),
]
RunYes = Annotated[
    bool, typer.Option("--yes", help="Never ask which object was meant: take the best match.")
]
RunDetector = Annotated[
    str | None, typer.Option(help="Object detector: oracle (sim) or grounding-dino.")
]
RunDetectorModel = Annotated[
    str | None, typer.Option(help="Grounding DINO weights: a folder or a hub id.")
]
RunPose = Annotated[str | None, typer.Option(help="Human pose: sim or mediapipe.")]
RunPoseModel = Annotated[
    str | None, typer.Option(help="MediaPipe PoseLandmarker .task file; default: the bundled model.")
]
RunCamera = Annotated[
    str | None, typer.Option(help="Camera: sim, or realsense / log:PATH (real backends).")
]
RunPolicy = Annotated[
    str | None,
    typer.Option(
        help="Grasp policy: vla (TinyVLA, checked by geometry), vla-only (TinyVLA alone; geometry "
        "only logged) or geometric; default: the config's."
    ),
]
RunRealism = Annotated[
    str | None,
    typer.Option(
        help="Realism profile of the simulated world (the platform YAML's realism.profiles): ideal (the "
        "perfect world, for debugging), paper (sensors, estimation and disturbances from real references), "
        "harsh, or your own; default: the config's realism.profile."
    ),
]
RunFoxglove = Annotated[
    bool, typer.Option("--foxglove", help="Stream the log live to Foxglove (WebSocket, 127.0.0.1).")
]
RunFoxglovePort = Annotated[int, typer.Option(min=0, max=65535, help="Port for --foxglove.")]
RunArdupilotSitl = Annotated[
    str | None,
    typer.Option(help="For --backend ardupilot: the arducopter SITL binary (default: "
                 "$DRONEVLA_ARDUPILOT_SITL, else ../shared/sitl/arducopter)."),
]
RunPositionSource = Annotated[
    str,
    typer.Option(help="Where the autopilot's position comes from: gps (its own sensors) or, for "
                 "--backend ardupilot, mocap (GPS off, the EKF fed by the simulated Vicon)."),
]


@app.command()
def run(
    prompt: RunPrompt,
    seed: RunSeed = 0,
    mission: RunMission = None,
    config: RunConfig = None,
    world: RunWorld = None,
    backend: RunBackend = "sim",
    connect: RunConnect = None,
    autopilot: RunAutopilot = "auto",
    mavlink_out: RunMavlinkOut = None,
    signing_key_file: RunSigningKeyFile = None,
    require_signing: RunRequireSigning = False,
    log_dir: RunLogDir = None,
    as_json: RunAsJson = False,
    live: RunLive = True,
    faults: RunFaults = "none",
    yes: RunYes = False,
    detector: RunDetector = None,
    detector_model: RunDetectorModel = None,
    pose: RunPose = None,
    pose_model: RunPoseModel = None,
    camera: RunCamera = None,
    policy: RunPolicy = None,
    realism: RunRealism = None,
    foxglove: RunFoxglove = False,
    foxglove_port: RunFoxglovePort = 8765,
    ardupilot_sitl: RunArdupilotSitl = None,
    position_source: RunPositionSource = "gps",
) -> None:
    """Fly one mission: take off, survey, find the object, fetch it, hand it over, return and land.

    Exit codes: [bold]0[/] delivered and landed; [bold]1[/] ended safely without delivering (aborted,
    object not found); [bold]2[/] usage, config or mission-file errors; [bold]3[/] the mission failed
    (did not end safely on the ground, or broke a safety invariant: a collision, the clearance to the
    person, the geofence, the setpoint stream), or the vehicle did not answer or failed its pre-flight checks.
    """
    from dronevla_cli.eval.faults import FaultError, faults_for_trial, parse_faults
    from dronevla_cli.intent_cli import interactive, terminal_chooser
    from dronevla_cli.mavlink_cli import signing_key_or_exit
    from dronevla_cli.mission.launch import LaunchError, launch

    key = signing_key_or_exit(signing_key_file) if backend in ("sitl", "ardupilot", "mavlink") else None
    try:
        fault_names = faults_for_trial(parse_faults(faults), seed)
        choose = terminal_chooser(err) if interactive(err, yes, as_json) else None
        result = launch(prompt, seed=seed, mission_path=mission, config_path=config, world_path=world,
                        backend=backend, log_dir=log_dir, live=live and not as_json, console=err,
                        faults=fault_names, choose=choose, autopilot=autopilot, mavlink_out=mavlink_out,
                        signing_key=key, require_signing=require_signing, connect=connect,
                        sensors=_sensor_choices(detector, detector_model, pose, pose_model, camera),
                        policy=policy, realism=realism, foxglove_port=foxglove_port if foxglove else None,
                        ardupilot_sitl=ardupilot_sitl,
                        position_source=position_source)  # fmt: skip
    except FaultError as exc:
        _refused_json(as_json, str(exc), EXIT_USAGE)
        _fail_usage(str(exc))
        return
    except LaunchError as exc:
        _refused_json(as_json, str(exc), exc.exit_code)
        if exc.exit_code != EXIT_USAGE:  # the vehicle refused: nothing flew
            err.print(f"[bold red]refused:[/] {escape(str(exc))}", highlight=False)
            raise typer.Exit(exc.exit_code) from None
        _fail_usage(str(exc))
        return
    if as_json:
        sys.stdout.write(json.dumps(result.as_dict(), default=_json_default) + "\n")
    else:
        from dronevla_cli.ui import print_summary

        print_summary(Console(), result)
    raise typer.Exit(run_exit_code(result.as_dict()))


def run_exit_code(result: dict) -> int:
    """`run`'s exit code for its `--json` dict: a broken safety invariant is a failure, delivered or not, and
    so is delivering what was not asked for."""
    if result["invariant_violations"] or result["outcome"] in ("failed", "wrong_object"):
        return EXIT_FAILED
    return EXIT_OK if result["success"] else EXIT_NOT_DELIVERED


def _refused_json(as_json: bool, reason: str, exit_code: int) -> None:
    """--json promises exactly one object on stdout: a run refused before flying prints it too."""
    if as_json:
        out = {"outcome": "refused", "success": False, "reason": reason, "exit_code": exit_code}
        sys.stdout.write(json.dumps(out) + "\n")


def _sensor_choices(detector, detector_model, pose, pose_model, camera) -> dict:
    choices = {"detector": detector, "detector_model": detector_model, "pose": pose, "pose_model": pose_model,
               "camera": camera}  # fmt: skip
    return {k: v for k, v in choices.items() if v is not None}


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


@missions_app.command("validate")
def missions_validate(
    files: Annotated[list[Path], typer.Argument(help="Mission files (or shipped missions' names) to check.")],
    config: Annotated[
        Path | None, typer.Option(help="Platform config to check against; default: the shipped one.")
    ] = None,
    world: Annotated[Path | None, typer.Option(help="World to check against; default: the config's.")] = None,
) -> None:
    """Check mission files, alone and against a platform and world (geofence, altitudes): every problem
    with file:line and field; exit 2 if any is wrong."""
    from dronevla_cli.config import ConfigError, load_mission, load_platform, load_world
    from dronevla_cli.feasibility import check_mission
    from dronevla_cli.resources import resolve_mission

    try:
        platform, platform_file = load_platform(config)
        world_spec = load_world(platform, platform_file, world)
    except ConfigError as exc:
        _fail_usage("\n".join(exc.problems))
        return
    bad = 0
    for f in files:
        try:
            m = load_mission(f)
            check_mission(m, world_spec, platform, resolve_mission(f))
        except ConfigError as exc:
            bad += 1
            for problem in exc.problems:
                err.print(f"[red]✗[/] {escape(problem)}", highlight=False)
            continue
        typer.echo(f"✓ {f}: mission {m.name!r} ({m.task}, {len(m.phases)} phases) is valid")
    if bad:
        raise typer.Exit(EXIT_USAGE)


@missions_app.command("show")
def missions_show(
    file: Annotated[Path, typer.Argument(help="Mission file.")],
    graph: Annotated[
        bool, typer.Option("--graph", help="Print the state machine as a Mermaid diagram.")
    ] = False,
) -> None:
    """Show a mission: phases, limits, retries and timeouts, or its state diagram (--graph)."""
    from dronevla_cli.config import ConfigError, load_mission

    try:
        m = load_mission(file)
    except ConfigError as exc:
        for problem in exc.problems:
            err.print(f"[red]✗[/] {escape(problem)}", highlight=False)
        raise typer.Exit(EXIT_USAGE) from None
    if graph:
        from dronevla_cli.mission.states import mermaid_diagram

        typer.echo(mermaid_diagram(m))
        return
    from dronevla_cli.ui import print_mission

    print_mission(Console(), m)


@missions_app.command("schema")
def missions_schema() -> None:
    """Print the JSON schema of mission files (from the pydantic models), for editors."""
    from dronevla_cli.mission.json_schema import mission_schema_text

    sys.stdout.write(mission_schema_text())


@app.command()
def replay(
    log: Annotated[Path, typer.Argument(help="A mission log (.mcap) written by `dronevla run`.")],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object (the run's keys and more).")
    ] = False,
    plot: Annotated[Path | None, typer.Option(help="Write the top view and 3D view (PNG) here.")] = None,
    video: Annotated[
        Path | None, typer.Option(help="Write the onboard camera with overlays (MP4) here.")
    ] = None,
    reprocess: Annotated[
        bool, typer.Option("--reprocess", help="Re-run perception on the logged frames.")
    ] = False,
    detector: Annotated[
        str, typer.Option(help="Detector for --reprocess: oracle or grounding-dino.")
    ] = "oracle",
    model: Annotated[
        str | None, typer.Option(help="Grounding DINO weights for --reprocess (folder or hub id).")
    ] = None,
    policy: Annotated[
        str | None, typer.Option(help="Grasp policy for --reprocess: vla or geometric; default: the log's.")
    ] = None,
) -> None:
    """Explain a recorded mission from its log alone: timeline, faults and recoveries, metrics, figures.

    A log cut short (a killed run) is reported up to where it ends. Exit code 2 when the file is
    missing, not MCAP, not a dronevla log, or from a newer dronevla.
    """
    from dronevla_cli.record.replay import ReplayError, analyse, open_log
    from dronevla_cli.record.replay import as_json as analysis_json

    try:
        mission_log = open_log(log)
    except ReplayError as exc:
        _fail_usage(str(exc))
        return
    analysis = analyse(mission_log)
    out = analysis_json(analysis)
    for target in (plot, video):
        if target is not None:
            _output_folder(target)
    if plot is not None:
        from dronevla_cli.record.plot import plot_log

        out["plot"] = str(plot_log(mission_log, plot))
        err.print(f"wrote {out['plot']}", highlight=False)
    if video is not None:
        out["video"] = _replay_video(mission_log, video)
    if reprocess:
        out["reprocess"] = _replay_reprocess(mission_log, detector, model, policy)
    if as_json:
        sys.stdout.write(json.dumps(out, default=_json_default) + "\n")
        return
    from dronevla_cli.record.report import print_replay, print_reprocess

    console = Console()
    print_replay(console, analysis)
    for r in out.get("reprocess", []):
        print_reprocess(console, r)


def _replay_video(mission_log, video: Path) -> str:
    """`replay --video`: the onboard camera with overlays, or one usage error."""
    from dronevla_cli.record.video import VideoError, write_video

    try:
        with _Progress("video") as bar:
            path, n = write_video(mission_log, video, progress=bar)
    except VideoError as exc:
        _fail_usage(str(exc))
    err.print(f"wrote {path} ({n} camera frames)", highlight=False)
    return str(path)


def _replay_reprocess(mission_log, detector: str, model: str | None, policy: str | None) -> list[dict]:
    """`replay --reprocess`: the detector (and, where the log has grasp decisions, the grasp policy)
    re-run on the logged frames; one usage error when it cannot."""
    from dronevla_cli.record.metrics import GRASP_DECISION
    from dronevla_cli.record.reprocess import (
        ReprocessError,
        logged_policy,
        reprocess_detector,
        reprocess_policy,
    )

    try:
        with _Progress(f"detector {detector}") as bar:
            det_report = reprocess_detector(mission_log, detector, progress=bar, model=model)
        pol_report = None
        if mission_log.messages.get(GRASP_DECISION):
            name = policy or logged_policy(mission_log)
            with _Progress(f"grasp policy {name}") as bar:
                pol_report = reprocess_policy(mission_log, name, progress=bar)
    except ReprocessError as exc:
        _fail_usage(str(exc))
    return [r.as_dict() for r in (det_report, pol_report) if r is not None]


def _output_folder(target: Path) -> None:
    """Create the folder a figure or video goes into; a path that cannot be written is a usage error."""
    if target.is_dir():
        _fail_usage(f"{target}: is a folder; give a file name (e.g. {target / 'out.png'})")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _fail_usage(f"cannot create the folder {target.parent}: {exc.strerror}")


class _Progress:
    """A rich progress bar on stderr for long replay work; `bar(done, total)` updates it."""

    def __init__(self, what: str):
        from rich.progress import Progress

        self._progress = Progress(console=err, transient=True)
        self._what = what
        self._task: TaskID | None = None

    def __enter__(self):
        self._progress.__enter__()
        self._task = self._progress.add_task(self._what, total=None)
        return self

    def __call__(self, done: int, total: int) -> None:
        if self._task is not None:  # called inside `with`
            self._progress.update(self._task, completed=done, total=total)

    def __exit__(self, *exc) -> None:
        self._progress.__exit__(*exc)


# The options of `dronevla eval` (out of its signature, so the command reads as what it does).
EvalTrials = Annotated[int, typer.Option(min=1, help="How many missions (seeds seed..seed+trials-1).")]
EvalSeed = Annotated[
    int, typer.Option(min=0, max=2**32 - 1, help="The first trial's seed.")
]
EvalMission = Annotated[Path | None, typer.Option(help="Mission file; default: fetch and handover.")]
EvalFaults = Annotated[
    str,
    typer.Option(
        help="none, all (each fault at its usual rate), or a comma list: one of them per trial."
    ),
]
EvalPrompt = Annotated[str, typer.Option(help="What every trial is asked to do.")]
EvalWorkers = Annotated[int, typer.Option(min=1, help="Local worker processes.")]
EvalAsJson = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")]
EvalReport = Annotated[Path | None, typer.Option(help="Also write the tables as Markdown here.")]
EvalKeepLogs = Annotated[
    Path | None,
    typer.Option(
        help="Keep every trial's log in this folder (default: only failures, under logs/eval-failures)."
    ),
]
EvalRay = Annotated[
    str | None,
    typer.Option(
        help="Run the trials on a Ray cluster instead of local processes: auto, ray://HOST:10001, or "
        "local (start one here). Needs the [ray] extra, and dronevla installed on every node."
    ),
]
EvalPolicy = Annotated[
    str | None,
    typer.Option(help="Grasp policy for every trial: vla, vla-only (TinyVLA alone, geometry only "
                 "logged) or geometric; default: the config's."),
]
EvalOut = Annotated[
    Path | None, typer.Option(help="Also write one JSON line per trial here (e.g. trials.jsonl).")
]
EvalWorld = Annotated[
    Path | None, typer.Option(help="World file for every trial (e.g. config/worlds/unseen.yaml).")
]


def _checked_world(world: Path | None) -> str | None:
    """`eval --world`: loaded once here, so that a bad file is one usage error, not a crash per trial."""
    if world is None:
        return None
    from dronevla_cli.config import ConfigError, load_platform, load_world

    try:
        platform, path = load_platform(None)
        load_world(platform, path, world)
    except ConfigError as exc:
        _fail_usage(str(exc))
    return str(world)


def _check_realism(realism: str | None) -> None:
    """`eval --realism`: checked once here, so that an unknown profile is one usage error, not one per trial."""
    if realism is None:
        return
    from dronevla_cli.config import ConfigError, load_platform

    try:
        load_platform(None)[0].realism.get(realism)
    except (ConfigError, ValueError) as exc:
        _fail_usage(f"--realism: {exc}")


@app.command("eval")
def eval_(
    trials: EvalTrials = 100,
    seed: EvalSeed = 0,
    mission: EvalMission = None,
    faults: EvalFaults = "none",
    prompt: EvalPrompt = "bring me the red cup",
    workers: EvalWorkers = 1,
    as_json: EvalAsJson = False,
    report: EvalReport = None,
    keep_logs: EvalKeepLogs = None,
    ray: EvalRay = None,
    policy: EvalPolicy = None,
    out: EvalOut = None,
    world: EvalWorld = None,
    realism: RunRealism = None,
) -> None:
    """Randomised seeded missions with faults: success rate, safe aborts, deliveries of the wrong object
    (by the sim's truth), unsafe outcomes (must be 0), per-fault recovery, tracking error beside the
    paper's, clearance, mission time, and a command that reproduces every failed trial.

    Faults: detection_dropout, false_positive, depth_holes, link_loss, link_loss_long, gripper_slip,
    wind_gust, person_moves, battery_drain, frame_drops, mocap_dropout, person_walks_at_drone,
    person_crosses_path, person_walks_at_handover, second_person_enters. An outage (link_loss,
    link_loss_long, mocap_dropout) and a walk at the drone never run at once: whichever would begin
    second waits for the other to end (logged as `phase: deferred`), since no program off the vehicle
    can move it while its link is down.
    """
    from dronevla_cli.eval.batch import RayBackendError, markdown, run_trials, summarise, write_trials_jsonl
    from dronevla_cli.eval.faults import FaultError, parse_faults
    from dronevla_cli.vla.factory import POLICY_CHOICES

    if policy is not None and policy not in POLICY_CHOICES:
        _fail_usage(f"unknown grasp policy {policy!r}; choose one of: {', '.join(POLICY_CHOICES)}")
    try:
        selection = parse_faults(faults)
    except FaultError as exc:
        _fail_usage(str(exc))
        return
    if mission is not None:
        from dronevla_cli.resources import resolve_mission

        mission = resolve_mission(mission)
        if not mission.exists():
            _fail_usage(f"{mission}: file not found")
    if out is not None and not out.parent.is_dir():
        _fail_usage(f"--out {out}: folder {out.parent} not found")
    world_name = _checked_world(world)
    _check_realism(realism)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn, TimeRemainingColumn

    with Progress("[bold]trials", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=err, transient=as_json) as bar:  # fmt: skip
        task = bar.add_task("trials", total=trials)
        try:
            results = run_trials(trials, seed, selection, prompt, str(mission) if mission else None, workers,
                                 keep_logs, progress=lambda done, n: bar.update(task, completed=done),
                                 ray_address=ray, policy=policy, world=world_name,
                                 realism=realism)  # fmt: skip
        except RayBackendError as exc:
            bar.stop()
            _fail_usage(str(exc))
            return
    summary = summarise(results, prompt, str(mission) if mission else None, policy, world_name)
    if out is not None:
        write_trials_jsonl(results, out, prompt, str(mission) if mission else None, policy, world_name)
    text = markdown(summary)
    if report is not None:
        report.write_text(f"# dronevla eval: {trials} trials from seed {seed}, faults {faults}\n\n" + text)
    if as_json:
        sys.stdout.write(json.dumps(summary, default=_json_default) + "\n")
    else:
        from rich.markdown import Markdown

        Console().print(Markdown(text))
    if summary["unsafe"]:
        raise typer.Exit(EXIT_FAILED)


@app.command("init")
def init(
    folder: Annotated[Path, typer.Argument(help="Where to copy config/ and missions/.")] = Path("."),
) -> None:
    """Copy the shipped config/ (platform, worlds, affordances, training) and missions/ into FOLDER for
    editing; then pass them by path (--config FOLDER/config/default.yaml). Never overwrites a file."""
    from dronevla_cli.resources import InitError, copy_shipped

    try:
        written = copy_shipped(folder)
    except InitError as exc:
        _fail_usage(str(exc))
        return
    typer.echo(f"wrote {len(written)} files under {folder}: config/ and missions/")
    config = folder / "config" / "default.yaml"
    typer.echo(f'fly with them: dronevla run "bring me the red cup" --config {config}')


@logs_app.command("list")
def logs_list(
    folder: Annotated[
        Path | None, typer.Option("--dir", help="Folder of mission logs; default: $DRONEVLA_LOG_DIR, ./logs")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON list.")] = False,
) -> None:
    """One row per recorded mission: date, prompt, outcome, duration, size, path; broken files say why."""
    from dronevla_cli.record.catalog import list_logs
    from dronevla_cli.resources import default_log_dir

    folder = default_log_dir() if folder is None else folder
    if not folder.is_dir():
        _fail_usage(f"{folder}: no such folder")
    entries = list_logs(folder)
    if as_json:
        sys.stdout.write(json.dumps([e.as_dict() for e in entries]) + "\n")
        return
    from rich.table import Table

    t = Table(header_style="bold")
    for col in ("date", "prompt", "outcome", "duration", "size"):
        t.add_column(col)
    t.add_column("path", no_wrap=True)
    for e in entries:
        outcome = e.outcome if e.status == "ok" else f"[red]{e.status}[/]: {escape(e.reason)}"
        dur = "-" if e.duration_s is None else f"{e.duration_s:.1f} s"
        t.add_row(e.date, escape(e.prompt), outcome, dur, f"{e.size_bytes / 1e6:.1f} MB", str(e.path))
    # Piped output keeps whole rows (paths unbroken) rather than wrapping at 80 columns.
    Console(width=None if sys.stdout.isatty() else 400).print(t)
    if not entries:
        err.print(f"no mission logs in {folder}")


app.command("intent")(intent_cli.intent)
logs_app.command("export")(export_cli.export)


def _guarded(command):
    """`command` with every exception it lets escape turned into one line and an exit code: an OSError
    (a file or folder the user named) is a usage error (2); anything else is a bug (4). `--debug`
    re-raises, for the traceback."""
    import functools

    @functools.wraps(command)
    def run_guarded(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except (typer.Exit, typer.Abort, KeyboardInterrupt, SystemExit):
            raise
        except Exception as exc:
            import click

            if isinstance(exc, click.ClickException) or _debug["on"]:
                raise
            if isinstance(exc, OSError):
                where = f"{exc.filename}: " if exc.filename else ""
                _fail_usage(f"{where}{exc.strerror or exc}")
            err.print(f"[bold red]internal error:[/] {type(exc).__name__}: {escape(str(exc))[:300]} "
                      f"(run with --debug for the traceback)", highlight=False)  # fmt: skip
            raise typer.Exit(EXIT_INTERNAL) from None

    return run_guarded


def _guard_all(typer_app: typer.Typer) -> None:
    for info in typer_app.registered_commands:
        info.callback = _guarded(info.callback)
    for group in typer_app.registered_groups:
        if group.typer_instance is not None:
            _guard_all(group.typer_instance)


_guard_all(app)


def main() -> None:
    app()
