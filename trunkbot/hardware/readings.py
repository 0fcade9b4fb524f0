"""What the bus reports: its counters, a servo's identity, the chain survey, a servo's health.

Plain frozen records, no behaviour beyond ``ok``: the commands print them and turn them into
JSON, the controller reads them.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class BusStats:
    """Counters since ``open()``. ``bytes_per_cycle`` is the budget's figure for one cycle."""

    cycles: int = 0  # successful read_present calls
    writes: int = 0  # Sync Writes of goals sent
    retries: int = 0  # transactions repeated after a lost or corrupt reply
    timeouts: int = 0  # no status packet
    crc_errors: int = 0  # corrupt status packet, or the servo saw a corrupt instruction
    clipped_goals: int = 0  # goal values the bus had to clip to the position limits
    reboots: int = 0
    fast_read_fallbacks: int = 0  # Fast Sync Read given up for Sync Read
    stale_replies: int = 0  # late status packets of an earlier request, recognised and dropped
    drained_bytes: int = 0  # bytes discarded from the line after a lost or bad reply
    bytes_per_cycle: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class ServoInfo:
    """What a servo says about itself: its Model Number (0) and Firmware Version (6)."""

    id: int
    model_number: int
    model_name: str | None  # None: a model trunkbot does not know
    firmware: int | None = None


@dataclass(frozen=True)
class ChainReport:
    """The configured chain against what answers; ``problems`` holds one line per issue."""

    port: str
    baud: int
    found: dict[int, ServoInfo]
    missing: tuple[int, ...]
    wrong_model: tuple[tuple[int, str, ServoInfo], ...]  # (id, configured model, found)
    fast_sync_read: bool
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass(frozen=True)
class HealthReading:
    """One servo's health. ``current_a`` is None for servos without a current sensor
    (XL430: ``load_pct`` instead, percent of maximum torque)."""

    id: int
    joint: int
    role: str
    hardware_error: int  # bits of Hardware Error Status (70), ct.HardwareError
    errors: tuple[str, ...]  # e-manual names of those bits
    temperature_c: float
    voltage_v: float
    current_a: float | None
    load_pct: float | None
    rebooted: bool = False  # the policy rebooted and resynced this servo just now

    @property
    def ok(self) -> bool:
        return self.hardware_error == 0
