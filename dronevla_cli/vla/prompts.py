"""Ways to name an object in a prompt, from the world's object list: by name, colour + category, category.

    names = unique_descriptions(world.objects)      # {"red_cup": ["red cup", ...], "screwdriver": [...], ...}
    prompt = phrase(rng, "red cup")                 # e.g. "bring me the red cup"

A description is kept only when it fits one object of the world: "cup" names no single cup in a
world with four, so it is never a training prompt whose answer depends on which cup is meant.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from dronevla_cli.config import ObjectSpec
from dronevla_cli.vla.tokenizer import normalise_prompt

TEMPLATES = (
    "{q}", "the {q}", "bring me the {q}", "fetch the {q}", "grab the {q}", "pick up the {q}",
    "give me the {q}", "get the {q}", "hand me the {q}", "bring the {q} to me",
)  # fmt: skip


def candidate_descriptions(obj: ObjectSpec) -> list[str]:
    """Every phrase that may name `obj`: its name, colour + category, category, synonyms."""
    out = [obj.name.replace("_", " "), obj.category]
    if obj.color:
        out.append(f"{obj.color} {obj.category}")
    out.extend(obj.synonyms)
    return list(dict.fromkeys(d.lower() for d in out))


def unique_descriptions(objects: Sequence[ObjectSpec]) -> dict[str, list[str]]:
    """Per object name, the descriptions that fit it and no other object of the world."""
    owners: dict[str, set[str]] = defaultdict(set)
    for o in objects:
        for d in candidate_descriptions(o):
            owners[d].add(o.name)
    return {o.name: [d for d in candidate_descriptions(o) if owners[d] == {o.name}] for o in objects}


def named_object(prompt: str, descriptions: dict[str, list[str]]) -> str | None:
    """The object whose description `prompt` contains as whole words (the longest match), or None."""
    words = f" {normalise_prompt(prompt)} "
    best, best_len = None, 0
    for name, descs in descriptions.items():
        for d in descs:
            if f" {d} " in words and len(d) > best_len:
                best, best_len = name, len(d)
    return best


def phrase(rng: np.random.Generator, description: str) -> str:
    """`description` in one of the prompt templates."""
    return TEMPLATES[int(rng.integers(len(TEMPLATES)))].format(q=description)
