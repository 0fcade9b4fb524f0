"""Keyframe files: named trunk shapes (degrees of bend spread along the trunk) and the
sequences that carry food to the mouth and back to rest (THESIS.md §6)."""

from __future__ import annotations

import itertools
from typing import Literal

from pydantic import Field, model_validator

from trunkbot.schema._base import MAX_LIST, At, Name, Strict, pair

MAX_BEND_DEG = 3600.0  # ten turns along the whole trunk: more is a typo
MAX_SEQUENCE = 50  # key poses in one part of a sequence

ProfilePoint = pair(0.0, 1000.0, "[s, weight] (s in 0..1, weight >= 0)")


class AxisBendFile(Strict):
    total_deg: float = Field(0.0, ge=-MAX_BEND_DEG, le=MAX_BEND_DEG,
                             description="bend of this axis summed over the trunk")
    profile: list[ProfilePoint] = Field(  # type: ignore[valid-type]
        default_factory=lambda: [[0.0, 1.0], [1.0, 1.0]], min_length=2, max_length=MAX_LIST,
        description="[[s, weight], ...]: s from 0 (root) to 1 (tip), by length; weights >= 0")

    @model_validator(mode="after")
    def _increasing(self) -> AxisBendFile:
        s = [p[0] for p in self.profile]
        if s[0] != 0.0 or s[-1] != 1.0 or any(b <= a for a, b in itertools.pairwise(s)):
            raise At("profile", "s must increase from 0 to 1")
        return self


class ShapeEntry(Strict):
    head: AxisBendFile | None = Field(None, description="head bend (null: straight)")
    pitch: AxisBendFile | None = Field(None, description="pitch bend (null: straight)")
    root_head_deg: float = Field(0.0, ge=-180, le=180, description="added to the first "
                                 "joint's head (points the whole trunk)")
    root: Literal["hang"] | None = Field(None, description="hang: the first joint hangs the "
                                         "straight trunk plumb")
    note: str = Field("", max_length=10_000, description="free text")


class SequenceEntry(Strict):
    to_mouth: list[Name] = Field(min_length=1, max_length=MAX_SEQUENCE,
                                 description="shapes after the grasp; the last is in the mouth")
    to_rest: list[Name] = Field(min_length=1, max_length=MAX_SEQUENCE,
                                description="shapes back; the last is the rest shape")


class KeyframesFile(Strict):
    rest: Name = Field("rest", description="the rest shape's name")
    ready: Name | None = Field(None, description="a raised shape the reach may pass through")
    shapes: dict[Name, ShapeEntry] = Field(min_length=1, max_length=MAX_LIST,
                                           description="name -> shape (for food on the left)")
    sequences: dict[Name, SequenceEntry] = Field(default_factory=dict, max_length=MAX_LIST,
                                                 description="name -> sequence")

    @model_validator(mode="after")
    def _names(self) -> KeyframesFile:
        if self.rest not in self.shapes:
            raise At("rest", f"the rest shape '{self.rest}' is not among the shapes")
        if self.ready is not None and self.ready not in self.shapes:
            raise At("ready", f"the ready shape '{self.ready}' is not among the shapes")
        for name, seq in self.sequences.items():
            for part in ("to_mouth", "to_rest"):
                for k, n in enumerate(getattr(seq, part)):
                    if n not in self.shapes:
                        raise At(f"sequences.{name}.{part}[{k}]", f"no shape named {n!r}")
            if seq.to_rest[-1] != self.rest:
                raise At(f"sequences.{name}.to_rest", f"must end at the rest shape "
                                                      f"'{self.rest}'")
        return self
