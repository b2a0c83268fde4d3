"""The rule-based prompt parser."""

import pytest

from dronevla_cli.intent.grammar import IntentError, parse_prompt
from dronevla_cli.types import TaskKind


@pytest.mark.parametrize(
    ("prompt", "kind", "query", "place"),
    [
        ("bring me the red cup", TaskKind.FETCH_TO_PERSON, "red cup", None),
        ("fetch the screwdriver", TaskKind.FETCH_TO_PERSON, "screwdriver", None),
        ("give the apple to the person", TaskKind.FETCH_TO_PERSON, "apple", None),
        ("Please bring me the green cup!", TaskKind.FETCH_TO_PERSON, "green cup", None),
        ("hand me the water bottle", TaskKind.FETCH_TO_PERSON, "water bottle", None),
        ("pick up the phone", TaskKind.FETCH_TO_PERSON, "phone", None),
        ("put the book on the dropzone", TaskKind.FETCH_TO_PLACE, "book", "dropzone"),
        ("place the apple in the dropzone", TaskKind.FETCH_TO_PLACE, "apple", "dropzone"),
        ("survey the table", TaskKind.SURVEY, None, None),
        ("what is on the table?", TaskKind.SURVEY, None, None),
    ],
)
def test_prompts(prompt, kind, query, place):
    task = parse_prompt(prompt, ("dropzone",))
    assert (task.kind, task.target_query, task.place) == (kind, query, place)
    assert task.prompt == prompt


@pytest.mark.parametrize("prompt", ["", "   ", "hello there", "bring me", "fly to the moon"])
def test_unparseable_prompts_say_what_works(prompt):
    with pytest.raises(IntentError, match="bring me the red cup"):
        parse_prompt(prompt)


def test_unknown_place_is_named():
    with pytest.raises(IntentError, match="unknown place 'moon'.*dropzone"):
        parse_prompt("put the book on the moon", ("dropzone",))
