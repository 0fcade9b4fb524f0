"""The ``gripper:`` section of a trunk config: a gripper servo at the tip (`GripperConfig`).

Split from `trunkbot.config` (which re-exports `GripperConfig`); errors name the file and
key like every config error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class GripperConfig:
    """A gripper servo at the tip (P_N), run in current-based position mode (Operating Mode 5).

    ``open_deg``/``closed_deg`` are the servo's angles (0 at tick 2048) with the fingers open
    (``opening_m`` apart) and touching; the gap is taken as linear in the angle between them.
    ``goal_current_ma`` (Goal Current) sets the grip force: the servo stops pushing at it.
    ``mass_kg`` (servo and fingers) is carried at the tip by the load model.
    """

    id: int
    model: str
    open_deg: float
    closed_deg: float
    goal_current_ma: float
    opening_m: float = 0.06
    mass_kg: float = 0.03
    settle_s: float = 2.0  # longest wait for the fingers to stop at a close or an open

    @property
    def open_rad(self) -> float:
        return math.radians(self.open_deg)

    @property
    def closed_rad(self) -> float:
        return math.radians(self.closed_deg)

    def angle_for_width_rad(self, width_m: float) -> float:
        """The angle (rad) at which the fingers are ``width_m`` apart."""
        frac = min(1.0, max(0.0, width_m / self.opening_m))
        return self.closed_rad + frac * (self.open_rad - self.closed_rad)

    def width_at_rad(self, angle_rad: float) -> float:
        """The finger gap (m) at servo angle ``angle_rad``."""
        span = self.open_rad - self.closed_rad
        frac = (angle_rad - self.closed_rad) / span if span else 0.0
        return self.opening_m * min(1.0, max(0.0, frac))



def parse_gripper(c: Any, raw: Any, servos: tuple[Any, ...]) -> GripperConfig | None:
    """The ``gripper:`` section (``c``: the config loader's checker, which names the file and
    key in every error), or None when absent."""
    if raw is None:
        return None
    g = c.mapping(raw, "gripper", {"id", "model", "open_deg", "closed_deg", "goal_current_ma",
                                   "opening_m", "mass_kg", "settle_s"},
                  {"id", "open_deg", "closed_deg", "goal_current_ma"})
    gid = c.integer(g["id"], "gripper.id", lo=0, hi=252)
    for s in servos:
        if s.id == gid:
            raise c.fail("gripper.id", f"{gid} is also joint {s.joint}'s {s.role} servo: give "
                                       f"the gripper an id of its own")
    model = c.string(g.get("model", "XL330-M288"), "gripper.model")
    try:
        from trunkbot.hardware.control_table import model as servo_model

        spec = servo_model(model)
    except KeyError as exc:
        raise c.fail("gripper.model", str(exc).strip("'\"")) from None
    if not spec.has("Goal Current"):
        raise c.fail("gripper.model", f"{model} has no current control (Goal Current); use a "
                                      f"model with current-based position mode, e.g. XL330-M288")
    open_deg = c.number(g["open_deg"], "gripper.open_deg", lo=-180, hi=180)
    closed_deg = c.number(g["closed_deg"], "gripper.closed_deg", lo=-180, hi=180)
    if open_deg == closed_deg:
        raise c.fail("gripper", "open_deg and closed_deg are the same angle")
    limit_ma = spec.register("Current Limit").default * (spec.current_unit_ma or 1.0)
    return GripperConfig(
        id=gid, model=spec.name, open_deg=open_deg, closed_deg=closed_deg,
        goal_current_ma=c.number(g["goal_current_ma"], "gripper.goal_current_ma",
                                 positive=True, hi=round(limit_ma, 1)),
        opening_m=c.number(g.get("opening_m", 0.06), "gripper.opening_m", positive=True,
                           hi=0.5),
        mass_kg=c.number(g.get("mass_kg", 0.03), "gripper.mass_kg", lo=0.0, hi=5.0),
        settle_s=c.number(g.get("settle_s", 2.0), "gripper.settle_s", positive=True, hi=30),
    )
