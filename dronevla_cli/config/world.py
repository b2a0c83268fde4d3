"""Worlds (config/worlds/*.yaml): the room, the table, the objects on it, the person, named places.

world = load_world(platform, platform_path)   # dronevla_cli.config.loader
world.objects[0].footprint_radius_m
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from dronevla_cli.config.base import NonNegFloat, PositiveFloat, Strict, Unit, Vec2
from dronevla_cli.types import ObjectInfo


class ObjectSpec(Strict):
    name: str
    category: str
    color: str | None = None
    synonyms: tuple[str, ...] = ()
    shape: Literal["cylinder", "box", "sphere"] = "cylinder"
    size_m: tuple[float, ...] = Field(
        min_length=1, max_length=3
    )  # cylinder (r, h); box (x, y, z); sphere (r,)
    mass_kg: Annotated[float, Field(gt=0, le=100)] = 0.1
    rgba: tuple[Unit, Unit, Unit, Unit] = (0.5, 0.5, 0.5, 1.0)
    graspable: bool = True

    def info(self) -> ObjectInfo:
        """What a detector may know of it: the name and what an open-vocabulary query matches."""
        return ObjectInfo(self.name, self.category, self.color, tuple(self.synonyms))

    @model_validator(mode="after")
    def _size_matches_shape(self) -> ObjectSpec:
        need = {"cylinder": 2, "box": 3, "sphere": 1}[self.shape]
        if len(self.size_m) != need:
            raise ValueError(f"a {self.shape} needs {need} size_m values, got {len(self.size_m)}")
        if any(s <= 0 for s in self.size_m):
            raise ValueError("size_m values must be positive")
        return self

    @property
    def height_m(self) -> float:
        return self.size_m[-1] if self.shape != "sphere" else 2 * self.size_m[0]

    @property
    def footprint_radius_m(self) -> float:
        if self.shape == "box":
            return float(0.5 * (self.size_m[0] ** 2 + self.size_m[1] ** 2) ** 0.5)
        return self.size_m[0]


class TableSpec(Strict):
    center_m: Vec2 = (0.0, 0.0)
    size_m: Vec2 = (1.6, 0.9)
    height_m: PositiveFloat = 0.75
    edge_band_m: PositiveFloat = 0.18  # objects are placed within this band along the long edges


class PersonSpec(Strict):
    height_m: Annotated[float, Field(ge=1.4, le=2.1)] = 1.75
    body_radius_m: PositiveFloat = 0.25
    distance_from_table_m: PositiveFloat = 2.0  # from the table's edge
    distance_jitter_m: NonNegFloat = 0.2
    yaw_deg: Annotated[float, Field(ge=-360, le=360)] | None = None  # None: a random heading from the seed
    reach_m: PositiveFloat = 0.65  # shoulder to fingertips


class RoomSpec(Strict):
    size_m: Vec2 = (6.0, 6.0)
    height_m: PositiveFloat = 3.0


class WorldSpec(Strict):
    room: RoomSpec = RoomSpec()
    home_m: Vec2 = (-2.0, -2.0)
    table: TableSpec = TableSpec()
    objects: list[ObjectSpec] = Field(min_length=1)
    person: PersonSpec = PersonSpec()
    places: dict[str, Vec2] = {}

    @model_validator(mode="after")
    def _unique_names(self) -> WorldSpec:
        names = [o.name for o in self.objects]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"object names must be unique: {', '.join(dupes)}")
        return self
