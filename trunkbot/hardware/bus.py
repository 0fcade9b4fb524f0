"""The Dynamixel bus of one trunk: every servo transaction, through the unmodified dynamixel-sdk.

``DynamixelBus`` is built in layers, one module each (the vendor part below, the servo-level
policy above it):

- ``port``: the serial port (``WaitingPortHandler``, port failures);
- ``transport``: Protocol 2.0 packets through the SDK, retries and the drain after a lost
  reply (``Transport``, under one lock);
- ``servo_bus``: registers by name, pings, the control cycle's group reads and writes;
- ``commissioning``: the chain survey, broadcast ping, Status Return Level, baud switching;
- ``setup``: verify the chain, configure it, torque on without a jump;
- ``health``: health reads and the hardware-error policy (stop, or reboot and resync);
- ``readings``: the records the bus returns.

Typical use (the controller's loop)::

    bus = DynamixelBus.from_config(cfg, port="/dev/ttyUSB0")
    bus.open()
    bus.verify_chain()        # every configured id answers with its model; Fast Sync Read?
    bus.configure()           # torque off, then return delay, mode, limits, profile, watchdog
    present = bus.torque_on_safely()   # goal := present, then torque on: nothing jumps
    while running:
        bus.write_goals(ticks)         # one Sync Write of all goal positions
        present = bus.read_present()   # one Fast Sync Read (Sync Read on old firmware)
        if health_due:
            bus.read_health()          # errors, temperature, voltage, current/load
    bus.close()               # hold or torque off, as configured
"""

from __future__ import annotations

from typing import Any

from trunkbot.config import TrunkConfig
from trunkbot.errors import BusError
from trunkbot.hardware.health import HealthBus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.hardware.port import WaitingPortHandler
from trunkbot.hardware.readings import BusStats, ChainReport, HealthReading, ServoInfo
from trunkbot.hardware.sdk_types import SdkPort
from trunkbot.hardware.setup import EEPROM_SETTINGS

__all__ = ["EEPROM_SETTINGS", "BusStats", "ChainReport", "DynamixelBus", "HealthReading",
           "ServoInfo", "WaitingPortHandler"]


class DynamixelBus(HealthBus):
    """One serial bus carrying the trunk's servos (see the module docstring for the loop)."""

    @classmethod
    def from_config(cls, cfg: TrunkConfig, port: str | SdkPort | None = None,
                    **overrides: Any) -> DynamixelBus:
        """A bus for ``cfg``; ``port`` overrides ``bus.port``. The position limits written to
        the servos are the tighter of the joint and servo limits (``JointMap``)."""
        chosen = port if port is not None else cfg.bus.port
        if chosen is None:
            raise BusError(f"{cfg.source}: no serial port: give --port DEV (list candidates "
                           f"with 'trunkbot scan') or set bus.port")
        b = cfg.bus
        kwargs: dict[str, Any] = dict(
            return_delay_us=b.return_delay_us, watchdog_ms=b.watchdog_ms,
            profile_velocity=b.profile_velocity, profile_acceleration=b.profile_acceleration,
            limits_ticks=JointMap.from_config(cfg).limits_ticks, retries=b.retries,
            on_hardware_error=b.on_hardware_error, on_close=b.on_close, rate_hz=b.rate_hz)
        baud = overrides.pop("baud", b.baud)
        kwargs.update(overrides)
        return cls(chosen, baud, cfg.servos, **kwargs)

    def __enter__(self) -> DynamixelBus:
        self.open()
        return self
