"""Where a WRITE lands in an X-series control table and whether its values pass: the registers
it covers (the e-manual's Access and Data Length rules), what else it reaches, and the checks
of each value (Access, Data Range, Data Limit, Result Fail) in the e-manual's order."""

from __future__ import annotations

import functools
from typing import Any

from trunkbot.hardware.control_table import ModelSpec, OperatingMode, Register
from trunkbot.sim.protocol import ErrorCode

GOAL_REGISTERS = ("Goal PWM", "Goal Current", "Goal Velocity", "Goal Position")
_GOAL_REGISTERS = frozenset(GOAL_REGISTERS)
EXTENDED_POSITION_RANGE = 1_048_575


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


def write_plan(servo: Any, address: int, end: int) -> tuple[int | None, bool, bool, bool]:
    """What a write of bytes ``address``..``end`` reaches on ``servo`` (an `EmulatedServo`)
    besides memory, a function of its model's table only: where Goal Position starts in the
    data (None: not all of it), whether it touches Homing Offset, whether it reaches an
    Indirect Data byte, and whether it is plain: none of those nor Torque Enable or Operating
    Mode, whose changes the servo acts on after the write."""
    goal, offset = servo._goal_position, servo._homing_offset
    goal_at = goal.address - address if goal.address >= address and goal.end <= end else None
    homing = address < offset.end and end > offset.address
    indirect = bool(servo._indirect) and servo._indirect_lo < end and address <= servo._indirect_hi
    acted_on = (servo._at.torque_enable, servo._at.operating_mode)
    plain = not (homing or indirect or any(address <= a < end for a in acted_on))
    return goal_at, homing, indirect, plain


def check_value(servo: Any, reg: Register, value: int, new: dict[str, int]) -> int:
    """The error a write of ``value`` into ``reg`` of ``servo`` gets (0: none); ``new``: the
    values of every register the same write sets (limits may come from those)."""
    # in the e-manual's order; the cheap tests first within each (this runs for every goal)
    if reg.access != "RW":
        return ErrorCode.ACCESS
    mem, at = servo.memory, servo._at
    if reg.area == "EEPROM" and mem[at.torque_enable] == 1:
        return ErrorCode.ACCESS
    name = reg.name
    if name in _GOAL_REGISTERS and servo._bus_watchdog[0](mem, servo._bus_watchdog[1])[0] == -1:
        return ErrorCode.DATA_RANGE
    if reg.allowed is not None and value not in reg.allowed:
        return ErrorCode.DATA_RANGE
    if value == -1 and name == "Bus Watchdog":
        return ErrorCode.DATA_RANGE
    if value == 1 and name == "Torque Enable" and mem[at.hardware_error]:
        return ErrorCode.RESULT_FAIL  # shut down: only REBOOT re-arms the motor
    if name == "Goal Position":
        if not -EXTENDED_POSITION_RANGE <= value <= EXTENDED_POSITION_RANGE:
            return ErrorCode.DATA_RANGE
        mode = new["Operating Mode"] if "Operating Mode" in new else mem[at.operating_mode]
        if mode != OperatingMode.POSITION:
            return ErrorCode.NONE  # extended/current-based/other modes: no position limits
    elif reg.min is not None and reg.max is not None and not reg.min <= value <= reg.max:
        return ErrorCode.DATA_RANGE
    if reg.limits is not None:
        (lo_name, lo_negated), (hi_name, hi_negated) = limit_names(reg.limits)
        lo = new[lo_name] if lo_name in new else servo._raw(lo_name)
        hi = new[hi_name] if hi_name in new else servo._raw(hi_name)
        if not (-lo if lo_negated else lo) <= value <= (-hi if hi_negated else hi):
            return ErrorCode.DATA_LIMIT
    return ErrorCode.NONE
