"""What lies between an emulated gripper's fingers (`EmulatedServo.grip`).

`Grip` is nothing (``NO_GRIP``, every servo's default): the fingers close all the way.
`GripObject` is an object they stall on; `trunkbot.sim.gripper` places it.
"""

from __future__ import annotations

from typing import Any

from trunkbot.hardware.control_table import OperatingMode


class Grip:
    """Nothing between the fingers."""

    gripping = False

    def after_move(self, servo: Any, target: float) -> None:
        """Called by the servo after each motion step toward ``target`` (ticks)."""

    def current(self, servo: Any) -> int:
        return 0


NO_GRIP = Grip()


class GripObject(Grip):
    """An object between an emulated gripper's fingers. In current-based position mode the
    horn, moving in the ``closing`` direction (+1: increasing ticks), stops at ``stop_ticks``
    where the fingers meet it and pushes with Goal Current: Moving falls to 0, Present Current
    rises to Goal Current. Without one the fingers close all the way."""

    def __init__(self, stop_ticks: float, closing: int) -> None:
        self.stop = float(stop_ticks)
        self.closing = int(closing)
        self.gripping = False

    def after_move(self, servo: Any, target: float) -> None:
        """Called by the servo after each motion step toward ``target`` (ticks)."""
        self.gripping = False
        if servo.memory[11] != OperatingMode.CURRENT_BASED_POSITION:
            return
        sign = self.closing
        if (target - self.stop) * sign > 0 and (servo._pos - self.stop) * sign >= 0:
            servo._pos, servo._vel, servo._acc = self.stop, 0.0, 0.0
            self.gripping = True

    def current(self, servo: Any) -> int:
        """Present Current (its units) while stalled on the object: Goal Current, signed."""
        return servo.get("Goal Current") * self.closing
