"""`dronevla vla ...`: make the grasp dataset, train TinyVLA, evaluate, benchmark and export it.

dronevla vla dataset --episodes 640 --seed 0 --out data/grasp
dronevla vla dataset --episodes 320 --seed 5000 --out data/frozen   # the frozen test split (vla/splits.py)
dronevla vla train --data data/grasp --out runs/tinyvla
dronevla vla dataset --from-logs logs/flights --out data/flight   # frames from kept sim missions
dronevla vla train --data data/grasp --data data/flight --out runs/tinyvla2 --config ...
dronevla vla eval --data data/grasp-heldout [--checkpoint runs/tinyvla/best.safetensors] [--json]
dronevla vla bench [--json]
dronevla vla export --onnx tinyvla.onnx
dronevla vla quantize --data data/grasp --out tinyvla-frame-int8.onnx   # int8, calibrated on training frames
dronevla vla reproduce --workdir rebuild [--dry-run]   # the chain that made the shipped checkpoint
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

app = typer.Typer(
    rich_markup_mode="rich",
    no_args_is_help=True,
    help="TinyVLA, the learned grasp policy: dataset, training, evaluation, benchmark, export.",
)
err = Console(stderr=True, soft_wrap=True)
EXIT_USAGE = 2

CheckpointOpt = Annotated[
    Path | None,
    typer.Option(help="A TinyVLA .safetensors checkpoint; default: the one shipped in the package."),
]


def _fail(message: str) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(EXIT_USAGE)


def _bar(what: str):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                    TimeRemainingColumn(), console=err)  # fmt: skip


DatasetBoundaryBand = Annotated[
    float | None,
    typer.Option(
        min=0.0, max=0.05,
        help="Leave out frames with the target inside the zone by less than this (m). Default: 0.01 "
        "for training data; 0 (every frame kept, the band measured) for a frozen test seed "
        "(5000-5099, `vla/splits.py`).",
    ),
]
DatasetRandomObjects = Annotated[
    float,
    typer.Option(
        min=0.0, max=1.0,
        help="Share of scenes whose objects are drawn at random (kinds, shapes, sizes, colours and "
        "names, none of config/worlds/unseen.yaml's; vla/random_objects.py); the rest keep the "
        "world's objects. Training data only: refused for a frozen test seed.",
    ),
]


@app.command()
def dataset(
    out: Annotated[Path, typer.Option(help="Folder to write (must not hold a dataset yet).")],
    episodes: Annotated[int, typer.Option(min=1, help="Approaches to render.")] = 640,
    seed: Annotated[
        int, typer.Option(min=0, max=2**32 - 1, help="Fixes scenes, targets, prompts and poses.")
    ] = 0,
    frames_per_episode: Annotated[int, typer.Option(min=2, help="Frames along each approach.")] = 16,
    edge_share: Annotated[
        float,
        typer.Option(
            min=0.0, max=1.0,
            help="Share of each approach's frames drawn within 3 cm of the capture zone's far face, "
            "where Close turns to Open: extra data for the hardest frames (0: the standard mix).",
        ),
    ] = 0.0,
    kinds: Annotated[
        str | None,
        typer.Option(
            help="How often each episode kind is drawn, as kind=weight pairs (normalised; kinds left "
            "out are not drawn), e.g. approach=0.35,offset=0.45,other=0.1,occluded=0.1 for more "
            "near misses. Default: the standard mix (a dataset's card lists it). Unused with --from-logs.",
        ),
    ] = None,
    boundary_band: DatasetBoundaryBand = None,
    random_objects: DatasetRandomObjects = 0.0,
    config: Annotated[
        Path | None, typer.Option(help="Platform config; default: config/default.yaml.")
    ] = None,
    world: Annotated[
        Path | None,
        typer.Option(help="World file instead of the config's, e.g. config/worlds/unseen.yaml (held out)."),
    ] = None,
    from_logs: Annotated[
        list[Path] | None,
        typer.Option(
            help="Instead of rendering: label the grasp frames of simulated mission logs (.mcap "
            "files or folders, e.g. from `dronevla eval --keep-logs`), the frames a policy "
            "meets in flight. Repeat for more. --episodes and --seed are then unused."
        ),
    ] = None,
) -> None:
    """Render labelled gripper-camera frames from the MuJoCo sim (LeRobotDataset v3.0, with a card).

    With --from-logs, the frames come from simulated missions instead: each grasp attempt of each log
    becomes an episode, labelled by the simulator's truth at that instant (a DAgger-style round)."""
    from dronevla_cli.config import ConfigError, load_platform, load_world
    from dronevla_cli.vla.dataset import KIND_WEIGHTS, DatasetError, DatasetSpec, parse_kind_weights

    try:
        weights = parse_kind_weights(kinds) if kinds is not None else KIND_WEIGHTS
    except DatasetError as exc:
        _fail(str(exc))
    try:
        platform, path = load_platform(config)
        world_spec = load_world(platform, path, world)
    except ConfigError as exc:
        _fail(str(exc))
    if from_logs:
        _dataset_from_logs(from_logs, out, world_spec, platform)
        return
    from dronevla_cli.vla.splits import is_frozen_dataset_seed

    if boundary_band is None:
        boundary_band = 0.0 if is_frozen_dataset_seed(seed) else DatasetSpec.boundary_band_m
    spec = DatasetSpec(episodes=episodes, seed=seed, frames_per_episode=frames_per_episode,
                       edge_share=edge_share, kind_weights=weights, boundary_band_m=boundary_band,
                       random_objects=random_objects)
    _render_dataset(spec, out, platform, world_spec)


