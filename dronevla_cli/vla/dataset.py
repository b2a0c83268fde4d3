"""Labelled gripper-camera frames from the MuJoCo sim, saved as a LeRobotDataset v3.0.

    dronevla vla dataset --episodes 600 --seed 0 --out data/grasp
    dronevla vla dataset --episodes 1280 --seed 3 --edge-share 0.5 --out data/grasp_edge  # more at the edge

Each episode is one straight approach of the gripper to one object across its table edge, as the
mission's final creep flies it (grasp point at the object's height, facing the table), with the
drone placed at a sorted set of distances along the line. The camera renders exactly as in a
mission (`Simulation.render`), and `preprocess.to_model_image` makes the 224 x 224 input.
Label: 1 (Close) when the named object is inside the gripper's capture zone, by the simulator's
ground truth (`Simulation.capture_margin_m`), by at least `boundary_band_m` (1 cm); 0 (Open) when it
is outside. Frames with it inside by less than the band are not kept: 1 cm is about 3 px at the
grasp distance, a difference the label would hinge on but the image barely shows; in flight the
model may decide either way there, and both are safe (the object is already inside).

Episode kinds (hard negatives are all but the first):
- `approach`: the prompt names the target; the line passes through it (small offsets).
- `offset`:   the prompt names the target; the line misses it sideways or in height (just outside).
- `other`:    the prompt names another object; the target, not the named object, fills the gripper.
- `occluded`: another object stands in front of the target on the line and the approach stops there.

Layout: native LeRobotDataset v3.0 (`lerobot_v3`), images as Hugging Face Image structs holding the
PNG bytes, several episodes per data file:
    meta/info.json  meta/stats.json  meta/tasks.parquet  meta/episodes/chunk-000/file-000.parquet
    data/chunk-000/file-000.parquet  README.md
Images rather than video: each frame is a separate teleported pose, not a continuous clip, and a Close
label can hinge on 3 px, so the model trains on exactly the lossless frame it sees in flight (an AV1
or H.264 file would change those pixels). `load` also reads the v2.1 layout earlier versions wrote.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronevla_cli.vla import lerobot_v3
from dronevla_cli.vla.lerobot_v3 import CODEBASE_VERSION, FormatError
from dronevla_cli.vla.preprocess import to_model_image
from dronevla_cli.vla.prompts import named_object, phrase, unique_descriptions
from dronevla_cli.vla.splits import describe_split, is_frozen_dataset_seed

ROBOT_TYPE = "dronevla_quadrotor_gripper"
FPS = 15  # the perception rate frames would arrive at
IMAGE_KEY = "observation.images.gripper"
EPISODE_KINDS = ("approach", "offset", "other", "occluded")
KIND_WEIGHTS = (0.55, 0.15, 0.2, 0.1)
EDGE_WINDOW_M = 0.03  # edge frames: the target within this of the zone's far face, either side


class DatasetError(ValueError):
    """A dataset folder is missing, malformed, or cannot be written."""


@dataclass(frozen=True)
class DatasetSpec:
    """How many episodes, from which seed, how many frames each, how many episodes per sampled scene."""

    episodes: int
    seed: int
    frames_per_episode: int = 16
    episodes_per_scene: int = 4
    boundary_band_m: float = 0.01  # frames with the target inside the zone by less than this are left out
    edge_share: float = 0.0  # share of each episode's frames drawn within 3 cm of the zone's far face
    kind_weights: tuple[float, ...] = KIND_WEIGHTS  # how often each of EPISODE_KINDS is drawn
    # Share of scenes whose objects are drawn at random (`random_objects.py`: kinds, shapes, sizes,
    # colours and names none of the held-out world's); the rest keep the world's own objects.
    random_objects: float = 0.0


def parse_kind_weights(text: str) -> tuple[float, ...]:
    """Parse `--kinds` ("offset=0.45,approach=0.35,..."): weights in EPISODE_KINDS order, summing to 1.

    Kinds left out get 0; one DatasetError names what is wrong."""
    weights = dict.fromkeys(EPISODE_KINDS, 0.0)
    given: set[str] = set()
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, sep, value = part.partition("=")
        name = name.strip()
        if name not in weights or not sep:
            kinds = ", ".join(EPISODE_KINDS)
            raise DatasetError(f"episode kinds are written kind=weight, with kinds {kinds}; got {part!r}")
        if name in given:
            raise DatasetError(f"the kind {name} is given twice")
        given.add(name)
        try:
            w = float(value)
        except ValueError:
            raise DatasetError(f"the weight of {name} is not a number: {value.strip()!r}") from None
        if not (w >= 0.0 and math.isfinite(w)):
            raise DatasetError(f"the weight of {name} must be a finite number >= 0, not {value.strip()}")
        weights[name] = w
    if not given:
        raise DatasetError("no kind=weight pairs given, e.g. approach=0.4,offset=0.4,other=0.1,occluded=0.1")
    total = sum(weights.values())
    if not (total > 0.0 and math.isfinite(total)):
        raise DatasetError("the weights must add up to a finite number above 0")
    return tuple(w / total for w in weights.values())


def scene_seeds(seed: int, n: int) -> list[int]:
    """Layout seeds for dataset `seed`: drawn far from the small seeds missions use (0, 1, 2, ...)."""
    return [int(s) + 1_000_000 for s in np.random.SeedSequence([seed, 0x564C41]).generate_state(n)]


def encode_png(img: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB -> PNG bytes."""
    import cv2

    ok, buf = cv2.imencode(".png", img[:, :, ::-1])
    if not ok:
        raise DatasetError("PNG encoding failed")
    return buf.tobytes()


