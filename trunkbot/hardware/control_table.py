"""Control tables of the Dynamixel X-series models the trunk uses, as plain data.

The real bus (``trunkbot.hardware.bus``) and the emulator (``trunkbot.sim``) read every address,
size, range and default from here, so there is exactly one description of each servo.
Register names are the ROBOTIS e-manual's, letter for letter ("Goal Position",
"Present Current", "Secondary(Shadow) ID").

Stable API (others depend on it; extend, do not rename):

- ``Register``      one control-table item: ``name, address, size, access ("R"|"RW"),
                    area ("EEPROM"|"RAM"), default, min, max, signed, unit, limits, allowed``.
- ``ModelSpec``     one servo model: ``name, model_number, registers, firmware_default,
                    fast_read_min_firmware, stall_torque_nm, stall_current_a, rated_voltage_v,
                    no_load_speed_rpm, velocity_unit_rpm, current_unit_ma, table_size,
                    mass_kg, input_voltage_v, standby_current_a, axes, shared_registers,
                    emanual``
                    with ``spec.register(name)``, ``spec.at(address)``, ``spec.has(name)``,
                    ``spec.supports_fast_read(firmware)``.
- ``MODELS``        ``dict[str, ModelSpec]`` keyed by model name, e.g. ``MODELS["XL430-W250"]``.
- ``model(name)``, ``model_by_number(number)``, ``register(model_or_name, register_name)``.
- ``BAUD_RATES``    Baud Rate (8) register value -> bits per second;
                    ``baud_to_value(bps)``, ``value_to_baud(value)``.
- ``HardwareError`` bits of Hardware Error Status (70) and Shutdown (63).
- ``OperatingMode`` values of Operating Mode (11).
- Units: ``TICKS_PER_TURN``, ``CENTER_TICK``, ``VELOCITY_UNIT_RPM``, ``ACCELERATION_UNIT_RPM2``,
  ``RETURN_DELAY_UNIT_S``, ``BUS_WATCHDOG_UNIT_S``, ``VOLTAGE_UNIT_V``.

Dual-axis models (2XL430-W250, 2XC430-W250) are one body with two ids, each axis with its own
control table; ``mass_kg`` is the whole body, ``mass_per_axis_kg`` what one id adds.

Values checked against the ROBOTIS e-manual pages of each model (``spec.emanual``; control
tables of the current firmware; the old Acceleration Limit (40) of early X430 firmware is
not listed).
"""

from __future__ import annotations

import enum
import functools
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

__all__ = [
    "ACCELERATION_UNIT_RPM2",
    "BAUD_RATES",
    "BUS_WATCHDOG_UNIT_S",
    "CENTER_TICK",
    "MODELS",
    "RETURN_DELAY_UNIT_S",
    "TICKS_PER_TURN",
    "VELOCITY_UNIT_RPM",
    "VOLTAGE_UNIT_V",
    "HardwareError",
    "ModelSpec",
    "OperatingMode",
    "Register",
    "baud_to_value",
    "model",
    "model_by_number",
    "register",
    "value_to_baud",
]

TICKS_PER_TURN = 4096
CENTER_TICK = 2048  # 0 rad in trunkbot's convention (DESIGN.md)
VELOCITY_UNIT_RPM = 0.229  # Present/Goal/Profile Velocity, Velocity Limit, Moving Threshold
ACCELERATION_UNIT_RPM2 = 214.577  # Profile Acceleration in the velocity-based profile
RETURN_DELAY_UNIT_S = 2e-6  # Return Delay Time (9): 2 µs per unit
BUS_WATCHDOG_UNIT_S = 0.020  # Bus Watchdog (98): 20 ms per unit
VOLTAGE_UNIT_V = 0.1  # voltage limits and Present Input Voltage

# Baud Rate (8) register value -> bps (X-series, Protocol 2.0). X330 models stop at 6 (4 Mbps).
BAUD_RATES: dict[int, int] = {
    0: 9_600,
    1: 57_600,
    2: 115_200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}


