"""The prompt set (tests/mission/intent_prompts.yaml): at least 95% of prompts make the expected queue.

Real parsing, the real all-MiniLM-L6-v2 model through sentence-transformers, the lab world's seeded
layout as what the survey saw.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from dronevla_cli.config import WorldSpec, load_yaml_model
from dronevla_cli.intent.plan import parse_plan
from dronevla_cli.intent.resolve import Scene, resolve_queue, seen_from_layout
from dronevla_cli.intent.semantic import shared_matcher, unavailable_reason
from dronevla_cli.resources import CONFIG_DIR
from dronevla_cli.sim.layout import sample_layout

pytestmark = [
    pytest.mark.timeout(120),
    pytest.mark.skipif(unavailable_reason() is not None, reason=str(unavailable_reason())),
]
PROMPTS = yaml.safe_load((Path(__file__).parent / "intent_prompts.yaml").read_text())


def queue_for(prompt: str, world, layout, matcher) -> list[str | None]:
    plan = parse_plan(prompt, tuple(world.places))
    scene = Scene(tuple(layout.person_xy), tuple(world.table.center_m))
    return [r.label for r in resolve_queue(plan, seen_from_layout(world, layout), scene, matcher)]


@pytest.fixture(scope="module")
def lab():
    world = load_yaml_model(CONFIG_DIR / "worlds" / "lab.yaml", WorldSpec)
    return world, sample_layout(world, np.random.default_rng(PROMPTS["seed"]).spawn(3)[0])


def _right(got: list[str | None], expected: list) -> bool:
    if len(got) != len(expected):
        return False
    labels = [g for g in got if g is not None]
    if len(set(labels)) != len(labels):  # one object per task: never the same object twice
        return False
    return all((g is None) if e is None else (g in e) for g, e in zip(got, expected, strict=True))


def test_prompt_set_covers_every_kind_of_request():
    prompts = [p for p, _ in PROMPTS["prompts"]]
    assert len(prompts) >= 60 and len(set(prompts)) == len(prompts)
    assert sum(len(e) > 1 for _, e in PROMPTS["prompts"]) >= 5  # several objects
    assert sum(e == [None] for _, e in PROMPTS["prompts"]) >= 5  # nonsense


def test_at_least_95_percent_of_prompts_make_the_expected_queue(lab):
    world, layout = lab
    matcher = shared_matcher()
    misses = []
    for prompt, expected in PROMPTS["prompts"]:
        got = queue_for(prompt, world, layout, matcher)
        if not _right(got, expected):
            misses.append(f"{prompt!r}: got {got}, expected {expected}")
    rate = 1 - len(misses) / len(PROMPTS["prompts"])
    print(f"\n{rate:.1%} of {len(PROMPTS['prompts'])} prompts right; misses:\n" + "\n".join(misses))
    assert rate >= 0.95, "\n".join(misses)
