"""Where a WRITE lands in an X-series control table: the registers it covers, and the
registers a goal's limits are read from (the e-manual's Access and Data Length rules)."""

from __future__ import annotations

import functools

from trunkbot.hardware.control_table import ModelSpec, Register
from trunkbot.sim.protocol import ErrorCode


def registers_covering(spec: ModelSpec, address: int, length: int
                       ) -> tuple[list[Register], int]:
    """(the registers ``length`` bytes at ``address`` cover, error code): Access Error outside
    the table or on a reserved byte, Data Length Error on part of a multi-byte item."""
    if length < 1 or address < 0 or address + length > spec.table_size:
        return [], ErrorCode.ACCESS
    regs: list[Register] = []
    addr = address
    end = address + length
    while addr < end:
        reg = spec.containing(addr)
        if reg is None:
            return [], ErrorCode.ACCESS  # a reserved byte: not a defined address
        if reg.address < address or reg.end > end:
            return [], ErrorCode.DATA_LENGTH  # part of a multi-byte item
        regs.append(reg)
        addr = reg.end
    return regs, ErrorCode.NONE


@functools.cache
def limit_names(limits: tuple[str, str]) -> tuple[tuple[str, bool], tuple[str, bool]]:
    """`Register.limits` read: for the lower and the upper bound, (the register, whether its
    value is negated)."""
    lo, hi = limits
    return (lo.lstrip("-"), lo.startswith("-")), (hi.lstrip("-"), hi.startswith("-"))
