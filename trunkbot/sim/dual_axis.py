"""Dual-axis bodies (2XL430-W250, 2XC430-W250): two ids, one body.

Each axis is an `EmulatedServo` with its own control table; ``partner`` links the two. What the
e-manual says of the 2X and this module models: Baud Rate and Protocol Type are one for both
axes (a write to either changes both: ``spec.shared_registers``), and giving one axis the
other's ID is a Data Limit Error (checked by the servo).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def pair_dual_axis(servos: Sequence[Any]) -> None:
    """Join the servos of dual-axis models two by two, in map order, into bodies (a config lists
    a joint's head then its pitch, and both axes of a 2X drive one joint). An odd one out stays
    alone."""
    waiting: dict[str, Any] = {}
    for s in servos:
        if s.spec.axes != 2:
            continue
        other = waiting.pop(s.spec.name, None)
        if other is None:
            waiting[s.spec.name] = s
        else:
            other.partner, s.partner = s, other


def share_with_partner(servo: Any, address: int, length: int) -> None:
    """After a write of ``length`` bytes at ``address``: copy the shared registers it covered
    to the other axis (nothing for a servo without one)."""
    if servo.partner is None:
        return
    for name in servo.spec.shared_registers:
        reg = servo.spec.register(name)
        if address <= reg.address and reg.end <= address + length:
            servo.partner.memory[reg.address: reg.end] = servo.memory[reg.address: reg.end]
