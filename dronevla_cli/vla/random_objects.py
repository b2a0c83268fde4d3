"""Randomised table-top objects for TinyVLA's training data: kinds, shapes, sizes, colours and names
the model cannot memorise, none of them those of the held-out world (config/worlds/unseen.yaml).

    world = random_world(lab_world, np.random.default_rng([seed, scene_seed]))  # a WorldSpec
    dronevla vla dataset --episodes 320 --seed 11 --random-objects 0.75 --out data/random

Issue 23: on the unseen-object world the shipped TinyVLA barely ever closes, even when the prompt is
replaced by a training prompt ("bring me the red cup": 0 of 159 Close frames): its image encoder has
learnt what the sixteen lab objects look like in the gripper, not "an object in the capture zone".
A scene drawn here keeps the lab's room, table and person, and replaces its objects by 6 to 11
graspable ones (and 0 to 2 that are not), each a random shape (cylinder, box, sphere) of random size,
a colour drawn inside a named hue window, and a kind from `KINDS`; its name is "<colour>_<kind>".

What is kept apart from the held-out world (checked by tests/vla/test_random_objects.py):
- kinds: `KINDS` holds none of unseen.yaml's categories or synonyms, and none of lab.yaml's, so a
  prompt naming a random object never also fits a lab object (prompt swaps stay correct);
- colour words: `COLOURS` holds none of unseen.yaml's (teal, pink, grey, lime, gold, cyan, magenta,
  beige; "gray" too);
- colours: every hue window is at least `HUE_GAP_DEG` (15 degrees) from the hue of each saturated
  unseen object (teal 180, cyan 183, pink 340, magenta 317, lime 79, gold 43 degrees), and every
  saturation is at least 0.55, far from unseen.yaml's near-grey ones (grey 0.05, beige 0.22);
- object names: "<colour>_<kind>", so never one of unseen.yaml's names (which `splits.refuse_frozen`
  also refuses).
"""

from __future__ import annotations

import colorsys
from typing import Literal, cast

import numpy as np

from dronevla_cli.config import ObjectSpec, WorldSpec

Shape = Literal["cylinder", "box", "sphere"]  # config/world.py's ObjectSpec.shape

# Hue windows in degrees ([lo, hi], lo > hi wraps through 0), saturation and value ranges, per word.
COLOURS: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "red": ((356.0, 6.0), (0.7, 1.0), (0.55, 0.95)),
    "scarlet": ((2.0, 10.0), (0.8, 1.0), (0.7, 1.0)),
    "vermilion": ((8.0, 16.0), (0.75, 1.0), (0.75, 1.0)),
    "orange": ((17.0, 27.0), (0.75, 1.0), (0.8, 1.0)),
    "green": ((96.0, 135.0), (0.55, 1.0), (0.45, 0.85)),
    "emerald": ((136.0, 158.0), (0.6, 1.0), (0.45, 0.8)),
    "azure": ((199.0, 210.0), (0.6, 1.0), (0.75, 1.0)),
    "blue": ((210.0, 235.0), (0.6, 1.0), (0.55, 0.95)),
    "navy": ((222.0, 240.0), (0.6, 1.0), (0.3, 0.45)),
    "indigo": ((240.0, 260.0), (0.55, 1.0), (0.4, 0.8)),
    "violet": ((262.0, 285.0), (0.55, 1.0), (0.55, 0.95)),
    "purple": ((280.0, 298.0), (0.6, 1.0), (0.4, 0.75)),
}
HUE_GAP_DEG = 15.0  # every window stays this far from each saturated unseen.yaml hue
MIN_SATURATION = 0.55

