"""The pieces every config model shares: the strict base model, the field types, the error, the root.

from dronevla_cli.config.base import Strict, PositiveFloat
class Thing(Strict):
    size_m: PositiveFloat = 1.0
"""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Unit = Annotated[float, Field(ge=0, le=1)]
Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]

# The folder above the package: a checkout's root (models/, tests/). Shipped files: dronevla_cli.resources.
PROJECT_ROOT = FsPath(__file__).resolve().parent.parent.parent


class ConfigError(Exception):
    """A config, world or mission file is wrong; `str()` is one line per problem, with file:line."""

    def __init__(self, path: FsPath | str, problems: list[str]):
        self.path = str(path)
        self.problems = problems
        super().__init__("\n".join(problems))


class Strict(BaseModel):
    # allow_inf_nan=False: "inf" or "nan" (even quoted) is refused in every float field.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