def baud_to_value(bps: int) -> int:
    """Baud Rate (8) register value for ``bps``; ValueError when no X-series value matches."""
    for value, rate in BAUD_RATES.items():
        if rate == bps:
            return value
    raise ValueError(
        f"{bps} bps is not an X-series baud rate (choose one of "
        f"{', '.join(str(r) for r in BAUD_RATES.values())})"
    )


def value_to_baud(value: int) -> int:
    """Bits per second for a Baud Rate (8) register value."""
    try:
        return BAUD_RATES[value]
    except KeyError:
        raise ValueError(f"Baud Rate value {value} is not defined (0..7)") from None


class HardwareError(enum.IntFlag):
    """Bits of Hardware Error Status (70); Shutdown (63) uses the same bits."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    MOTOR_ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


class OperatingMode(enum.IntEnum):
    """Values of Operating Mode (11)."""

    CURRENT = 0
    VELOCITY = 1
    POSITION = 3
    EXTENDED_POSITION = 4
    CURRENT_BASED_POSITION = 5
    PWM = 16


@dataclass(frozen=True)
class Register:
    """One item of a control table, as the e-manual lists it.

    ``min``/``max`` are the fixed range (a write outside it is a Data Range Error).
    ``limits`` names the registers that bound a goal at run time, e.g.
    ``("Min Position Limit", "Max Position Limit")``; a leading ``-`` negates the value
    (``("-Velocity Limit", "Velocity Limit")``). A goal outside them is a Data Limit Error.
    ``allowed`` lists the only legal values when the range has holes (Operating Mode).
    ``default`` is the factory value (``None`` where the e-manual gives "-").
    """

    name: str
    address: int
    size: int
    access: str  # "R" or "RW"
    area: str  # "EEPROM" or "RAM"
    default: int | None = None
    min: int | None = None
    max: int | None = None
    signed: bool = False
    unit: str = ""
    limits: tuple[str, str] | None = None
    allowed: tuple[int, ...] | None = None

    @property
    def writable(self) -> bool:
        return self.access == "RW"

    @property
    def end(self) -> int:
        """First address after this register."""
        return self.address + self.size

    def decode(self, raw: bytes) -> int:
        """Integer value of this register's little-endian bytes."""
        return int.from_bytes(raw, "little", signed=self.signed)

    @functools.cached_property
    def layout(self) -> struct.Struct:
        """The register as one `struct` item: ``layout.unpack_from(memory, address)[0]`` is
        ``decode`` of its bytes in a control table's memory, without slicing a copy (the
        emulator reads registers tens of thousands of times a second)."""
        code = {1: "b", 2: "h", 4: "i"}[self.size]
        return struct.Struct("<" + (code if self.signed else code.upper()))

    def encode(self, value: int) -> bytes:
        """Little-endian bytes of ``value`` (two's complement when signed)."""
        return int(value).to_bytes(self.size, "little", signed=self.signed and value < 0)


