"""The Present* registers of an X-series control table as one packed block.

Every X-series model keeps Realtime Tick .. Present Temperature (addresses 120..146) side by
side; the emulator rewrites them before every read, and packing them with one `struct` call
instead of eleven register writes is most of what a read costs the emulator.
"""

from __future__ import annotations

import itertools
import struct
from dataclasses import dataclass

from trunkbot.hardware.control_table import ModelSpec

_CODES = {(1, False): "B", (1, True): "b", (2, False): "H", (2, True): "h",
          (4, False): "I", (4, True): "i"}


@dataclass(frozen=True)
class PresentBlock:
    """Where the block starts and how it packs: ``pack_into(memory, tick, moving, status,
    pwm, load, velocity, position, velocity_trajectory, position_trajectory, voltage,
    temperature)``; "load" is Present Current on models with a current sensor, Present Load
    (0.1 %) on the others."""

    start: int
    layout: struct.Struct

    def pack_into(self, memory: bytearray, *values: int) -> None:
        self.layout.pack_into(memory, self.start, *values)


def present_block(spec: ModelSpec) -> PresentBlock:
    """The block of ``spec``; ValueError if its table keeps these registers elsewhere."""
    load = "Present Current" if spec.has_current_sensor else "Present Load"
    names = ("Realtime Tick", "Moving", "Moving Status", "Present PWM", load,
             "Present Velocity", "Present Position", "Velocity Trajectory",
             "Position Trajectory", "Present Input Voltage", "Present Temperature")
    regs = [spec.register(n) for n in names]
    if any(b.address != a.end for a, b in itertools.pairwise(regs)) or any(
            (r.size, r.signed) not in _CODES for r in regs):
        raise ValueError(f"{spec.name}: its Present* registers are not side by side as on the "
                         f"X-series; the emulator cannot serve it")
    return PresentBlock(regs[0].address,
                        struct.Struct("<" + "".join(_CODES[(r.size, r.signed)] for r in regs)))


@dataclass(frozen=True)
class RegisterSnapshot:
    """Several registers of a table read with one `struct` call: ``read(memory)`` gives their
    values in the order they were named (the gaps between them are skipped)."""

    start: int
    layout: struct.Struct
    order: tuple[int, ...]  # for each name, its index among the registers sorted by address

    def read(self, memory: bytearray) -> list[int]:
        values = self.layout.unpack_from(memory, self.start)
        return [values[i] for i in self.order]


def register_snapshot(spec: ModelSpec, names: tuple[str, ...]) -> RegisterSnapshot:
    regs = sorted((spec.register(n) for n in names), key=lambda r: r.address)
    if any(b.address < a.end for a, b in itertools.pairwise(regs)):
        raise ValueError(f"{spec.name}: overlapping registers in {names}")
    fmt, at = "<", regs[0].address
    for r in regs:
        fmt += "x" * (r.address - at) + _CODES[(r.size, r.signed)]
        at = r.end
    by_name = [r.name for r in regs]
    return RegisterSnapshot(regs[0].address, struct.Struct(fmt),
                            tuple(by_name.index(n) for n in names))