def decode_png(data: bytes) -> np.ndarray:
    """PNG bytes -> (H, W, 3) uint8 RGB."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetError("a frame is not a readable PNG")
    return np.ascontiguousarray(img[:, :, ::-1])


class _Scene:
    """One sampled layout in the simulator, and how to put the gripper anywhere on an approach line."""

    def __init__(self, platform, world, seed: int):
        from dronevla_cli.control.grasp_geometry import TableGeometry
        from dronevla_cli.sim.simulation import Simulation

        self.sim = Simulation(platform, world, seed)
        self.table = TableGeometry.from_world(world)
        self.g = np.asarray(platform.gripper.offset_m, dtype=float)
        self.graspable = [o.name for o in world.objects if o.graspable]
        self.zone_far_m = float(platform.gripper.capture_zone.forward_m[1])

    def approach_normal(self, p_obj: np.ndarray) -> np.ndarray:
        return self.table.nearest_edges(p_obj[:2])[0][1]

    def place_gripper(self, p_grasp: np.ndarray, yaw: float) -> None:
        """Teleport the drone so its grasp point is at `p_grasp`, heading `yaw`, gripper open."""
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # noqa: N806
        self.sim.teleport_drone(p_grasp - R @ self.g, yaw, armed=False)

    def close(self) -> None:
        self.sim.close()


def pose_split(n: int, edge_share: float) -> tuple[int, int, int]:
    """How an episode's `n` frames are drawn: (over the whole approach, near the zone, at its far face)."""
    n_edge = int(round(edge_share * n))
    n_whole = min(n // 2, n - n_edge)
    return n_whole, n - n_whole - n_edge, n_edge


def _alongs(rng: np.random.Generator, n: int, lo: float = -0.06, hi: float = 0.30,
            edge: tuple[float, float] | None = None) -> np.ndarray:  # fmt: skip
    """Distances of the target ahead of the grasp point (m): half over the approach, half near the zone;
    with `edge` = (share, far face of the zone), that share instead within 3 cm of the far face."""
    k, n_near, n_edge = pose_split(n, 0.0 if edge is None else edge[0])
    near = rng.uniform(max(lo, -0.05), min(hi, 0.10), n_near)
    parts = [rng.uniform(lo, hi, k), near]
    if n_edge:
        a = max(lo, edge[1] - EDGE_WINDOW_M)
        parts.append(rng.uniform(a, a + 2 * EDGE_WINDOW_M, n_edge))
    return np.sort(np.concatenate(parts))[::-1]


def _episode(scene: _Scene, rng: np.random.Generator, kind: str, descriptions: dict[str, list[str]],
             n_frames: int, band_m: float,
             edge_share: float = 0.0) -> tuple[str, str, list[dict]]:  # fmt: skip
    """Render one approach; returns (target name, named object, prompt, frames as dicts)."""
    sim = scene.sim
    target = scene.graspable[int(rng.integers(len(scene.graspable)))]
    p_obj = sim.object_position(target)
    n = scene.approach_normal(p_obj)
    fwd = -np.array([n[0], n[1], 0.0])
    side = np.array([-fwd[1], fwd[0], 0.0])
    yaw0 = math.atan2(fwd[1], fwd[0])
    named = target
    lat, vert = rng.normal(0.0, 0.008), rng.normal(0.0, 0.008)
    lo = -0.06
    moved: tuple[str, np.ndarray] | None = None
    if kind == "offset":
        if rng.random() < 0.5:
            lat = float(rng.choice([-1, 1]) * rng.uniform(0.035, 0.08))
        else:
            vert = float(rng.choice([-1, 1]) * rng.uniform(0.045, 0.09))
    elif kind == "other":
        others = [o for o in descriptions if o != target and descriptions[o]]
        named = others[int(rng.integers(len(others)))]
    elif kind == "occluded":
        occ = [o for o in scene.graspable if o != target]
        occluder = occ[int(rng.integers(len(occ)))]
        gap = float(rng.uniform(0.07, 0.12))
        p_occ = sim.object_position(occluder)
        moved = (occluder, p_occ.copy())
        p_new = p_obj - fwd * gap + side * rng.normal(0.0, 0.008)
        sim.place_object(occluder, np.array([p_new[0], p_new[1], p_occ[2]]))
        lo = gap - 0.02
    prompt = phrase(rng, descriptions[named][int(rng.integers(len(descriptions[named])))])
    frames = []
    try:
        poses = []
        while len(poses) < n_frames:
            edge = (edge_share, scene.zone_far_m) if edge_share > 0 else None
            for along in _alongs(rng, n_frames, lo=lo, edge=edge):
                yaw = yaw0 + math.radians(rng.normal(0.0, 2.0))
                drift = rng.normal(0.0, 0.002, 2)
                off = (float(along), float(lat + drift[0]), float(vert + drift[1]))
                p_grasp = p_obj - fwd * off[0] + side * off[1] + np.array([0.0, 0.0, off[2]])
                scene.place_gripper(p_grasp, yaw)
                # Inside by less than the band: a label the camera cannot resolve (see the card).
                if not 0.0 <= sim.capture_margin_m(named) < band_m and len(poses) < n_frames:
                    poses.append((off, p_grasp, yaw))
        poses.sort(key=lambda q: -q[0][0])
        for i, (off, p_grasp, yaw) in enumerate(poses):
            scene.place_gripper(p_grasp, yaw)
            frame = sim.render(segmentation=False)
            frames.append({
                "timestamp": i / FPS, "image": encode_png(to_model_image(frame.rgb)),
                "action": int(sim.capture_margin_m(named) >= band_m), "along_m": off[0], "lateral_m": off[1],
                "vertical_m": off[2], "margin_m": sim.capture_margin_m(named),
            })  # fmt: skip
    finally:
        if moved is not None:
            sim.place_object(*moved)
    return target, named, prompt, frames


FEATURES = {
    IMAGE_KEY: {"dtype": "image", "shape": [224, 224, 3], "names": ["height", "width", "channel"],
                "info": "PNG bytes; centre crop of the 320x240 gripper camera, area-resized"},
    "action": {"dtype": "float32", "shape": [1], "names": ["close"], "info": "0.0 open, 1.0 close"},
    "truth.along_m": {"dtype": "float32", "shape": [1], "names": None,
                      "info": "target ahead of the grasp point along the approach (m)"},
    "truth.lateral_m": {"dtype": "float32", "shape": [1], "names": None,
                        "info": "sideways offset of the line (m)"},
    "truth.vertical_m": {"dtype": "float32", "shape": [1], "names": None,
                         "info": "height offset of the line (m)"},
    "truth.zone_margin_m": {"dtype": "float32", "shape": [1], "names": None,
                            "info": "named object's centre inside the capture zone (m, < 0 outside)"},
}  # fmt: skip
LINE_KEYS = ("truth.along_m", "truth.lateral_m", "truth.vertical_m")  # only where the approach is a line
FRAME_KEYS = {"action": "action", "truth.along_m": "along_m", "truth.lateral_m": "lateral_m",
              "truth.vertical_m": "vertical_m", "truth.zone_margin_m": "margin_m"}  # fmt: skip


def refuse_existing(out: Path) -> None:
    """DatasetError if `out` already holds a dataset: a new one is never written over it."""
    if (Path(out) / "meta" / "info.json").exists():
        raise DatasetError(f"{out} already holds a dataset; choose another --out or delete it")


class EpisodeWriter:
    """Writes episodes into a new LeRobotDataset v3.0 folder; `finish` writes meta/ and the card.

    A frame is a dict with `image` (PNG bytes), `action` (0 or 1), `timestamp`, `margin_m` and, for
    rendered approaches, `along_m`, `lateral_m`, `vertical_m`; `features` leaves out those a source
    does not know. `writer_options` go to `lerobot_v3.V3Writer` (file size, chunk size)."""

    def __init__(self, out: Path, features: dict | None = None, **writer_options):
        self.out = Path(out)
        refuse_existing(self.out)
        try:
            (self.out / "meta").mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise DatasetError(f"cannot write {self.out}: {exc.strerror}") from None
        self.features = dict(FEATURES if features is None else features)
        self.v3 = lerobot_v3.V3Writer(self.out, self.features, FPS, ROBOT_TYPE, decode_image=decode_png,
                                      **writer_options)  # fmt: skip
        self.episodes: list[dict] = []
        self.close_frames = 0

    @property
    def total(self) -> int:
        return self.v3.total

    def add(self, prompt: str, frames: list[dict], **meta) -> None:
        """One episode: its frames in order, the prompt, and what its row of meta/episodes says of it."""
        columns = {IMAGE_KEY: [f["image"] for f in frames], "timestamp": [f["timestamp"] for f in frames]}
        columns |= {k: [f[FRAME_KEYS[k]] for f in frames] for k in self.features if k in FRAME_KEYS}
        pos = sum(f["action"] for f in frames)
        try:
            ep = self.v3.add_episode(prompt, columns, **meta, close_frames=pos)
        except FormatError as exc:
            raise DatasetError(str(exc)) from None
        self.episodes.append({"episode_index": ep, "tasks": [prompt], "length": len(frames), **meta,
                              "close_frames": pos})  # fmt: skip
        self.close_frames += pos

    def finish(self, dronevla: dict, card: Callable[[dict], str]) -> dict:
        """Write meta/ (`dronevla` goes into info.json under that key) and README.md; returns info.json."""
        try:
            info = self.v3.finish({**dronevla, "close_frames": self.close_frames})
        except (FormatError, OSError) as exc:
            raise DatasetError(f"cannot write {self.out}: {exc}") from None
        (self.out / "README.md").write_text(card(info))
        return info


def generate(
    spec: DatasetSpec, out: Path, platform, world, progress: Callable[[int, int], None] | None = None
) -> dict:
    """Render `spec.episodes` episodes into `out` (which must not hold a dataset yet); returns info.json."""
    if spec.episodes < 1 or spec.frames_per_episode < 2:
        raise DatasetError("need at least one episode of at least two frames")
    if not 0.0 <= spec.edge_share <= 1.0:
        raise DatasetError(f"the edge share is a fraction of the frames (0 to 1), not {spec.edge_share}")
    w = spec.kind_weights
    if len(w) != len(EPISODE_KINDS) or min(w) < 0 or not math.isclose(sum(w), 1.0, abs_tol=1e-6):
        raise DatasetError(f"kind_weights: one weight >= 0 per kind of {EPISODE_KINDS}, summing to 1")
    if not 0.0 <= spec.random_objects <= 1.0:
        raise DatasetError(f"the random-object share is a fraction of the scenes (0 to 1), not "
                           f"{spec.random_objects}")  # fmt: skip
    if spec.random_objects > 0 and is_frozen_dataset_seed(spec.seed):
        raise DatasetError(f"random objects make training data; seed {spec.seed} is of the frozen test split "
                           "(vla/splits.py)")  # fmt: skip
    writer = EpisodeWriter(out)
    world_descriptions = unique_descriptions(world.objects)
    descriptions = dict(world_descriptions)  # every scene's objects: what info.json lists
    rng = np.random.default_rng(spec.seed)
    n_scenes = math.ceil(spec.episodes / spec.episodes_per_scene)
    seeds = scene_seeds(spec.seed, n_scenes)
    kinds = dict.fromkeys(EPISODE_KINDS, 0)
    random_scenes = 0
    ep = 0
    for scene_seed in seeds:
        # Its own stream, so that the share changes no other draw of the episodes.
        obj_rng = np.random.default_rng([spec.seed, scene_seed, 0x4F424A])
        if spec.random_objects > 0 and obj_rng.random() < spec.random_objects:
            scene, scene_desc = _random_scene(platform, world, scene_seed, obj_rng, descriptions)
            random_scenes += 1
        else:
            scene, scene_desc = _Scene(platform, world, scene_seed), world_descriptions
        try:
            for _ in range(min(spec.episodes_per_scene, spec.episodes - ep)):
                kind = EPISODE_KINDS[int(rng.choice(len(EPISODE_KINDS), p=spec.kind_weights))]
                target, named, prompt, frames = _episode(
                    scene, rng, kind, scene_desc, spec.frames_per_episode, spec.boundary_band_m,
                    spec.edge_share,
                )
                writer.add(prompt, frames, kind=kind, target=target, named=named, scene_seed=scene_seed)
                kinds[kind] += 1
                ep += 1
                if progress:
                    progress(ep, spec.episodes)
        finally:
            scene.close()
    return writer.finish({"seed": spec.seed, "frames_per_episode": spec.frames_per_episode,
                          "episodes_per_scene": spec.episodes_per_scene, "scene_seeds": seeds,
                          "boundary_band_m": spec.boundary_band_m, "edge_share": spec.edge_share,
                          "kind_weights": dict(zip(EPISODE_KINDS, spec.kind_weights, strict=True)),
                          "descriptions": descriptions,
                          "episode_kinds": kinds,
                          **({"random_objects": spec.random_objects, "random_object_scenes": random_scenes}
                             if spec.random_objects > 0 else {}),
                          "capture_zone": platform.gripper.capture_zone.model_dump(mode="json")},
                         dataset_card)  # fmt: skip


def _random_scene(platform, world, scene_seed: int, rng: np.random.Generator,
                  descriptions: dict[str, list[str]]) -> tuple[_Scene, dict[str, list[str]]]:  # fmt: skip
    """(the scene with random objects, the descriptions its prompts use); adds to `descriptions` (the
    dataset's) each new object's "<colour> <kind>", which fits it alone in any scene: the only
    description prompt swaps may draw for it."""
    from dronevla_cli.sim.layout import LayoutError
    from dronevla_cli.vla.random_objects import random_world

    for _ in range(20):
        scene_world = random_world(world, rng)
        try:  # a draw the table cannot hold (too many long objects) is drawn again
            scene = _Scene(platform, scene_world, scene_seed)
        except LayoutError:
            continue
        for o in scene_world.objects:
            descriptions.setdefault(o.name, [f"{o.color} {o.category}"])
        return scene, unique_descriptions(scene_world.objects)
    raise DatasetError("20 random object draws in a row did not fit the table")


def _label_text(band_m: float) -> str:
    """The card's label sentence after "inside the capture zone ... by the simulator's ground truth"."""
    if band_m > 0:
        return (f" by at least\n  {band_m} m, 0 (Open) when it is outside (`truth.zone_margin_m` < 0). "
                "Frames inside by less\n  than that are left out: the label would hinge on about 3 px, and"
                " either action is safe there.")  # fmt: skip
    return (", 0 (Open) when it is outside (`truth.zone_margin_m` < 0). Every frame is kept,\n  "
            "those just inside the zone's edge too: a test set that measures the band.")


def dataset_card(info: dict) -> str:
    """The dataset's README: what is in it, how it was made, how to read it."""
    d = info["dronevla"]
    kinds = ", ".join(f"{k} {v}" for k, v in d["episode_kinds"].items())
    n_whole, n_near, n_edge = pose_split(d["frames_per_episode"], d.get("edge_share", 0.0))
    weights = d.get("kind_weights") or dict(zip(EPISODE_KINDS, KIND_WEIGHTS, strict=True))
    options = f" --edge-share {d['edge_share']}" if d.get("edge_share") else ""
    if d["boundary_band_m"] != (0.0 if is_frozen_dataset_seed(d["seed"]) else DatasetSpec.boundary_band_m):
        options += f" --boundary-band {d['boundary_band_m']:g}"
    if d.get("random_objects"):
        options += f" --random-objects {d['random_objects']:g}"
    if not np.allclose(list(weights.values()), KIND_WEIGHTS):
        options += " --kinds " + ",".join(f"{k}={w:g}" for k, w in weights.items() if w > 0)
    drawn = ", ".join(f"{k} {w:.0%}" for k, w in weights.items())
    edge = (f", {n_edge} within {EDGE_WINDOW_M * 100:.0f} cm of the zone's far face, where the label flips "
            f"(`--edge-share {d['edge_share']}`)" if n_edge else "")  # fmt: skip
    band_text = _label_text(d["boundary_band_m"])
    rand = (f",\n  {d['random_object_scenes']} of them with random objects (`vla/random_objects.py`)"
            if d.get("random_objects") else "")  # fmt: skip
    split = describe_split([d["seed"]], d["scene_seeds"])
    frozen = "\n- Split: the frozen test split (`vla/splits.py`): never train or calibrate on it."
    frozen *= split == "frozen"
    return f"""# dronevla grasp dataset (TinyVLA)

Gripper-camera frames of a simulated quadrotor's final approach to a table-top object, each with
the operator's prompt and the gripper action the frame calls for. Made in the MuJoCo sim of dronevla by
`dronevla vla dataset --episodes {info["total_episodes"]} --seed {d["seed"]}{options}`.{frozen}

- Episodes: {info["total_episodes"]} ({kinds}; kinds drawn {drawn});
  frames: {info["total_frames"]}, of which Close: {d["close_frames"]}.
- Prompts: {info["total_tasks"]} distinct, naming an object by name, colour + category, category or synonym
  (only descriptions that fit a single object of the world), in templates such as "bring me the ...".
- Poses per episode: {n_whole} over the whole approach, {n_near} near the zone{edge}.
- Scenes: {len(d["scene_seeds"])} layouts of the lab world (`Simulation(seed)`, seeds in
  meta/info.json){rand},
  {d["episodes_per_scene"]} episodes per layout; the world's other objects are in view as distractors.
- Label (`action`): 1 (Close) when the named object's centre is inside the capture zone
  {d["capture_zone"]} (gripper frame, m) by the simulator's ground truth{band_text}
- Hard negatives: `offset` (line passes just beside or above/below the target), `other` (the prompt
  names another object than the one in the gripper), `occluded` (another object stands in front of
  the target and the approach stops there).
- Per episode (`meta/episodes/chunk-000/file-000.parquet`): `kind`, `target` (the object approached),
  `named` (the object the prompt names; it differs from `target` only in `other` episodes); the world's
  descriptions of each object are in `meta/info.json`.
- Images: `{IMAGE_KEY}`, 224 x 224 RGB PNG bytes: the 320 x 240 camera, centre square crop, area resize,
  exactly what TinyVLA sees in flight (`dronevla_cli.vla.preprocess.to_model_image`).

Layout: LeRobotDataset {CODEBASE_VERSION} (`meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`,
`meta/episodes/chunk-XXX/file-XXX.parquet`, `data/chunk-XXX/file-XXX.parquet`, several episodes a file).
Images are `dtype: image` (Hugging Face Image structs of lossless PNG bytes), not video: the frames are
separate poses, and a label can hinge on 3 px that a video codec would change.

```python
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ds = LeRobotDataset("local/dronevla-grasp", root=".")
```
"""


def _info(path: Path) -> dict:
    info_path = Path(path) / "meta" / "info.json"
    if not info_path.exists():
        raise DatasetError(
            f"{path} is not a dataset folder (no meta/info.json); make one with `dronevla vla dataset`"
        )
    return json.loads(info_path.read_text())


def _v3_frames(path: Path, info: dict):
    """(tasks, episodes, tables) of a LeRobotDataset v3.0 folder; image columns as PNG bytes."""
    import pyarrow.parquet as pq

    try:
        tasks = lerobot_v3.read_tasks(path)
        episodes = lerobot_v3.read_episodes(path)
        files = lerobot_v3.data_files(path, info, episodes)
    except (FormatError, OSError, KeyError) as exc:
        raise DatasetError(f"{path}: not a readable LeRobotDataset v3.0 ({exc})") from None
    if len(episodes) != info["total_episodes"]:
        raise DatasetError(f"{path}: {len(episodes)} episodes in meta/episodes, info.json says "
                           f"{info['total_episodes']}")  # fmt: skip

    def tables():
        for f in files:
            t = pq.read_table(f)
            png = t[IMAGE_KEY].combine_chunks().field("bytes")  # the Image struct's bytes
            yield {**t.drop_columns([IMAGE_KEY]).to_pydict(), IMAGE_KEY: png}

    return tasks, episodes, tables()


def _v21_frames(path: Path, info: dict):
    """(tasks, episodes, tables) of the v2.1 layout dronevla wrote before (one parquet per episode)."""
    import pyarrow.parquet as pq

    tasks = {}
    for line in (path / "meta" / "tasks.jsonl").read_text().splitlines():
        t = json.loads(line)
        tasks[t["task_index"]] = t["task"]
    episodes = [json.loads(line) for line in (path / "meta" / "episodes.jsonl").read_text().splitlines()]
    files = sorted((path / "data").glob("chunk-*/episode_*.parquet"))
    if len(files) != info["total_episodes"]:
        raise DatasetError(f"{path}: {len(files)} episode files, info.json says {info['total_episodes']}")
    return tasks, episodes, (pq.read_table(f).to_pydict() for f in files)


def load(path: Path, images: np.ndarray | None = None) -> dict:
    """Read a dataset folder (LeRobotDataset v3.0, or the v2.1 layout of earlier versions): images
    (N, 224, 224, 3) uint8, labels (N,), prompts (N,), episode index (N,), the named object's
    capture-zone margin (N,), and per frame the episode's kind, the object approached (`target`) and
    the object the prompt names (`named`; None where the card lists no descriptions).
    `images`: an array of exactly that shape to decode into (a slice of a larger one: no copy)."""
    path = Path(path)
    info = _info(path)
    version = str(info.get("codebase_version"))
    if version == CODEBASE_VERSION:
        tasks, episodes, tables = _v3_frames(path, info)
    elif version.startswith("v2."):
        tasks, episodes, tables = _v21_frames(path, info)
    else:
        raise DatasetError(f"{path}: LeRobot dataset version {version}; dronevla reads v3.0 and v2.1")
    shape = (info["total_frames"], 224, 224, 3)
    if images is None:
        images = np.empty(shape, dtype=np.uint8)
    elif images.shape != shape:
        raise DatasetError(f"{path}: {info['total_frames']} frames, but room for {len(images)} was given")
    labels, prompts, ep_index, along, margin = [], [], [], [], []
    by_index = {e["episode_index"]: e for e in episodes}
    descriptions = info.get("dronevla", {}).get("descriptions")
    k = 0
    for t in tables:
        for png in t[IMAGE_KEY]:
            if k == len(images):
                raise DatasetError(f"{path}: more frames than info.json's {info['total_frames']}")
            images[k] = decode_png(png if isinstance(png, bytes) else png.as_py())
            k += 1
        labels += t["action"]
        prompts += [tasks[i] for i in t["task_index"]]
        ep_index += t["episode_index"]
        n = len(t["episode_index"])
        along += t.get("truth.along_m", [float("nan")] * n)  # not known for flights
        margin += t["truth.zone_margin_m"]
    if k != info["total_frames"]:
        raise DatasetError(f"{path}: {k} frames, info.json says {info['total_frames']}")
    eps = [by_index.get(int(i), {}) for i in ep_index]
    named = [e.get("named") or (named_object(pr, descriptions) if descriptions else None)
             for e, pr in zip(eps, prompts, strict=True)]  # fmt: skip
    return {"images": images, "labels": np.rint(np.asarray(labels, dtype=float)).astype(np.int64),
            "prompts": prompts, "episode_index": np.asarray(ep_index, dtype=np.int64),
            "along_m": np.asarray(along, dtype=float), "margin_m": np.asarray(margin, dtype=np.float32),
            "kind": [e.get("kind") for e in eps], "target": [e.get("target") for e in eps], "named": named,
            "objects": sorted(descriptions) if descriptions else None,
            "episodes": episodes, "info": info}  # fmt: skip


def load_many(paths: list[Path]) -> dict:
    """`load` several dataset folders of one world as one: episodes renumbered in order, seeds joined.

    Used to train on rendered approaches and labelled flight frames (`flight_data`) together. The
    merged `info` holds the totals, `sources`, and under `dronevla` the seeds (a list, one per folder),
    the union of scene seeds, the boundary band, descriptions, capture zone and episode kinds."""
    paths = [Path(p) for p in paths]
    if not paths:
        raise DatasetError("no dataset folder given")
    if len(paths) == 1:
        return load(paths[0])
    counts = [_info(p)["total_frames"] for p in paths]
    images = np.empty((sum(counts), 224, 224, 3), dtype=np.uint8)  # decoded in place: one copy in memory
    starts = np.cumsum([0] + counts)
    parts = [load(p, images[a:b]) for p, a, b in zip(paths, starts[:-1], starts[1:], strict=True)]
    objects = {tuple(d["objects"] or ()) for d in parts}
    if len(objects) != 1:
        raise DatasetError(f"{', '.join(map(str, paths))}: the datasets describe different worlds' objects")
    meta = [d["info"].get("dronevla", {}) for d in parts]
    if len({m.get("boundary_band_m") for m in meta}) != 1:
        raise DatasetError(f"{', '.join(map(str, paths))}: the datasets label with different boundary bands")
    merged: dict = {"images": images}
    for key in ("labels", "along_m", "margin_m"):
        merged[key] = np.concatenate([d[key] for d in parts])
    for key in ("prompts", "kind", "target", "named"):
        merged[key] = [x for d in parts for x in d[key]]
    offsets = np.cumsum([0] + [len(d["episodes"]) for d in parts[:-1]])
    merged["episode_index"] = np.concatenate(
        [d["episode_index"] + o for d, o in zip(parts, offsets, strict=True)]
    )
    merged["episodes"] = [{**e, "episode_index": e["episode_index"] + int(o)}
                          for d, o in zip(parts, offsets, strict=True) for e in d["episodes"]]  # fmt: skip
    merged["objects"] = parts[0]["objects"]
    kinds: dict[str, int] = {}
    for m in meta:
        for k, n in m.get("episode_kinds", {}).items():
            kinds[k] = kinds.get(k, 0) + n
    # What train and evaluate read of info.json, joined; each folder's own stays in its meta/info.json.
    merged["info"] = {
        "total_episodes": len(merged["episodes"]), "total_frames": len(merged["labels"]),
        "sources": [str(p) for p in paths],
        "dronevla": {"seed": [m.get("seed") for m in meta],
                     "scene_seeds": sorted({s for m in meta for s in m.get("scene_seeds", [])}),
                     "boundary_band_m": meta[0].get("boundary_band_m"),
                     "descriptions": meta[0].get("descriptions"),
                     "capture_zone": meta[0].get("capture_zone"), "episode_kinds": kinds},
    }  # fmt: skip
    return merged