@dataclass(frozen=True)
class ModelSpec:
    """One Dynamixel model: identity, physical figures and its control table."""

    name: str
    model_number: int
    registers: tuple[Register, ...]
    firmware_default: int
    fast_read_min_firmware: int  # Fast Sync/Bulk Read: X430/540 from v45, X330 from v46
    stall_torque_nm: float  # at rated_voltage_v
    stall_current_a: float
    rated_voltage_v: float
    no_load_speed_rpm: float
    velocity_unit_rpm: float = VELOCITY_UNIT_RPM
    current_unit_ma: float | None = None  # None: no current sensor (Present Load in 0.1 %)
    table_size: int = 662  # bytes of addressable table (last address + 1)
    mass_kg: float = 0.0  # e-manual "Weight" of the whole body (both axes of a dual-axis one)
    input_voltage_v: tuple[float, float] = (0.0, 0.0)  # e-manual "Input Voltage" (min, max)
    standby_current_a: float = 0.0
    axes: int = 1  # 2: a dual-axis body (2XL430/2XC430), two ids with one control table each
    shared_registers: tuple[str, ...] = ()  # written on one axis, changed on both
    emanual: str = ""  # the e-manual page every figure of this model comes from
    _by_name: dict[str, Register] = field(default_factory=dict, compare=False, repr=False)
    _by_address: dict[int, Register] = field(default_factory=dict, compare=False, repr=False)
    _by_byte: dict[int, Register] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for reg in self.registers:
            self._by_name[reg.name] = reg
            self._by_address[reg.address] = reg
            for addr in range(reg.address, reg.end):
                self._by_byte[addr] = reg

    def register(self, name: str) -> Register:
        """The register called ``name`` (the e-manual's name); KeyError names the model."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"{self.name} has no register {name!r}") from None

    def has(self, name: str) -> bool:
        return name in self._by_name

    def at(self, address: int) -> Register | None:
        """The register that starts at ``address``, or None."""
        return self._by_address.get(address)

    def containing(self, address: int) -> Register | None:
        """The register whose bytes include ``address``, or None (reserved byte)."""
        return self._by_byte.get(address)

    def supports_fast_read(self, firmware: int) -> bool:
        return firmware >= self.fast_read_min_firmware

    @property
    def has_current_sensor(self) -> bool:
        return self.current_unit_ma is not None

    @property
    def mass_per_axis_kg(self) -> float:
        """The mass one configured servo (one id) adds: half the body of a dual-axis one."""
        return self.mass_kg / self.axes

    @property
    def family(self) -> str:
        """"X330", "X430" or "X540" (the size; 2XL430 and 2XC430 are X430s)."""
        digits = self.name.split("-")[0].lstrip("2")[2:]
        return f"X{digits}"


def _reg(name: str, address: int, size: int, access: str, default: int | None = None,
         lo: int | None = None, hi: int | None = None, signed: bool = False, unit: str = "",
         limits: tuple[str, str] | None = None,
         allowed: Iterable[int] | None = None) -> Register:
    area = "EEPROM" if address < 64 else "RAM"
    return Register(name, address, size, access, area, default, lo, hi, signed, unit, limits,
                    tuple(allowed) if allowed is not None else None)


@dataclass(frozen=True)
class _Figures:
    """The per-model numbers that differ inside the X-series family."""

    baud_max: int
    drive_mode_max: int
    protocol_range: tuple[int, int]
    temperature_limit: int
    voltage_range: tuple[int, int]  # (min, max) in 0.1 V; defaults: max=hi, min=lo
    current_limit: int | None
    velocity_limit: int
    velocity_limit_max: int
    gains: tuple[int, int, int, int, int]  # Velocity I, Velocity P, Position D, I, P
    shutdown: int
    operating_modes: tuple[int, ...]
    pwm_slope: bool
    indirect_count: int  # 56 on X430, 20 on X330
    external_ports: bool = False  # X540: External Port Mode 1..3 (56..58), Data 1..3 (152..)


def _x_series(f: _Figures) -> tuple[Register, ...]:
    """The X-series control table (Protocol 2.0) with the figures of one model."""
    v_lo, v_hi = f.voltage_range
    vel_i, vel_p, pos_d, pos_i, pos_p = f.gains
    regs: list[Register] = [
        _reg("Model Number", 0, 2, "R"),
        _reg("Model Information", 2, 4, "R", 0),
        _reg("Firmware Version", 6, 1, "R"),
        _reg("ID", 7, 1, "RW", 1, 0, 252),
        _reg("Baud Rate", 8, 1, "RW", 1, 0, f.baud_max),
        _reg("Return Delay Time", 9, 1, "RW", 250, 0, 254, unit="2 us"),
        _reg("Drive Mode", 10, 1, "RW", 0, 0, f.drive_mode_max),
        _reg("Operating Mode", 11, 1, "RW", 3, 0, 16, allowed=f.operating_modes),
        _reg("Secondary(Shadow) ID", 12, 1, "RW", 255, 0, 255),
        _reg("Protocol Type", 13, 1, "RW", 2, *f.protocol_range),
        _reg("Homing Offset", 20, 4, "RW", 0, -1_044_479, 1_044_479, True, "pulse"),
        _reg("Moving Threshold", 24, 4, "RW", 10, 0, 1023, unit="0.229 rpm"),
        _reg("Temperature Limit", 31, 1, "RW", f.temperature_limit, 0, 100, unit="degC"),
        _reg("Max Voltage Limit", 32, 2, "RW", v_hi, v_lo, v_hi, unit="0.1 V"),
        _reg("Min Voltage Limit", 34, 2, "RW", v_lo, v_lo, v_hi, unit="0.1 V"),
        _reg("PWM Limit", 36, 2, "RW", 885, 0, 885, unit="0.113 %"),
    ]
    if f.current_limit is not None:
        regs.append(_reg("Current Limit", 38, 2, "RW", f.current_limit, 0, f.current_limit))
    regs += [
        _reg("Velocity Limit", 44, 4, "RW", f.velocity_limit, 0, f.velocity_limit_max,
             unit="0.229 rpm"),
        _reg("Max Position Limit", 48, 4, "RW", 4095, 0, 4095, unit="pulse"),
        _reg("Min Position Limit", 52, 4, "RW", 0, 0, 4095, unit="pulse"),
        _reg("Startup Configuration", 60, 1, "RW", 0, 0, 3),
    ]
    if f.external_ports:
        regs += [_reg(f"External Port Mode {n}", 55 + n, 1, "RW", 3, 0, 3) for n in (1, 2, 3)]
        regs += [_reg(f"External Port Data {n}", 150 + 2 * n, 2, "RW", 0, 0, 65535)
                 for n in (1, 2, 3)]
    if f.pwm_slope:
        regs.append(_reg("PWM Slope", 62, 1, "RW", 140, 1, 255, unit="1.977 mV/ms"))
    regs += [
        _reg("Shutdown", 63, 1, "RW", f.shutdown, 0, 255),
        _reg("Torque Enable", 64, 1, "RW", 0, 0, 1),
        _reg("LED", 65, 1, "RW", 0, 0, 1),
        _reg("Status Return Level", 68, 1, "RW", 2, 0, 2),
        _reg("Registered Instruction", 69, 1, "R", 0),
        _reg("Hardware Error Status", 70, 1, "R", 0),
        _reg("Velocity I Gain", 76, 2, "RW", vel_i, 0, 16383),
        _reg("Velocity P Gain", 78, 2, "RW", vel_p, 0, 16383),
        _reg("Position D Gain", 80, 2, "RW", pos_d, 0, 16383),
        _reg("Position I Gain", 82, 2, "RW", pos_i, 0, 16383),
        _reg("Position P Gain", 84, 2, "RW", pos_p, 0, 16383),
        _reg("Feedforward 2nd Gain", 88, 2, "RW", 0, 0, 16383),
        _reg("Feedforward 1st Gain", 90, 2, "RW", 0, 0, 16383),
        # 1..127 arms the watchdog, 0 disarms it and clears the error; the servo itself
        # writes -1 when it expires (so the register is signed).
        _reg("Bus Watchdog", 98, 1, "RW", 0, 0, 127, True, "20 ms"),
        _reg("Goal PWM", 100, 2, "RW", None, -885, 885, True, "0.113 %",
             limits=("-PWM Limit", "PWM Limit")),
    ]
    if f.current_limit is not None:
        regs.append(_reg("Goal Current", 102, 2, "RW", None, -f.current_limit,
                         f.current_limit, True, limits=("-Current Limit", "Current Limit")))
    regs += [
        _reg("Goal Velocity", 104, 4, "RW", None, -f.velocity_limit_max,
             f.velocity_limit_max, True, "0.229 rpm",
             limits=("-Velocity Limit", "Velocity Limit")),
        # 0..32767 in the velocity-based profile, 0..32737 ms in the time-based one.
        _reg("Profile Acceleration", 108, 4, "RW", 0, 0, 32767, unit="214.577 rpm^2"),
        _reg("Profile Velocity", 112, 4, "RW", 0, 0, 32767, unit="0.229 rpm"),
        # Position Control Mode: Min..Max Position Limit; Extended Position Control Mode:
        # -1,048,575..1,048,575 (the emulator applies the mode-dependent bound).
        _reg("Goal Position", 116, 4, "RW", None, -1_048_575, 1_048_575, True, "pulse",
             limits=("Min Position Limit", "Max Position Limit")),
        _reg("Realtime Tick", 120, 2, "R", None, 0, 32767, unit="ms"),
        _reg("Moving", 122, 1, "R", 0, 0, 1),
        _reg("Moving Status", 123, 1, "R", 0),
        _reg("Present PWM", 124, 2, "R", None, signed=True, unit="0.113 %"),
    ]
    if f.current_limit is not None:
        regs.append(_reg("Present Current", 126, 2, "R", None, signed=True))
    else:
        regs.append(_reg("Present Load", 126, 2, "R", None, -1000, 1000, True, "0.1 %"))
    regs += [
        _reg("Present Velocity", 128, 4, "R", None, signed=True, unit="0.229 rpm"),
        _reg("Present Position", 132, 4, "R", None, signed=True, unit="pulse"),
        _reg("Velocity Trajectory", 136, 4, "R", None, signed=True, unit="0.229 rpm"),
        _reg("Position Trajectory", 140, 4, "R", None, signed=True, unit="pulse"),
        _reg("Present Input Voltage", 144, 2, "R", None, unit="0.1 V"),
        _reg("Present Temperature", 146, 1, "R", None, unit="degC"),
        _reg("Backup Ready", 147, 1, "R", 0, 0, 1),
    ]
    regs += _indirect(f.indirect_count)
    return tuple(sorted(regs, key=lambda r: r.address))


def _indirect(count: int) -> list[Register]:
    """Indirect Address n / Indirect Data n: X430 has 56 pairs in two blocks, X330 has 20."""
    regs: list[Register] = []
    if count == 56:
        blocks = [(1, 28, 168, 224), (29, 56, 578, 634)]
        top = 661
    else:
        blocks = [(1, count, 168, 168 + 2 * count)]
        top = 168 + 3 * count - 1
    for first, last, addr_base, data_base in blocks:
        for n in range(first, last + 1):
            k = n - first
            data_addr = data_base + k
            regs.append(_reg(f"Indirect Address {n}", addr_base + 2 * k, 2, "RW", data_addr,
                             64, top))
            regs.append(_reg(f"Indirect Data {n}", data_addr, 1, "RW", 0, 0, 255))
    return regs


_X430_MODES = (0, 1, 3, 4, 5, 16)
_XL430_MODES = (1, 3, 4, 16)  # no current sensor: no current modes

_XL430_W250 = _Figures(
    baud_max=7, drive_mode_max=13, protocol_range=(1, 2), temperature_limit=72,
    voltage_range=(60, 140), current_limit=None, velocity_limit=265, velocity_limit_max=1023,
    gains=(1000, 100, 4000, 0, 640), shutdown=52, operating_modes=_XL430_MODES,
    pwm_slope=False, indirect_count=56,
)
_XM430_W350 = _Figures(
    baud_max=7, drive_mode_max=13, protocol_range=(1, 2), temperature_limit=80,
    voltage_range=(95, 160), current_limit=1193, velocity_limit=200, velocity_limit_max=1023,
    gains=(1920, 100, 0, 0, 800), shutdown=52, operating_modes=_X430_MODES,
    pwm_slope=False, indirect_count=56,
)
_XM430_W210 = replace(_XM430_W350, velocity_limit=330)
_XL330_M288 = _Figures(
    baud_max=6, drive_mode_max=5, protocol_range=(2, 22), temperature_limit=70,
    voltage_range=(31, 70), current_limit=1750, velocity_limit=445, velocity_limit_max=2047,
    gains=(1600, 180, 0, 0, 400), shutdown=53, operating_modes=_X430_MODES,
    pwm_slope=True, indirect_count=20,
)
_XM540_W150 = replace(_XM430_W350, drive_mode_max=5, current_limit=2047, velocity_limit=230,
                      external_ports=True)
_XM540_W270 = replace(_XM540_W150, velocity_limit=128)
_2XL430_W250 = replace(_XL430_W250, drive_mode_max=5, velocity_limit=250,
                       gains=(1800, 100, 2000, 0, 640))
_2XC430_W250 = replace(_XL430_W250, drive_mode_max=5, temperature_limit=80,
                       voltage_range=(60, 160), velocity_limit=275,
                       gains=(1920, 100, 0, 0, 700))
_XC330_M288 = replace(
    _XL330_M288, current_limit=2352, velocity_limit=350, gains=(1600, 50, 500, 0, 1100),
    shutdown=52,
)


def _voltage_defaults(regs: tuple[Register, ...], v_max: int, v_min: int) -> tuple[Register, ...]:
    """X330's factory Min Voltage Limit (35) sits inside its range (31..70), not at its edge."""
    out = []
    for r in regs:
        if r.name == "Max Voltage Limit":
            r = replace(r, default=v_max)
        elif r.name == "Min Voltage Limit":
            r = replace(r, default=v_min)
        out.append(r)
    return tuple(out)


