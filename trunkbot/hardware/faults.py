"""What a servo's error bits mean, in words, with the next step to try.

Two different things can go wrong on a Dynamixel (e-manual, Protocol 2.0 and X-series):

- the *status packet's error byte*: bits 0..6 are an error number about the instruction just
  sent (Access Error: an EEPROM write with torque on, Data Limit Error: a goal beyond the
  position limits, ...); bit 7 (Alert) says the servo has a hardware error latched;
- *Hardware Error Status* (70): the latched hardware errors themselves (Overload, Overheating,
  ...). The servo turns its torque off for the errors selected in Shutdown (63) and keeps them
  until it is rebooted or power-cycled.
"""

from __future__ import annotations

from trunkbot.errors import BusError, NextCommand
from trunkbot.hardware.control_table import HardwareError

ALERT_BIT = 0x80

# Status packet error numbers (error byte & 0x7F), e-manual "Status Packet".
_STATUS_ERRORS: dict[int, tuple[str, str]] = {
    0x01: ("Result Fail", "the servo could not process the instruction"),
    0x02: ("Instruction Error", "undefined instruction, or Action without Reg Write; "
                                "update the firmware if the instruction is new"),
    0x03: ("CRC Error", "the packet was corrupted on the wire; check cabling and termination"),
    0x04: ("Data Range Error", "the value is outside the register's range"),
    0x05: ("Data Length Error", "the data is shorter than the register"),
    0x06: ("Data Limit Error", "the value is beyond the configured limit "
                               "(position, velocity or current limit)"),
    0x07: ("Access Error", "read-only register, or an EEPROM register written while torque "
                           "is on; turn torque off first"),
}

# Hardware Error Status bits: (name as in the e-manual, what to do about it).
HARDWARE_ERRORS: dict[HardwareError, tuple[str, str]] = {
    HardwareError.INPUT_VOLTAGE: (
        "Input Voltage Error", "the supply voltage is outside Min/Max Voltage Limit; "
                               "check the power supply and its cable"),
    HardwareError.OVERHEATING: (
        "Overheating Error", "the servo is above its Temperature Limit; let it cool and "
                             "reduce the load it holds"),
    HardwareError.MOTOR_ENCODER: (
        "Motor Encoder Error", "the servo's encoder failed; the servo may need repair"),
    HardwareError.ELECTRICAL_SHOCK: (
        "Electrical Shock Error", "an electrical shock or too little power; check the power "
                                  "supply's rating and the wiring"),
    HardwareError.OVERLOAD: (
        "Overload Error", "the load stayed above the servo's maximum output; check for a "
                          "blocked joint or lighten the trunk"),
}


def status_error(error_byte: int) -> tuple[str, str] | None:
    """(name, advice) for the error number of a status packet, or None when there is none."""
    number = error_byte & ~ALERT_BIT & 0xFF
    if number == 0:
        return None
    return _STATUS_ERRORS.get(number, (f"error number {number}", "unknown error number"))


def decode_hardware_error(bits: int) -> list[str]:
    """The e-manual names of the bits set in Hardware Error Status (70), lowest bit first."""
    names = [name for flag, (name, _) in HARDWARE_ERRORS.items() if bits & flag]
    unknown = bits & ~sum(HARDWARE_ERRORS) & 0xFF
    if unknown:
        names.append(f"unknown bits 0x{unknown:02X}")
    return names


def hardware_error_advice(bits: int) -> str:
    """What to try for the bits set, in one clause per error."""
    return "; ".join(advice for flag, (_, advice) in HARDWARE_ERRORS.items() if bits & flag)


class ServoFault(BusError):
    """A servo reported a hardware error (or stopped answering) and the policy stops the run.

    ``servo_id``, ``label`` ("joint 3 head") and ``hardware_error`` (the bits of register 70,
    0 when the servo does not answer) say which servo and why.
    """

    def __init__(self, message: str, servo_id: int, label: str, hardware_error: int = 0, *,
                 next_command: NextCommand | None = None) -> None:
        super().__init__(message, next_command=next_command)
        self.servo_id = servo_id
        self.label = label
        self.hardware_error = hardware_error
