"""The foods file (what there is to eat) and scene files (a table or floor, the food on it,
optionally the mouth). Metres and kilograms, world frame (x forward, y left, z up)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from trunkbot.schema._base import MAX_LIST, At, Name, Strict, vector3

MAX_PLACE_M = 10.0  # scene coordinates: metres from the world origin (the trunk's eyes)


class GraspDefaults(Strict):
    approach_m: float = Field(0.10, ge=0, le=0.5,
                              description="pinch: the tip first goes this far above the food")
    lift_m: float = Field(0.08, ge=0, le=0.5, description="after the grasp the food is raised "
                          "this much before the keyframes")
    wrap_gap_m: float = Field(0.004, ge=0, le=0.05, description="wrap: gap between the trunk's "
                              "flesh and the food at the goals")
    squeeze_m: float = Field(0.01, ge=0, le=0.05, description="wrap: once wrapped, the wrap "
                             "points aim this far inside the food, so the flesh presses on it")


class FoodKind(Strict):
    radius_m: float = Field(gt=0, le=0.3, description="the food as a sphere (long foods: their "
                            "thickness)")
    mass_kg: float = Field(0.0, ge=0, le=5.0, description="for the static load check")
    grasp: Literal["pinch", "wrap"] = Field(description="pinch from above, or wrap from the side")
    sequence: Name = Field(description="the keyframe sequence after the grasp")
    length_m: float = Field(0.0, ge=0, le=1.0, description="long foods: drawn as a rod this long")


class FoodsFile(Strict):
    defaults: GraspDefaults = Field(default_factory=GraspDefaults)
    foods: dict[Name, FoodKind] = Field(min_length=1, max_length=MAX_LIST,
                                        description="kind -> food; at least one")


Place = vector3(-MAX_PLACE_M, MAX_PLACE_M)


class TableTop(Strict):
    top_z_m: float = Field(ge=-MAX_PLACE_M, le=MAX_PLACE_M, description="height of the top")
    edge_x_m: float | None = Field(None, ge=-MAX_PLACE_M, le=MAX_PLACE_M, description="the "
                                   "near edge; the table fills x >= edge_x_m (null: no edge)")


class Floor(Strict):
    z_m: float = Field(ge=-MAX_PLACE_M, le=MAX_PLACE_M, description="height of the floor")


class SceneItem(Strict):
    kind: Name = Field(description="a kind from the foods file")
    position_m: Place = Field(description="the food's centre")  # type: ignore[valid-type]
    mass_kg: float | None = Field(None, gt=0, le=5.0, description="this item's mass where it "
                                  "differs from its kind's")


class SceneFile(Strict):
    name: Name = Field(None, description="default: the file name")
    note: str = Field("", max_length=10_000, description="free text")
    table: TableTop = Field(None, description="a table (or give floor)")
    floor: Floor = Field(None, description="a floor (or give table)")
    mouth_m: Place | None = Field(None, description="default: the trunk "  # type: ignore
                                  "config's mouth_m; must be within the trunk's reach")
    items: list[SceneItem] = Field(min_length=1, max_length=MAX_LIST,
                                   description="the food items, at least one")

    @model_validator(mode="after")
    def _one_surface(self) -> SceneFile:
        if (self.table is None) == (self.floor is None):
            raise At("", "give either a table or a floor")
        return self