# Kinds by shape, with the size ranges (m) of their `size_m` (cylinder r, h; box x, y, z; sphere r).
KINDS: dict[str, tuple[str, ...]] = {
    "cylinder": ("tin", "candle", "spool", "canister", "shaker", "tube", "sprayer", "cylinder"),
    "box": ("block", "brick", "box", "stapler", "remote", "eraser", "sponge", "domino", "harmonica"),
    "sphere": ("tomato", "onion", "orb", "globe", "bauble", "ornament", "dumpling"),
}
LARGE_KINDS = ("lamp", "speaker", "statue", "clock")  # not graspable: along the table's centre line
SIZES = {
    "cylinder": ((0.025, 0.042), (0.07, 0.20)),
    "box": ((0.025, 0.04), (0.025, 0.04), (0.07, 0.18)),
    "sphere": ((0.025, 0.04),),
}
GRASPABLE_RANGE = (6, 11)  # graspable objects a scene draws (both ends included)
LARGE_RANGE = (0, 2)


def hue_distance(a: float, b: float) -> float:
    """Degrees between two hues on the colour circle (0 to 180)."""
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def hsv_of(rgba) -> tuple[float, float, float]:
    """(hue in degrees, saturation, value) of an RGBA colour in [0, 1]."""
    h, s, v = colorsys.rgb_to_hsv(*rgba[:3])
    return h * 360.0, s, v


def _draw_hue(rng: np.random.Generator, window: tuple[float, float]) -> float:
    lo, hi = window
    span = (hi - lo) % 360.0
    return (lo + rng.uniform(0.0, span)) % 360.0


def random_colour(rng: np.random.Generator, word: str) -> tuple[float, float, float, float]:
    """An opaque RGBA colour inside `word`'s window of `COLOURS`."""
    window, sat, val = COLOURS[word]
    h = _draw_hue(rng, window)
    r, g, b = colorsys.hsv_to_rgb(h / 360.0, rng.uniform(*sat), rng.uniform(*val))
    return (round(r, 4), round(g, 4), round(b, 4), 1.0)


def _size(rng: np.random.Generator, shape: str, large: bool) -> tuple[float, ...]:
    if large:
        return (float(rng.uniform(0.055, 0.075)), float(rng.uniform(0.15, 0.25)))
    return tuple(round(float(rng.uniform(*r)), 4) for r in SIZES[shape])


def random_objects(rng: np.random.Generator) -> list[ObjectSpec]:
    """A scene's objects: distinct (colour, kind) pairs, names "<colour>_<kind>"."""
    n = int(rng.integers(GRASPABLE_RANGE[0], GRASPABLE_RANGE[1] + 1))
    n_large = int(rng.integers(LARGE_RANGE[0], LARGE_RANGE[1] + 1))
    colours = list(COLOURS)
    used: set[str] = set()
    out: list[ObjectSpec] = []
    while len(out) < n + n_large:
        large = len(out) >= n
        shape = "cylinder" if large else str(rng.choice(list(KINDS)))
        kinds = LARGE_KINDS if large else KINDS[shape]
        kind = str(kinds[int(rng.integers(len(kinds)))])
        colour = colours[int(rng.integers(len(colours)))]
        name = f"{colour}_{kind}"
        if name in used:
            continue
        used.add(name)
        size = _size(rng, shape, large)
        mass = float(rng.uniform(0.2, 0.5)) if large else round(float(rng.uniform(0.03, 0.12)), 3)
        rgba = random_colour(rng, colour)
        out.append(ObjectSpec(name=name, category=kind, color=colour, shape=cast(Shape, shape), size_m=size,
                              mass_kg=mass, rgba=rgba, graspable=not large))  # fmt: skip
    return out


def random_world(base: WorldSpec, rng: np.random.Generator) -> WorldSpec:
    """`base` (its room, table, person, places) with `random_objects` on the table."""
    return base.model_copy(update={"objects": random_objects(rng)})


def unseen_words() -> tuple[set[str], set[str]]:
    """(every word of unseen.yaml's categories, synonyms and names, its colour words)."""
    import yaml

    from dronevla_cli.resources import WORLDS_DIR

    objects = yaml.safe_load((WORLDS_DIR / "unseen.yaml").read_text())["objects"]
    kinds = set()
    for o in objects:
        for phrase in [o["category"], o["name"].replace("_", " "), *o.get("synonyms", ())]:
            kinds.update(phrase.lower().split())
    colours = {o["color"] for o in objects if o.get("color")} | {"gray"}
    return kinds - colours, colours
