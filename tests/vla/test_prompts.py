"""Which object a training prompt names: the longest description it holds as whole words."""

from __future__ import annotations

import numpy as np

from dronevla_cli.config import load_platform, load_world
from dronevla_cli.vla.prompts import TEMPLATES, named_object, phrase, unique_descriptions


def test_every_phrased_description_names_its_own_object():
    p, path = load_platform()
    descriptions = unique_descriptions(load_world(p, path).objects)
    rng = np.random.default_rng(0)
    for name, descs in descriptions.items():
        for d in descs:
            for _ in range(3):
                assert named_object(phrase(rng, d), descriptions) == name
    assert len(TEMPLATES) >= 5


def test_the_longest_whole_word_match_wins_and_unknown_names_none():
    descriptions = {"soda_can": ["can", "red can"], "red_cup": ["red cup"], "book": ["book"]}
    assert named_object("bring me the red can", descriptions) == "soda_can"
    assert named_object("Bring me the  RED cup", descriptions) == "red_cup"
    assert named_object("the notebook", descriptions) is None  # "book" only as a whole word
    assert named_object("a zorblax", descriptions) is None
