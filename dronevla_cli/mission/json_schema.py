"""The JSON schema of mission files, from the pydantic models: editors complete and check them with it.

    dronevla missions schema > mission.schema.json

Shipped mission files name it on their first line, as the YAML language server (VS Code's YAML
extension, Neovim's yamlls, ...) expects: `# yaml-language-server: $schema=./mission.schema.json`;
`missions/mission.schema.json` is this function's output, kept in step by a test.
"""

from __future__ import annotations

import json
from typing import Any

SCHEMA_FILE = "mission.schema.json"  # beside the shipped mission files
MODELINE = f"# yaml-language-server: $schema=./{SCHEMA_FILE}"


def mission_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a mission file: `config.MissionSpec` as pydantic describes it."""
    from dronevla_cli.config import MissionSpec

    schema = MissionSpec.model_json_schema(mode="validation")
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_FILE,
            **schema, "title": "dronevla mission",
            "description": "A dronevla mission file (missions/*.yaml): which phases a mission flies, "
                           "their limits, retries and timeouts."}  # fmt: skip


def mission_schema_text() -> str:
    return json.dumps(mission_schema(), indent=2) + "\n"
