"""Labelled grasp frames from simulated mission logs: the frames a policy meets in flight.

    dronevla eval --trials 200 --seed 300 --keep-logs logs/flights
    dronevla vla dataset --from-logs logs/flights --out data/flight
    dronevla vla train --data data/grasp --data data/flight --out runs/tinyvla

Rendered approaches (`dataset.generate`) teleport a level gripper along a line. In flight the
drone creeps in under control, pitched a little and moving, and a model trained on rendered frames
alone says Close a few millimetres early there. A sim mission log holds what is needed to correct
that: every frame the grasp policy decided on, lossless (`/camera/rgb_grasp`), and the simulator's
capture-zone margin of the target at that instant (`/truth/grasp`). Each grasp attempt (frames no
more than `GAP_S` apart) becomes one episode of kind `flight`, labelled by the same rule as the
rendered dataset, in the same layout, so `dataset.load_many` trains on both together.

It is a DAgger-style round: the learner's own flights would do, but until a policy says Close the
creep does not depend on it, so logs flown with the (faster) geometric policy hold the same frames.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from dronevla_cli.record.reader import time_key
from dronevla_cli.vla.dataset import (
    FEATURES,
    FPS,
    IMAGE_KEY,
    LINE_KEYS,
    DatasetError,
    DatasetSpec,
    EpisodeWriter,
    encode_png,
    refuse_existing,
)
from dronevla_cli.vla.preprocess import to_model_image
from dronevla_cli.vla.prompts import named_object, unique_descriptions

KIND = "flight"
FLIGHT_FEATURES = {k: ft for k, ft in FEATURES.items() if k not in LINE_KEYS}  # a flight flies no line
GAP_S = 0.5  # frames further apart than this are separate grasp attempts (a back-off and retry)


@dataclass
class FlightDataReport:
    """What `from_logs` made of the logs: the dataset's info.json and each log it could not use, why."""

    info: dict
    skipped: list[tuple[str, str]] = field(default_factory=list)


def split_attempts(frames: list[tuple[float, dict]]) -> list[list[tuple[float, dict]]]:
    """Split decision-time-ordered frames into grasp attempts: a gap of more than GAP_S starts a new one."""
    runs: list[list[tuple[float, dict]]] = []
    for t, msg in frames:
        if not runs or t - runs[-1][-1][0] > GAP_S:
            runs.append([])
        runs[-1].append((t, msg))
    return runs


def label_frames(run: list[tuple[float, dict]], images: dict, named: str, band_m: float) -> list[dict]:
    """The labelled frames of one attempt: `images` maps `time_key(t)` to the logged lossless frame.

    Left out: frames without their image, frames where the mission had locked onto another object
    than the one named (their margin is that object's), and frames inside by less than the band."""
    frames = []
    for t, g in run:
        img, margin = images.get(time_key(t)), g.get("margin_m")
        if img is None or margin is None or g.get("label") != named or 0.0 <= margin < band_m:
            continue
        label = int(margin >= band_m)
        image = encode_png(to_model_image(img.decode()))
        frames.append({"timestamp": round(t - run[0][0], 4), "image": image, "action": label,
                       "margin_m": float(margin), "frame_t": t})  # fmt: skip
    return frames


def _log_episodes(path: Path, descriptions: dict[str, list[str]], capture_zone: dict, band_m: float):
    """(prompt, named object, mission seed, [(attempt number, frames)]); DatasetError if unusable."""
    from dronevla_cli.record.replay import ReplayError, open_log

    try:
        log = open_log(path)
    except ReplayError as exc:
        raise DatasetError(str(exc)) from None
    meta = log.metadata
    objects = {o.get("name") for o in meta.get("world", {}).get("objects", [])}
    if objects != set(descriptions):
        raise DatasetError("flown in another world than the config's (its objects differ)")
    if meta.get("platform", {}).get("gripper", {}).get("capture_zone") != capture_zone:
        raise DatasetError("flown with another capture zone than the config's gripper")
    prompt = meta.get("target_query")
    if not prompt:
        raise DatasetError("the mission names no target")
    named = named_object(prompt, descriptions)
    if named is None:
        raise DatasetError(f"{prompt!r} names no single object of this world")
    truth = log.messages.get("/truth/grasp", [])
    if not truth:
        cut = f" (the log is cut short: {log.error})" if log.truncated else ""
        raise DatasetError(f"no /truth/grasp: not a simulated mission, or it never reached the grasp{cut}")
    images = {time_key(t): img for t, img in log.messages.get("/camera/rgb_grasp", [])}
    attempts = [(k, label_frames(run, images, named, band_m))
                for k, run in enumerate(split_attempts([(g["frame_t"], g) for _, g in truth]))]  # fmt: skip
    attempts = [(k, frames) for k, frames in attempts if frames]
    if not attempts:
        raise DatasetError("no lossless grasp frames of the named object (/camera/rgb_grasp)")
    return prompt, named, meta.get("seed"), attempts