def _render_dataset(spec, out: Path, platform, world) -> None:
    """`vla dataset` without --from-logs: render the episodes with a progress bar, then say what it wrote."""
    from dronevla_cli.vla.dataset import DatasetError, generate

    try:
        with _bar("episodes") as bar:
            task = bar.add_task("", total=spec.episodes)
            info = generate(spec, out, platform, world, progress=lambda i, n: bar.update(task, completed=i))
    except DatasetError as exc:
        _fail(str(exc))
    d = info["dronevla"]
    typer.echo(
        f"wrote {out}: {info['total_episodes']} episodes, {info['total_frames']} frames "
        f"({d['close_frames']} close), {info['total_tasks']} prompts, {len(d['scene_seeds'])} scenes"
    )


def _dataset_from_logs(logs: list[Path], out: Path, world, platform) -> None:
    from dronevla_cli.vla.dataset import DatasetError
    from dronevla_cli.vla.flight_data import from_logs

    try:
        with _bar("logs") as bar:
            task = bar.add_task("", total=None)
            report = from_logs(logs, out, world, platform,
                               progress=lambda i, n: bar.update(task, completed=i, total=n))  # fmt: skip
    except DatasetError as exc:
        _fail(str(exc))
    for log, why in report.skipped:
        err.print(f"[yellow]skipped[/] {escape(log)}: {escape(why)}", highlight=False)
    info = report.info
    typer.echo(
        f"wrote {out}: {info['total_episodes']} grasp attempts from {len(info['dronevla']['logs'])} logs, "
        f"{info['total_frames']} frames ({info['dronevla']['close_frames']} close); "
        f"{len(report.skipped)} logs skipped"
    )


def _emit(report: dict, as_json: bool, print_tables) -> None:
    """One JSON object on stdout, or the report's tables (`print_tables(console, report)`)."""
    if as_json:
        sys.stdout.write(json.dumps(report) + "\n")
        return
    print_tables(Console(), report)


def _refuse_frozen(paths: list[Path], use: str) -> None:
    """Exit 2 before anything is loaded if a dataset draws on the frozen test split (`vla/splits.py`)."""
    from dronevla_cli.vla.dataset import DatasetError, _info
    from dronevla_cli.vla.splits import FrozenSplitError, refuse_frozen

    for path in paths:
        try:
            refuse_frozen(_info(path), use)
        except FrozenSplitError as exc:
            _fail(f"{path}: {exc}")
        except DatasetError:
            pass  # loading says what is wrong with it