def _spec(name: str, number: int, fig: _Figures, **kw: object) -> ModelSpec:
    regs = _x_series(fig)
    if fig.baud_max == 6:  # X330
        regs = _voltage_defaults(regs, 70, 35)
    regs = tuple(replace(r, default=number) if r.name == "Model Number" else r for r in regs)
    size = max(r.end for r in regs)
    return ModelSpec(name=name, model_number=number, registers=regs, table_size=size,
                     **kw)  # type: ignore[arg-type]


_EMANUAL = "https://emanual.robotis.com/docs/en/dxl/x/"
_SHARED_2X = ("Baud Rate", "Protocol Type")  # the 2X e-manual: one of each for both axes

# Physical figures: the e-manual's Specifications table of each model (page in ``emanual``):
# Weight, Stall Torque and its current at the recommended ("rated") input voltage, No Load
# Speed at that voltage, Input Voltage range and Standby Current.
MODELS: dict[str, ModelSpec] = {
    spec.name: spec
    for spec in (
        _spec("XL430-W250", 1060, _XL430_W250, firmware_default=46, fast_read_min_firmware=45,
              stall_torque_nm=1.4, stall_current_a=1.3, rated_voltage_v=11.1,
              no_load_speed_rpm=57.0, current_unit_ma=None, mass_kg=0.0572,
              input_voltage_v=(6.5, 12.0), standby_current_a=0.052,
              emanual=_EMANUAL + "xl430-w250/"),
        _spec("2XL430-W250", 1090, _2XL430_W250, firmware_default=46, fast_read_min_firmware=45,
              stall_torque_nm=1.4, stall_current_a=1.3, rated_voltage_v=11.1,
              no_load_speed_rpm=57.0, current_unit_ma=None, mass_kg=0.0982,
              input_voltage_v=(6.5, 12.0), standby_current_a=0.052, axes=2,
              shared_registers=_SHARED_2X, emanual=_EMANUAL + "2xl430-w250/"),
        _spec("2XC430-W250", 1160, _2XC430_W250, firmware_default=46, fast_read_min_firmware=45,
              stall_torque_nm=1.8, stall_current_a=1.4, rated_voltage_v=12.0,
              no_load_speed_rpm=64.0, current_unit_ma=None, mass_kg=0.102,
              input_voltage_v=(6.5, 14.8), standby_current_a=0.052, axes=2,
              shared_registers=_SHARED_2X, emanual=_EMANUAL + "2xc430-w250/"),
        _spec("XM430-W350", 1020, _XM430_W350, firmware_default=46, fast_read_min_firmware=45,
              stall_torque_nm=4.1, stall_current_a=2.3, rated_voltage_v=12.0,
              no_load_speed_rpm=46.0, current_unit_ma=2.69, mass_kg=0.082,
              input_voltage_v=(10.0, 14.8), standby_current_a=0.040,
              emanual=_EMANUAL + "xm430-w350/"),
        _spec("XM430-W210", 1030, _XM430_W210, firmware_default=46, fast_read_min_firmware=45,
              stall_torque_nm=3.0, stall_current_a=2.3, rated_voltage_v=12.0,
              no_load_speed_rpm=77.0, current_unit_ma=2.69, mass_kg=0.082,
              input_voltage_v=(10.0, 14.8), standby_current_a=0.040,
              emanual=_EMANUAL + "xm430-w210/"),
        _spec("XM540-W150", 1130, _XM540_W150, firmware_default=46, fast_read_min_firmware=45,
              stall_torque_nm=7.3, stall_current_a=4.4, rated_voltage_v=12.0,
              no_load_speed_rpm=53.0, current_unit_ma=2.69, mass_kg=0.165,
              input_voltage_v=(10.0, 14.8), standby_current_a=0.040,
              emanual=_EMANUAL + "xm540-w150/"),
        _spec("XM540-W270", 1120, _XM540_W270, firmware_default=46, fast_read_min_firmware=45,
              stall_torque_nm=10.6, stall_current_a=4.4, rated_voltage_v=12.0,
              no_load_speed_rpm=30.0, current_unit_ma=2.69, mass_kg=0.165,
              input_voltage_v=(10.0, 14.8), standby_current_a=0.040,
              emanual=_EMANUAL + "xm540-w270/"),
        _spec("XL330-M288", 1200, _XL330_M288, firmware_default=47, fast_read_min_firmware=46,
              stall_torque_nm=0.52, stall_current_a=1.47, rated_voltage_v=5.0,
              no_load_speed_rpm=103.0, current_unit_ma=1.0, mass_kg=0.018,
              input_voltage_v=(3.7, 6.0), standby_current_a=0.017,
              emanual=_EMANUAL + "xl330-m288/"),
        _spec("XC330-M288", 1240, _XC330_M288, firmware_default=47, fast_read_min_firmware=46,
              stall_torque_nm=0.93, stall_current_a=1.80, rated_voltage_v=5.0,
              no_load_speed_rpm=81.0, current_unit_ma=1.0, mass_kg=0.023,
              input_voltage_v=(3.7, 6.0), standby_current_a=0.017,
              emanual=_EMANUAL + "xc330-m288/"),
    )
}


def model(name: str) -> ModelSpec:
    """The model called ``name`` (e.g. "XL430-W250"; a trailing "-T"/"-R" is accepted)."""
    key = name.strip().upper()
    for suffix in ("-T", "-R"):
        if key not in MODELS and key.endswith(suffix):
            key = key[: -len(suffix)]
    try:
        return MODELS[key]
    except KeyError:
        raise KeyError(
            f"unknown Dynamixel model {name!r} (known: {', '.join(MODELS)})"
        ) from None


def model_by_number(number: int) -> ModelSpec:
    """The model whose Model Number (0) is ``number`` (what PING returns)."""
    for spec in MODELS.values():
        if spec.model_number == number:
            return spec
    raise KeyError(f"no known Dynamixel model has model number {number}")


def model_name(number: int) -> str | None:
    """The name of the model whose Model Number is ``number``; None for an unknown model."""
    try:
        return model_by_number(number).name
    except KeyError:
        return None


def register(model_or_name: ModelSpec | str, name: str) -> Register:
    """``register("XL430-W250", "Goal Position")`` -> its Register (address 116, size 4)."""
    spec = model(model_or_name) if isinstance(model_or_name, str) else model_or_name
    return spec.register(name)