def log_files(logs: list[Path]) -> list[Path]:
    """The .mcap files named or inside the folders named, each once; DatasetError if there are none."""
    files: list[Path] = []
    for p in map(Path, logs):
        if p.is_dir():
            files += sorted(p.glob("*.mcap"))
        elif p.exists():
            files.append(p)
        else:
            raise DatasetError(f"{p}: no such file or folder")
    unique = list({f.resolve(): f for f in files}.values())  # a folder and a file in it: once
    if not unique:
        raise DatasetError(f"no .mcap logs in {', '.join(map(str, logs))}")
    return unique


def from_logs(logs: list[Path], out: Path, world, platform, band_m: float = DatasetSpec.boundary_band_m,
              progress: Callable[[int, int], None] | None = None) -> FlightDataReport:  # fmt: skip
    """Write the grasp frames of the `.mcap` logs (files, or folders of them) as a dataset in `out`.

    A log that cannot be used (unreadable, no ground truth, another world, a prompt that names
    nothing) is skipped and reported; if none can be used, DatasetError and nothing is written."""
    out = Path(out)
    refuse_existing(out)  # before reading any log, not after reading them all
    files = log_files(logs)
    descriptions = unique_descriptions(world.objects)
    capture_zone = platform.gripper.capture_zone.model_dump(mode="json")
    writer, used, seeds, skipped = None, [], set(), []
    for i, f in enumerate(files):
        try:
            prompt, named, seed, attempts = _log_episodes(f, descriptions, capture_zone, band_m)
        except (DatasetError, KeyError, TypeError, ValueError) as exc:  # one bad log must not stop the rest
            skipped.append((str(f), str(exc) if isinstance(exc, DatasetError) else f"unreadable: {exc!r}"))
        else:
            # created at the first usable log: none usable, nothing written
            writer = writer or EpisodeWriter(out, FLIGHT_FEATURES)
            for k, frames in attempts:
                writer.add(prompt, frames, kind=KIND, target=named, named=named, scene_seed=seed, log=f.name,
                           attempt=k, frame_t=[fr["frame_t"] for fr in frames])  # fmt: skip
            used.append(f.name)
            if seed is not None:
                seeds.add(seed)
        if progress:
            progress(i + 1, len(files))
    if writer is None:
        reasons = "; ".join(f"{Path(f).name}: {why}" for f, why in skipped[:3])
        raise DatasetError(f"none of the {len(files)} logs holds usable grasp frames ({reasons})")
    info = writer.finish({
        "seed": None, "source": "mission_logs", "logs": used, "scene_seeds": sorted(seeds),
        "boundary_band_m": band_m, "descriptions": descriptions,
        "episode_kinds": {KIND: len(writer.episodes)}, "capture_zone": capture_zone,
    }, flight_card)  # fmt: skip
    return FlightDataReport(info, skipped)


def flight_card(info: dict) -> str:
    """The README of a dataset made from mission logs."""
    d = info["dronevla"]
    return f"""# dronevla grasp dataset from simulated flights (TinyVLA)

The gripper-camera frames that the grasp policy decided on in {len(d["logs"])} simulated missions, each
labelled by the simulator's ground truth at that instant. Made by `dronevla vla dataset --from-logs`
from logs kept by `dronevla eval --keep-logs` (mission seeds in meta/info.json, `scene_seeds`).

- Episodes: {info["total_episodes"]} grasp attempts (kind `{KIND}`); frames: {info["total_frames"]}, of which
  Close: {d["close_frames"]}. Prompts: the missions' target phrases ({info["total_tasks"]} distinct).
- Label (`action`): 1 (Close) when the named object's centre is inside the capture zone
  {d["capture_zone"]} by at least {d["boundary_band_m"]} m (`truth.zone_margin_m`), 0 (Open) when it is
  outside; frames inside by less are left out, as in the rendered dataset. Frames where the mission
  had locked onto another object than the one named are left out too.
- No `truth.along_m`, `truth.lateral_m`, `truth.vertical_m`: a flight has no straight approach line.
- Per episode (`meta/episodes/chunk-000/file-000.parquet`): the log it came from, the attempt's number
  in that mission and the mission time of each frame (`frame_t`), for looking a frame up in `dronevla replay`.
- Images: `{IMAGE_KEY}`, 224 x 224 RGB PNG bytes, from the lossless 320 x 240 frames through
  `dronevla_cli.vla.preprocess.to_model_image`, exactly what TinyVLA saw. Frame rate: the mission's
  perception rate (nominally {FPS} Hz).

Layout: LeRobotDataset v3.0, as `dronevla vla dataset` writes it; `dronevla vla train --data A --data B`
trains on this and a rendered dataset together.
"""
