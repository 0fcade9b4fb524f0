"""The calibration file ``trunkbot calibrate`` writes (and a trunk config's ``calibration:``
names): each servo's offset, optionally its measured range. Ids must be unique."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from trunkbot.schema._base import MAX_JOINTS, At, Name, Strict


class CalibratedServo(Strict):
    id: int = Field(ge=0, le=252, description="Dynamixel id; one of the config's servos")
    joint: int = Field(None, ge=0, lt=MAX_JOINTS, description="checked against the config")
    role: Literal["head", "pitch"] = Field(None, description="checked against the config")
    offset_ticks: int = Field(ge=-4095, le=4095, description="present position with the trunk "
                              "straight, minus 2048")
    min_ticks: int = Field(None, ge=0, le=4095, description="measured range (with max_ticks)")
    max_ticks: int = Field(None, ge=0, le=4095, description="measured range (with min_ticks)")

    @model_validator(mode="after")
    def _range(self) -> CalibratedServo:
        if (self.min_ticks is None) != (self.max_ticks is None):
            raise At("", "give both min_ticks and max_ticks, or neither")
        if self.min_ticks is not None and self.min_ticks >= self.max_ticks:
            raise At("", f"min_ticks {self.min_ticks} >= max_ticks {self.max_ticks}")
        return self


class CalibratedGripper(Strict):
    id: int = Field(ge=0, le=252, description="the config's gripper.id")
    open_deg: float = Field(ge=-180, le=180, description="servo angle with the fingers open")
    closed_deg: float = Field(ge=-180, le=180, description="servo angle with the fingers "
                              "touching")

    @model_validator(mode="after")
    def _apart(self) -> CalibratedGripper:
        if abs(self.open_deg - self.closed_deg) < 1.0:
            raise At("", "open_deg and closed_deg are the same angle: calibrate the gripper "
                         "again, closing and then opening its fingers")
        return self


class CalibrationFile(Strict):
    trunk: Name = Field(None, description="the trunk's name (informative)")
    servos: list[CalibratedServo] = Field(max_length=253, description="one entry per servo; "
                                          "a servo not listed keeps its config values")
    gripper: CalibratedGripper | None = Field(None, description="the tip gripper's taught "
                                              "angles; without it the config's are kept")

    @model_validator(mode="after")
    def _unique(self) -> CalibrationFile:
        seen: dict[int, int] = {}
        for k, s in enumerate(self.servos):
            if s.id in seen:
                raise At(f"servos[{k}].id", f"servo {s.id} is listed twice (also "
                                            f"servos[{seen[s.id]}]); run 'trunkbot calibrate' "
                                            f"again")
            seen[s.id] = k
        return self
