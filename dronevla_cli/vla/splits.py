"""The frozen test split: seed ranges reserved for measuring TinyVLA, never for training or calibration.

    dronevla vla dataset --episodes 320 --seed 5000 --out data/frozen     # frozen: the band is kept
    dronevla eval --trials 200 --seed 5000 --policy vla-only              # frozen mission seeds

Two kinds of seed pick a scene layout (`Simulation(seed)`): a mission's seed (small numbers) and a
rendered dataset's scene seeds (`dataset.scene_seeds(dataset_seed, n)`, above 1,000,000). Both are
reserved here. `vla train` and `vla quantize` call `refuse_frozen` on their data; a test checks the
shipped checkpoint's training record and the shipped recipes against these ranges.

The held-out world `config/worlds/unseen.yaml` (objects of kinds and colours training never saw) is
frozen too: data that names any of its objects is refused for training as well.

Seeds 1, 2 and 6 (earlier held-out sets) and missions 100-199 are NOT frozen: training stages 4 and 5
were chosen while watching them. The frozen ranges are fresh: no stage before them saw any of them.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache

FROZEN_DATASET_SEEDS = range(5000, 5100)  # `vla dataset --seed S`: test sets only
FROZEN_MISSION_SEEDS = range(5000, 6000)  # `run --seed` / `eval --seed`: test missions only
# How many scenes of each frozen dataset seed are reserved (a dataset of 4 episodes a scene: 4000 episodes).
FROZEN_SCENES_PER_SEED = 1000


class FrozenSplitError(ValueError):
    """Data that would train or calibrate on the frozen test split."""


def is_frozen_dataset_seed(seed: object) -> bool:
    return isinstance(seed, int) and seed in FROZEN_DATASET_SEEDS


@lru_cache(maxsize=1)
def frozen_scene_seeds() -> frozenset[int]:
    """Every scene layout the frozen split reserves: its mission seeds and its datasets' scene seeds."""
    from dronevla_cli.vla.dataset import scene_seeds

    rendered = (s for seed in FROZEN_DATASET_SEEDS for s in scene_seeds(seed, FROZEN_SCENES_PER_SEED))
    return frozenset(FROZEN_MISSION_SEEDS) | frozenset(rendered)


def frozen_overlap(dataset_seeds: Iterable[object], scene_seeds: Iterable[int]) -> list[str]:
    """What of these seeds belongs to the frozen split, as short phrases (empty: nothing)."""
    found = []
    bad = sorted({s for s in dataset_seeds if isinstance(s, int) and is_frozen_dataset_seed(s)})
    if bad:
        found.append(f"dataset seed {', '.join(map(str, bad))}")
    scenes = sorted(set(scene_seeds) & frozen_scene_seeds())
    if scenes:
        more = f" (and {len(scenes) - 5} more)" if len(scenes) > 5 else ""
        some = ", ".join(map(str, scenes[:5]))
        found.append(f"{len(scenes)} scene seeds of the frozen split, e.g. {some}{more}")
    return found


@lru_cache(maxsize=1)
def unseen_objects() -> frozenset[str]:
    """The object names of the held-out world, config/worlds/unseen.yaml."""
    import yaml

    from dronevla_cli.resources import WORLDS_DIR

    world = yaml.safe_load((WORLDS_DIR / "unseen.yaml").read_text())
    return frozenset(o["name"] for o in world["objects"])


def refuse_frozen(info: dict, use: str = "training") -> None:
    """FrozenSplitError if a dataset's info.json (or `load_many`'s merged one) draws on the frozen split."""
    d = info.get("dronevla", {})
    seeds = d.get("seed")
    seeds = seeds if isinstance(seeds, list) else [seeds]
    found = frozen_overlap(seeds, d.get("scene_seeds", []))
    held_out = sorted(set(d.get("descriptions") or {}) & unseen_objects())
    if held_out:
        found.append(f"objects of the held-out world unseen.yaml ({', '.join(held_out)})")
    if found:
        raise FrozenSplitError(
            f"refusing {use} on the frozen test split ({'; '.join(found)}): dataset seeds "
            f"{FROZEN_DATASET_SEEDS.start}-{FROZEN_DATASET_SEEDS.stop - 1} and mission seeds "
            f"{FROZEN_MISSION_SEEDS.start}-{FROZEN_MISSION_SEEDS.stop - 1} are for evaluation only"
        )


def describe_split(dataset_seeds: Iterable[object], scene_seeds: Iterable[int]) -> str:
    """Whether data is "frozen" (all of it is the frozen split), "mixed", or "not frozen"."""
    scenes = set(scene_seeds)
    seeds = [s for s in dataset_seeds if s is not None]
    frozen = scenes & frozen_scene_seeds()
    if scenes and frozen == scenes and all(is_frozen_dataset_seed(s) or s is None for s in seeds):
        return "frozen"
    return "mixed" if frozen else "not frozen"
