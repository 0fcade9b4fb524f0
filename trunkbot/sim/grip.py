"""What holds an emulated servo's horn (`BodyServo.grip`): an object in a gripper, a jam.

`Grip` is nothing (``NO_GRIP``, every servo's default): the fingers close all the way.
`GripObject` is an object they stall on; `trunkbot.sim.gripper` places it. `Jam` is a gear
train that no longer turns (the fault ``jam:ID``): the horn stays where it was, whatever it is
told, and the motor pushes against it.
"""

from __future__ import annotations

from typing import Any

from trunkbot.hardware.control_table import OperatingMode


class Grip:
    """Nothing between the fingers."""

    gripping = False
    jammed = False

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


class Jam(Grip):
    """The servo's gear train is jammed at ``at_ticks``: in the kinematic model the horn stays
    there (Moving 0) and the motor pushes at its limit — Goal Current in current-based
    position mode, its stall current otherwise. Under physics the plant pins the joint
    at its angle after every step, and the servo's own loop pushes as it would
    (``servo.plant``)."""

    jammed = True

    def __init__(self, at_ticks: float) -> None:
        self.at = float(at_ticks)
        self.gripping = False

    def after_move(self, servo: Any, target: float) -> None:
        if servo.plant is not None:  # physics: the joint is held, the profile runs on
            return
        servo._pos, servo._vel, servo._acc = self.at, 0.0, 0.0
        self.gripping = abs(target - self.at) > 1.0  # pushing against the jam

    def current(self, servo: Any) -> int:
        sign = 1 if servo._raw("Goal Position") > self.at else -1
        if servo.memory[11] == OperatingMode.CURRENT_BASED_POSITION:
            return servo.get("Goal Current") * sign
        unit = servo.spec.current_unit_ma or 1.0
        return round(servo.spec.stall_current_a * 1000 / unit) * sign
