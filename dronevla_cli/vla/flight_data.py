"""Labelled grasp frames from simulated mission logs: the frames a policy meets in flight (a DAgger round).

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
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from dronevla_cli.vla.dataset import FPS, IMAGE_KEY, DatasetError, EpisodeWriter, encode_png
from dronevla_cli.vla.preprocess import to_model_image
from dronevla_cli.vla.prompts import named_object, unique_descriptions

KIND = "flight"
GAP_S = 0.5  # frames further apart than this are separate grasp attempts (a back-off and retry)


@dataclass
class FlightDataReport:
    """What `from_logs` made of the logs: the dataset's info.json and each log it could not use, why."""

    info: dict
    skipped: list[tuple[str, str]] = field(default_factory=list)


def _attempts(frames: list[tuple[float, dict]]) -> Iterable[list[tuple[float, dict]]]:
    run: list[tuple[float, dict]] = []
    for t, msg in frames:
        if run and t - run[-1][0] > GAP_S:
            yield run
            run = []
        run.append((t, msg))
    if run:
        yield run


def _log_frames(path: Path, descriptions: dict[str, list[str]], band_m: float):
    """(prompt, named object, mission seed, attempts as lists of frame dicts); DatasetError if unusable."""
    from dronevla_cli.record.replay import ReplayError, open_log

    try:
        log = open_log(path)
    except ReplayError as exc:
        raise DatasetError(str(exc)) from None
    prompt = log.metadata.get("target_query")
    if not prompt:
        raise DatasetError("the mission names no target")
    named = named_object(prompt, descriptions)
    if named is None:
        raise DatasetError(f"{prompt!r} names no single object of this world")
    truth = log.messages.get("/truth/grasp", [])
    if not truth:
        raise DatasetError("no /truth/grasp (not a simulated mission, or it never reached the grasp)")
    rgb = {round(t, 3): img for t, img in log.messages.get("/camera/rgb_grasp", [])}
    attempts = []
    for run in _attempts([(g["frame_t"], g) for _, g in truth]):
        frames = []
        for t, g in run:
            img = rgb.get(round(t, 3))
            margin = g.get("margin_m")
            # Only frames of the object the prompt names (a wrong lock-on says nothing of the label),
            # and not inside by less than the band: the rendered dataset's rule.
            if img is None or margin is None or g.get("label") != named or 0.0 <= margin < band_m:
                continue
            image = encode_png(to_model_image(img.decode()))
            label = int(margin >= band_m)
            frames.append({"timestamp": round(t - run[0][0], 4), "image": image, "action": label,
                           "margin_m": float(margin), "frame_t": t})  # fmt: skip
        if frames:
            attempts.append(frames)
    if not attempts:
        raise DatasetError("no lossless grasp frames of the named object (/camera/rgb_grasp)")
    return prompt, named, log.metadata.get("seed"), attempts


def from_logs(logs: list[Path], out: Path, world, platform, band_m: float = 0.01,
              progress: Callable[[int, int], None] | None = None) -> FlightDataReport:  # fmt: skip
    """Write the grasp frames of the `.mcap` logs (files, or folders of them) as a dataset in `out`.

    A log that cannot be used (unreadable, no ground truth, a prompt that names nothing) is skipped
    and reported; if none can be used, DatasetError and nothing is written."""
    files: list[Path] = []
    for p in map(Path, logs):
        if p.is_dir():
            files += sorted(p.glob("*.mcap"))
        elif p.exists():
            files.append(p)
        else:
            raise DatasetError(f"{p}: no such file or folder")
    if not files:
        raise DatasetError(f"no .mcap logs in {', '.join(map(str, logs))}")
    descriptions = unique_descriptions(world.objects)
    parsed, skipped = [], []
    for i, f in enumerate(files):
        try:
            parsed.append((f, *_log_frames(f, descriptions, band_m)))
        except DatasetError as exc:
            skipped.append((str(f), str(exc)))
        if progress:
            progress(i + 1, len(files))
    if not parsed:
        reasons = "; ".join(f"{Path(f).name}: {why}" for f, why in skipped[:3])
        raise DatasetError(f"none of the {len(files)} logs holds usable grasp frames ({reasons})")
    writer = EpisodeWriter(out)
    seeds = []
    for f, prompt, named, seed, attempts in parsed:
        seeds.append(seed)
        for k, frames in enumerate(attempts):
            writer.add(prompt, frames, kind=KIND, target=named, named=named, scene_seed=seed,
                       log=f.name, attempt=k, frame_t=[fr["frame_t"] for fr in frames])  # fmt: skip
    info = writer.finish({
        "seed": None, "source": "mission_logs", "logs": [f.name for f, *_ in parsed],
        "scene_seeds": sorted({s for s in seeds if s is not None}), "boundary_band_m": band_m,
        "descriptions": descriptions, "episode_kinds": {KIND: len(writer.episodes)},
        "capture_zone": platform.gripper.capture_zone.model_dump(mode="json"),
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
- `truth.along_m`, `truth.lateral_m`, `truth.vertical_m` are NaN: a flight has no straight approach line.
- Per episode (`meta/episodes.jsonl`): the log it came from, the attempt's number in that mission and
  the mission time of each frame (`frame_t`), for looking a frame up in `dronevla replay`.
- Images: `{IMAGE_KEY}`, 224 x 224 RGB PNG bytes, from the lossless 320 x 240 frames through
  `dronevla_cli.vla.preprocess.to_model_image`, exactly what TinyVLA saw. Frame rate: the mission's
  perception rate (nominally {FPS} Hz).

Layout: LeRobot style, as `dronevla vla dataset` writes it; `dronevla vla train --data A --data B`
trains on this and a rendered dataset together.
"""
