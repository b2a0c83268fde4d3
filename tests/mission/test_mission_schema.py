"""`missions schema`: the mission files' JSON schema from the pydantic models, named by every shipped file."""

from __future__ import annotations

import json

import jsonschema
import pytest
import yaml
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.mission.json_schema import MODELINE, SCHEMA_FILE
from dronevla_cli.resources import MISSIONS_DIR

MISSIONS = sorted((MISSIONS_DIR).glob("*.yaml"))


@pytest.fixture(scope="module")
def schema():
    r = CliRunner().invoke(app, ["missions", "schema"])
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


def test_the_shipped_schema_file_is_the_commands_output(schema):
    assert json.loads((MISSIONS_DIR / SCHEMA_FILE).read_text()) == schema


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.name)
def test_every_shipped_mission_names_the_schema_and_passes_it(schema, path):
    assert path.read_text().splitlines()[0] == MODELINE
    jsonschema.Draft202012Validator(schema).validate(yaml.safe_load(path.read_text()))


def test_the_schema_refuses_what_the_loader_refuses(schema):
    data = yaml.safe_load(MISSIONS[0].read_text())
    v = jsonschema.Draft202012Validator(schema)
    for bad in ({**data, "phasez": []}, {**data, "task": "juggle"}, {**data, "name": 3}):
        assert list(v.iter_errors(bad)), bad
    assert len(MISSIONS) >= 3
