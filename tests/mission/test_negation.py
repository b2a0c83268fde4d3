"""Negated prompts are refused, never flown as the object they mention; survey prompts work in `intent`."""

import json

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.intent.grammar import IntentError, parse_prompt
from dronevla_cli.intent.plan import parse_plan

runner = CliRunner()

PROHIBITIONS = ["don't bring me the red cup", "Do not bring me the red cup!", "never fetch the apple",
                "I don\u2019t want the red cup", "please don't grab the book"]  # fmt: skip
EXCLUSIONS = ["bring me a cup, not the red one", "not the red one", "bring me anything but the cup",
              "bring me the fruit except the apple", "get me a cup other than the blue one",
              "bring me the cup without a handle", "bring me everything but the plant",
              "bring me the red cup and then not the apple"]  # fmt: skip


@pytest.mark.parametrize("prompt", PROHIBITIONS + EXCLUSIONS)
def test_negations_are_refused_by_both_parsers(prompt):
    with pytest.raises(IntentError, match="what not to do|by what it is not"):
        parse_prompt(prompt)
    with pytest.raises(IntentError, match="what not to do|by what it is not"):
        parse_plan(prompt)


LOOK_NEGATIVE = ["bring me the red cup", "bring me the notebook", "get the cup beside the book",
                 "bring me the apple, but first the red cup", "fetch the knotted rope"]  # fmt: skip


@pytest.mark.parametrize("prompt", LOOK_NEGATIVE)
def test_words_that_only_look_negative_still_parse(prompt):
    assert parse_plan(prompt).requests


def test_dont_bring_the_red_cup_does_not_fly(tmp_path):
    r = runner.invoke(app, ["run", "don't bring me the red cup", "--json", "--log-dir", str(tmp_path / "l")])
    assert r.exit_code == 2 and "nothing flies" in r.stderr
    refused = json.loads(r.stdout)  # --json: exactly one object, also when the run is refused
    assert r.stdout.count("\n") == 1 and refused["outcome"] == "refused" and refused["exit_code"] == 2
    assert not (tmp_path / "l").exists()


def test_survey_prompt_in_intent():
    r = runner.invoke(app, ["intent", "survey the table", "--json"])
    assert r.exit_code == 0, r.output
    entry = json.loads(r.stdout)["queue"][0]
    assert entry["method"] == "survey" and "red_cup" in entry["seen"] and len(entry["seen"]) == 16
