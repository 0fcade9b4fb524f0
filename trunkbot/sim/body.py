"""An emulated servo in its body: the other axis of a dual-axis 2X, an object in a gripper.

`BodyServo` is the `EmulatedServo` the chain builds: with no partner and nothing between its
fingers it is exactly an `EmulatedServo`.

- ``partner`` (`trunkbot.sim.dual_axis`): a write to a shared register (Baud Rate, Protocol
  Type) changes both axes; giving one axis the other's ID is a Data Limit Error.
- ``grip`` (`trunkbot.sim.grip`): in current-based position mode the horn stalls on the object
  between the fingers, Moving falls to 0 and Present Current rises to Goal Current.
"""

from __future__ import annotations

from typing import Any

from trunkbot.sim.dual_axis import share_with_partner
from trunkbot.sim.grip import NO_GRIP, Grip
from trunkbot.sim.protocol import ErrorCode
from trunkbot.sim.servo import EmulatedServo
from trunkbot.sim.write_rules import check_value


class BodyServo(EmulatedServo):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.partner: BodyServo | None = None  # the other axis of a 2X body
        self.grip: Grip = NO_GRIP  # what lies between a gripper's fingers
        super().__init__(*args, **kwargs)

    def write(self, address: int, data: bytes) -> int:
        error = super().write(address, data)
        if not error and self.partner is not None:
            share_with_partner(self, address, len(data))
        return error

    def _check_one(self, reg: Any, value: int, new: dict[str, int]) -> int:
        if reg.name == "ID" and self.partner is not None and value == self.partner.id:
            return ErrorCode.DATA_LIMIT  # the e-manual: both axes of a 2X with one ID
        return check_value(self, reg, value, new)  # EmulatedServo's (without its frame)

    def _integrate(self, dt: float) -> None:
        super()._integrate(dt)
        if self.grip is not NO_GRIP and dt > 0 and self.torque_on:
            self.grip.after_move(self, float(self._raw("Goal Position")))

    def _moving(self) -> bool:
        return not self.grip.gripping and super()._moving()

    def _refresh_present(self) -> None:
        super()._refresh_present()
        if self.grip.gripping and self.spec.has("Present Current"):
            self.set("Present Current", self.grip.current(self))
