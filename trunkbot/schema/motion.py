"""Line 2 of a motion file: one JSON object describing the samples that follow.

Known keys are checked; any other key is kept (``MotionMeta.extra``: food, grasp, trunk, ...).
"""

from __future__ import annotations

from pydantic import ConfigDict, Field, model_validator

from trunkbot.schema._base import MAX_JOINTS, At, Name, Strict

MAX_RATE_HZ = 10_000.0


class MotionMetaLine(Strict):
    model_config = ConfigDict(strict=True, extra="allow", allow_inf_nan=False, frozen=True)

    joints: int = Field(ge=1, le=MAX_JOINTS, description="joint count N; the header has 2N "
                        "angle columns")
    joint_names: list[Name] | None = Field(None, max_length=MAX_JOINTS, description="N unique "
                                           "names (default j0 ... j(N-1))")
    rate_hz: float | None = Field(None, gt=0, le=MAX_RATE_HZ, description="samples per second "
                                  "(informative; the t_s column is what plays)")
    source: str = Field("", max_length=10_000, description="what made the file")
    fingerprint: str | None = Field(None, max_length=200, description="the trunk's "
                                    "fingerprint; replay refuses a file made for another trunk")
    created: str = Field("", max_length=200, description="UTC, ISO 8601")
    units: dict[Name, Name] | None = Field(None, max_length=100, description='{"t": "s", '
                                           '"angles": "deg"}: the only units read')

    @model_validator(mode="after")
    def _consistent(self) -> MotionMetaLine:
        names = self.joint_names
        if names:
            if len(names) != self.joints:
                raise At("joint_names", f"lists {len(names)} names for {self.joints} joints")
            if len(set(names)) != len(names):
                dup = next(n for n in names if names.count(n) > 1)
                raise At("joint_names", f"'{dup}' is given twice")
            bad = next((n for n in names if any(c in n for c in ',\r\n"')), None)
            if bad is not None:
                raise At("joint_names", f"{bad!r}: a name may not contain , \" or line breaks")
        for key, unit in (("t", "s"), ("angles", "deg")):
            got = (self.units or {}).get(key, unit)
            if got != unit:
                raise At(f"units.{key}", f"'{got}' is not read: a motion file is in {unit}")
        return self