def _load_data(paths: list[Path]) -> dict:
    from dronevla_cli.vla.dataset import DatasetError, load_many

    try:
        data = load_many(paths)
    except DatasetError as exc:
        _fail(str(exc))
    data["path"] = str(paths[0]) if len(paths) == 1 else [str(p) for p in paths]
    return data


@app.command()
def train(
    data: Annotated[
        list[Path],
        typer.Option(
            help="A dataset folder from `dronevla vla dataset`; repeat to train on several together "
            "(rendered approaches and flight frames)."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Folder for checkpoints and the training record.")] = Path(
        "runs/tinyvla"
    ),
    config: Annotated[
        Path | None, typer.Option(help="Training config; default: config/vla/train.yaml.")
    ] = None,
) -> None:
    """Train TinyVLA: progress bar, a checkpoint per epoch, validation on held-back episodes."""
    from dronevla_cli.config import ConfigError
    from dronevla_cli.vla.train import load_train_config
    from dronevla_cli.vla.train import train as run_training

    try:
        cfg = load_train_config(config)
    except ConfigError as exc:
        _fail(str(exc))
    _refuse_frozen(data, "training")
    frames = _load_data(data)
    err.print(
        f"{len(frames['labels'])} frames from {', '.join(map(str, data))}; "
        f"training {cfg.epochs} epochs at batch {cfg.batch_size}"
    )
    with _bar("steps") as bar:
        task = bar.add_task("", total=None)

        def on_step(step: int, total: int, loss: float) -> None:
            bar.update(task, completed=step, total=total, description=f"loss {loss:.4f}")

        record = run_training(frames, cfg, out, on_step=on_step, log=bar.console.print)
    out.mkdir(parents=True, exist_ok=True)
    (out / "train_record.json").write_text(json.dumps(record, indent=1))
    last = record["epochs"][-1]
    typer.echo(
        f"trained in {record['wall_s']:.0f} s; best epoch {record['best_epoch']}, val accuracy "
        f"{last['val_accuracy']}; shippable fp16 checkpoint: {out / 'tinyvla.safetensors'}"
    )
    if cfg.teacher is not None:  # a student: its flight runtime needs its frame graph beside it
        from dronevla_cli.vla.student import build_student_frame

        typer.echo(f"the student's frame graph (runtime openvino-student): "
                   f"{build_student_frame(out / 'tinyvla.safetensors')}")  # fmt: skip


def _load_model(checkpoint: Path | None):
    from dronevla_cli.vla.checkpoint import CheckpointError, load_checkpoint

    try:
        return load_checkpoint(checkpoint)
    except CheckpointError as exc:
        _fail(str(exc))


@app.command("eval")
def eval_(
    data: Annotated[
        list[Path],
        typer.Option(help="A held-out dataset folder (seeds never used in training); repeat for several."),
    ],
    checkpoint: CheckpointOpt = None,
    threshold: Annotated[
        float | None,
        typer.Option(min=0.0, max=1.0, help="Close at P(close) >= this; default: the checkpoint's."),
    ] = None,
    runtime: Annotated[
        str,
        typer.Option(help="torch (float32, batched), or another runtime (onnx-int8, openvino-bf16, "
                     "openvino-student, ...): each frame through the grasp policy with it, as in flight."),
    ] = "torch",
    student: Annotated[
        Path | None,
        typer.Option(help="With --runtime openvino-student: this distilled student (its frame graph "
                     "beside it) instead of the shipped one."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Frame accuracy, precision and recall of Close, and the confusion matrix on a dataset."""
    from dronevla_cli.vla.compiled import CompileError
    from dronevla_cli.vla.evaluate import evaluate
    from dronevla_cli.vla.int8 import Int8ModelError
    from dronevla_cli.vla.policy import RUNTIMES
    from dronevla_cli.vla.report import print_eval

    if runtime not in RUNTIMES:
        _fail(f"unknown runtime {runtime!r}; use one of {', '.join(RUNTIMES)}")
    model, meta = _load_model(checkpoint)
    frames = _load_data(data)
    try:
        report = evaluate(model, meta, frames, threshold=threshold, runtime=runtime, student=student)
    except (CompileError, Int8ModelError) as exc:
        _fail(str(exc))
    _emit(report, as_json, print_eval)


@app.command()
def bench(
    checkpoint: CheckpointOpt = None,
    iters: Annotated[int, typer.Option(min=10, help="Timed batch-1 calls per runtime.")] = 200,
    threads: Annotated[int, typer.Option(min=1, help="CPU threads for torch and onnxruntime.")] = 2,
    batch_sizes: Annotated[str, typer.Option(help="Batch sizes for throughput, comma-separated.")] = "1,8,32",
    onnx: Annotated[
        Path | None,
        typer.Option("--onnx", help="An ONNX export of the checkpoint to time; default: export now."),
    ] = None,
    bf16: Annotated[
        bool,
        typer.Option(help="Also time the torch-bf16 runtime (bfloat16, compiled by TorchInductor: ~20 s)."),
    ] = True,
    data: Annotated[
        list[Path] | None,
        typer.Option(help="A held-out dataset: each runtime's accuracy on it beside its latency."),
    ] = None,
    policy_threads: Annotated[
        int, typer.Option(min=1, help="Threads of the flight policy's runtimes (its default: 1).")
    ] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Batch-1 latency (p50 / p99) for torch, torch-bf16 and onnxruntime, throughput by batch size,
    parameter counts; then one grasp frame through the flight policy for every runtime, the default
    (`auto`) named, with accuracy on `--data`."""
    from dronevla_cli.vla.bench import run_bench
    from dronevla_cli.vla.report import print_bench

    try:
        sizes = tuple(sorted({int(b) for b in batch_sizes.split(",") if b.strip()} | {1}))
    except ValueError:
        _fail(f"--batch-sizes must be whole numbers separated by commas, got {batch_sizes!r}")
    if min(sizes) < 1:
        _fail("--batch-sizes must be positive")
    model, meta = _load_model(checkpoint)
    if onnx is not None and not onnx.is_file():
        _fail(f"{onnx}: no such ONNX file; write one with `dronevla vla export --onnx {onnx}`")
    from dronevla_cli.vla.compiled import CompileError

    # A note, not a live bar: a redrawing thread would compete with torch's two for these cores.
    err.print(f"timing torch and onnxruntime{', then compiling torch-bf16 (about 20 s)' if bf16 else ''} ...",
              highlight=False)  # fmt: skip
    from dronevla_cli.vla.bench import runtime_frames

    held_out = _load_data(data) if data else None
    try:
        report = run_bench(model, iters=iters, threads=threads, batches=sizes, onnx_path=onnx, bf16=bf16)
        report.update(runtime_frames(iters, policy_threads, bf16, held_out, checkpoint, onnx))
    except CompileError as exc:
        _fail(f"{exc} (or pass --no-bf16)")
    if held_out is not None:
        report["data"] = held_out["path"]
    _emit(report, as_json, print_bench)


@app.command()
def export(
    onnx: Annotated[Path, typer.Option("--onnx", help="Where to write the ONNX model.")],
    checkpoint: CheckpointOpt = None,
) -> None:
    """Export TinyVLA to ONNX and check onnxruntime against torch on random inputs."""
    from dronevla_cli.vla.onnx_export import ONNX_ATOL, export_onnx, parity

    model, _ = _load_model(checkpoint)
    path = export_onnx(model, onnx)
    diff = parity(model, path)
    if diff > ONNX_ATOL:
        _fail(f"{path}: onnxruntime differs from torch by {diff:.2e} (> {ONNX_ATOL:g})")
    typer.echo(
        f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB); max |logit difference| vs torch {diff:.2e} "
        f"(tolerance {ONNX_ATOL:g})"
    )


def _dataset_seed(path: Path) -> int | None:
    try:
        return json.loads((path / "meta" / "info.json").read_text()).get("dronevla", {}).get("seed")
    except (OSError, ValueError):
        return None


@app.command()
def quantize(
    data: Annotated[
        list[Path],
        typer.Option(help="Calibration frames: a dataset of TRAINING scenes (e.g. `vla dataset --seed 0`)."),
    ],
    out: Annotated[Path, typer.Option(help="Where to write the int8 frame model (.onnx).")],
    checkpoint: CheckpointOpt = None,
    frames: Annotated[int, typer.Option(min=16, help="Calibration frames drawn from the data.")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the draw.")] = 0,
) -> None:
    """Quantise TinyVLA's grasp frame (vision encoder + head) to int8 (onnxruntime, static, QDQ).

    Refuses data of a held-out seed or of the frozen test split: calibrating on them would leak the
    evaluation scenes."""
    import numpy as np

    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT
    from dronevla_cli.vla.int8 import HELD_OUT_SEEDS, build_int8_frame, checkpoint_digest

    for path in data:
        if _dataset_seed(path) in HELD_OUT_SEEDS:
            _fail(f"{path}: seed {_dataset_seed(path)} is a held-out seed ({HELD_OUT_SEEDS}); "
                  "calibrate on training scenes")  # fmt: skip
    _refuse_frozen(data, "calibration")
    model, meta = _load_model(checkpoint)
    frames_data = _load_data(data)
    n = len(frames_data["images"])
    pick = np.sort(np.random.default_rng(seed).choice(n, min(frames, n), replace=False))
    err.print(f"calibrating on {len(pick)} of {n} frames ...", highlight=False)
    path = build_int8_frame(model, out, frames_data["images"][pick],
                            [frames_data["prompts"][i] for i in pick],
                            digest=checkpoint_digest(checkpoint or SHIPPED_CHECKPOINT))  # fmt: skip
    typer.echo(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB) from {len(pick)} calibration frames")


@app.command()
def reproduce(
    workdir: Annotated[Path, typer.Option(help="Folder for the chain's data/, runs/ and logs/.")],
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Print the steps; run nothing.")] = False,
    from_step: Annotated[int, typer.Option(min=1, help="Start at this step (resume after a cut).")] = 1,
    step_timeout_s: Annotated[
        float, typer.Option(min=1.0, help="Give up on a step that runs longer than this (s).")
    ] = 6 * 3600.0,
) -> None:
    """Rebuild the shipped checkpoint: every dataset, flight and training stage with the seeds and counts
    of its header, then both checkpoints on the frozen test split (hours on a 2-core CPU; see README)."""
    import subprocess

    from dronevla_cli.vla.reproduce import COMPARE, STEPS, command_line

    steps = [s.args for s in STEPS] + list(COMPARE)
    if from_step > len(steps):
        _fail(f"--from-step {from_step}: the chain has {len(steps)} steps")
    for k, args in enumerate(steps, start=1):
        mark = "  " if k >= from_step else "- "  # already done
        typer.echo(f"{mark}{k:2d}. {command_line(args)}")
    if dry_run:
        return
    workdir.mkdir(parents=True, exist_ok=True)
    for k, args in enumerate(steps[from_step - 1 :], start=from_step):
        err.print(f"step {k} of {len(steps)}: {escape(command_line(args))}", highlight=False)
        try:
            done = subprocess.run([sys.executable, "-m", "dronevla_cli", *args], cwd=workdir,
                                  timeout=step_timeout_s, check=False)  # fmt: skip
        except subprocess.TimeoutExpired:
            _fail(f"step {k} ran past {step_timeout_s:.0f} s; resume with --from-step {k}")
        if done.returncode != 0:
            err.print(f"[bold red]step {k} failed[/] (exit {done.returncode}); resume with --from-step {k}")
            raise typer.Exit(done.returncode)
