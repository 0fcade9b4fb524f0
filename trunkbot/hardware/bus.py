"""The Dynamixel bus of one trunk: every servo transaction, through the unmodified dynamixel-sdk.

Public methods speak in servos, ticks and SI units; the SDK calls live in one place (the
"SDK calls" section below) and every one of them runs under one lock, with a bounded number of
retries for a lost or corrupt status packet. Register addresses come from
``trunkbot.hardware.control_table``, never from literals here.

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

What the SDK (4.1) does that shapes this module:

- Group reads drop each servo's error byte, so hardware errors are read from Hardware Error
  Status (70) itself (``read_health``), never inferred from the alert bit of a group read.
- ``PortHandler.is_using`` is a plain flag, not a lock: ``self._lock`` is the lock.
- ``txPacket`` does not byte-stuff outgoing packets. Nothing we send needs it: goals are
  clipped to 0..4095 (bytes ``lo, hi<=0x0F, 0, 0``) and ids stay below 0xFD, so ``FF FF FD``
  cannot occur in a Sync Write; single writes are checked (``_check_unstuffed``).
- The packet timeout assumes a 16 ms latency timer, so a lost reply costs ~35 ms.
- Its CRC-16 and its stuffing check are Python loops over every byte; the bus uses
  ``packet_handler.PacketHandler``, the SDK's handler with a C CRC (crcmod).
"""

from __future__ import annotations

import contextlib
import select
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import serial
from dynamixel_sdk import (
    BROADCAST_ID,
    COMM_PORT_BUSY,
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    COMM_TX_FAIL,
    INST_PING,
    INST_READ,
    INST_REBOOT,
    INST_WRITE,
    MAX_ID,
    GroupSyncRead,
    PortHandler,
)
from dynamixel_sdk import port_handler as sdk_port_handler

from trunkbot.config import ServoSpec, TrunkConfig
from trunkbot.errors import BusError, PortFailure
from trunkbot.hardware import control_table as ct
from trunkbot.hardware.budget import BusBudget, cycle_budget
from trunkbot.hardware.faults import (
    ALERT_BIT,
    ServoFault,
    decode_hardware_error,
    hardware_error_advice,
    status_error,
)
from trunkbot.hardware.latency import latency_warning, read_latency_timer_ms
from trunkbot.hardware.packet_handler import PacketHandler

# What configure() keeps in the EEPROM; the rest it sets in RAM at every start.
EEPROM_SETTINGS = ("Return Delay Time", "Drive Mode", "Homing Offset", "Operating Mode",
                   "Min Position Limit", "Max Position Limit")
CRC_ERROR_NUMBER = 0x03  # status error "CRC Error": the servo got a corrupt instruction
POSITION_CONTROL = int(ct.OperatingMode.POSITION)
REBOOT_WAIT_S = 2.0  # how long a rebooted servo may take to answer again
# After a lost reply, the line is drained until LATE_REPLY_MARGIN x the latest lateness seen
# since open() has passed since the request (at most DRAIN_CAP_WINDOWS reply windows): a
# starved host or a slow adapter that was late once will be late again.
LATE_REPLY_MARGIN = 3.0
DRAIN_CAP_WINDOWS = 8
# _transact's result for a status packet of the right id but the wrong length: a late reply
# to an earlier request (not one of the SDK's COMM_* codes, which are 0 and negative > -3002)
STALE_REPLY = -9001

try:  # an adapter pulled out mid-run fails in tcflush/tcdrain with termios.error (not OSError)
    import termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError,
                                                    termios.error)
except ImportError:  # Windows
    PORT_ERRORS = (serial.SerialException, OSError)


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


class WaitingPortHandler(PortHandler):
    """The SDK's PortHandler, waiting in the kernel instead of spinning for a reply.

    The SDK's receive loop calls ``readPort`` until the status packet is complete; on an
    empty port the stock one returns at once, so the loop spins a whole CPU for the entire
    wire time of the reply. This one first waits (``select``, at most ``WAIT_S``) for a byte
    to arrive, so the host CPU is free while the bus is busy. Where the port has no file
    descriptor (Windows), it reads like the stock PortHandler.

    The packet timeout is the SDK's formula (bytes x byte time + 2 x latency timer + 2 ms)
    with the adapter's real latency timer when it is known, instead of the SDK's fixed
    16 ms: with the timer at 1 ms a lost status packet costs ~4 ms, not ~34 ms.
    """

    WAIT_S = 0.001

    def __init__(self, port_name: str, latency_timer_ms: float | None = None) -> None:
        super().__init__(port_name)
        self.latency_timer_ms = latency_timer_ms  # None: the SDK's LATENCY_TIMER (16 ms)

    def setPacketTimeout(self, packet_length: int) -> None:
        latency = (sdk_port_handler.LATENCY_TIMER if self.latency_timer_ms is None
                   else self.latency_timer_ms)
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + latency * 2.0 + 2.0

    def readPort(self, length: int) -> bytes:
        ser = self.ser
        fd = getattr(ser, "fd", None)
        if fd is not None and not ser.in_waiting:
            select.select([fd], [], [], self.WAIT_S)
        return ser.read(length)


def _id_ranges(ids: Sequence[int]) -> str:
    """[1, 2, 3, 7, 9, 10] -> "1-3, 7, 9-10"."""
    parts: list[str] = []
    ordered = sorted(ids)
    start = prev = ordered[0]
    for i in [*ordered[1:], None]:
        if i is not None and i == prev + 1:
            prev = i
            continue
        parts.append(str(start) if start == prev else f"{start}-{prev}")
        if i is not None:
            start = prev = i
    return ", ".join(parts)


class _NoReply(Exception):
    """Internal: a transaction failed every try; the caller names the servo."""

    def __init__(self, result: int) -> None:
        super().__init__(result)
        self.result = result


@dataclass
class _Group:
    """A Sync Read of one register block for the whole chain."""

    sdk: Any  # GroupSyncRead
    address: int
    size: int


class DynamixelBus:
    """One serial bus carrying the trunk's servos (see the module docstring for the loop).

    ``port`` is a device path (``/dev/ttyUSB0``, ``COM3``, a pseudo-terminal) or an SDK
    ``PortHandler`` instance (e.g. the emulator's in-process port). ``servos`` are in
    ``TrunkConfig.servos`` order; every tick array this class takes or returns is ``(2N,)`` in
    that order. ``limits_ticks`` ``(2N, 2)`` are written into Min/Max Position Limit; by
    default each servo's ``min_ticks``/``max_ticks``.
    """

    def __init__(self, port: str | PortHandler, baud: int, servos: Sequence[ServoSpec], *,
                 return_delay_us: int = 0, watchdog_ms: int = 0, profile_velocity: int = 0,
                 profile_acceleration: int = 0, limits_ticks: np.ndarray | None = None,
                 retries: int = 2, on_hardware_error: str = "stop", on_close: str = "hold",
                 fast_sync_read: bool | None = None, max_reboots: int = 3,
                 rate_hz: float | None = None) -> None:
        if on_hardware_error not in ("stop", "reboot"):
            raise ValueError(f"on_hardware_error must be stop or reboot, not {on_hardware_error}")
        if on_close not in ("hold", "torque_off"):
            raise ValueError(f"on_close must be hold or torque_off, not {on_close}")
        self.servos = tuple(servos)
        self.ids = np.array([s.id for s in self.servos], dtype=np.int64)
        self._id_list = [int(i) for i in self.ids]
        self._blank = dict.fromkeys(self._id_list, b"")
        self.baud = int(baud)
        self.return_delay_us = int(return_delay_us)
        self.watchdog_ms = int(watchdog_ms)
        self.profile_velocity = int(profile_velocity)
        self.profile_acceleration = int(profile_acceleration)
        self.retries = int(retries)
        self.on_hardware_error = on_hardware_error
        self.on_close = on_close
        self.max_reboots = max_reboots
        self.rate_hz = rate_hz  # the control rate, to warn when the bus cannot carry it
        if limits_ticks is None:
            limits_ticks = np.array([[s.min_ticks, s.max_ticks] for s in self.servos])
        self.limits_ticks = np.asarray(limits_ticks, dtype=np.int64).reshape(-1, 2)
        if self.limits_ticks.shape[0] != len(self.servos):
            raise ValueError("limits_ticks must have one row per servo")

        if isinstance(port, str):
            self.port_name = port
            self._port: Any = None
        else:
            self.port_name = str(port.getPortName())
            self._port = port
        self._ph: Any = PacketHandler()  # the SDK's, with a C CRC (packet_handler)
        self._lock = threading.Lock()
        self._open = False
        self._torque_enabled = False
        self._forced_fast = fast_sync_read
        self.fast_sync_read = bool(fast_sync_read)  # until verify_chain() has looked
        self.stats = BusStats()
        self.warnings: list[str] = []
        self.latency_ms: int | None = None
        self.alerts: set[int] = set()  # ids whose status packets carried the alert bit
        self._reboot_count: dict[int, int] = {}
        self._health_step = 0
        self._health_cache: dict[str, np.ndarray] | None = None
        # A dry run's chain is emulated and its pseudo-terminal is gone once the run ends:
        # advice then names the command to run on the real trunk, not the pty.
        self.emulated = False
        self._drain_needed = False  # a reply was lost: late bytes may still come
        # The latest a late reply has been seen to arrive after its request (ms): the line
        # is only trusted again once LATE_REPLY_MARGIN times that has passed since a request.
        self.late_reply_ms = 0.0

        try:
            self._specs = {s.id: ct.model(s.model) for s in self.servos}
        except KeyError as exc:
            raise BusError(f"{exc.args[0]}: fix the servo's model in the config") from None
        self._labels = {s.id: f"servo {s.id} (joint {s.joint} {s.role})" for s in self.servos}
        # An empty servo list is a commissioning bus (scan, assign-id): single-servo access
        # by id only, no group reads.
        self._goal = self._common_register("Goal Position")
        self._present = self._common_register("Present Position")

    @classmethod
    def from_config(cls, cfg: TrunkConfig, port: str | PortHandler | None = None,
                    **overrides: Any) -> DynamixelBus:
        """A bus for ``cfg``; ``port`` overrides ``bus.port``. The position limits written to
        the servos are the tighter of the joint and servo limits (``JointMap``)."""
        from trunkbot.hardware.joint_map import JointMap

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

    # ------------------------------------------------------------------ naming

    def label(self, servo_id: int) -> str:
        """"servo 7 (joint 3 head)" for configured ids, "servo 7" otherwise."""
        return self._labels.get(servo_id, f"servo {servo_id}")

    def add_servo(self, sid: int, model: str, label: str) -> None:
        """A servo outside the trunk's chain on the same bus (the tip gripper): its model's
        table for `read_register`/`write_register`, its name in messages. It takes no part in
        the group reads and goal writes of the chain."""
        self._specs[sid] = ct.model(model)
        self._labels[sid] = f"servo {sid} ({label})"

    def _spec_of(self, sid: int) -> ct.ModelSpec:
        """The servo's model, or the XL430-W250 table for an id outside the config (the
        registers commissioning uses sit at the same address on every X-series model)."""
        return self._specs.get(sid) or ct.model("XL430-W250")

    def _common_register(self, name: str) -> ct.Register:
        """A register every model of the chain has at the same address (for group access)."""
        if not self._specs:
            return ct.register("XL430-W250", name)
        regs = {(r.address, r.size) for r in (spec.register(name) for spec in
                                              self._specs.values())}
        if len(regs) != 1:
            raise BusError(f"'{name}' sits at different addresses in this chain's models: "
                           f"group reads need one address; use one model family")
        return next(iter(self._specs.values())).register(name)

    def _load_register(self, spec: ct.ModelSpec) -> ct.Register:
        return spec.register("Present Current" if spec.has_current_sensor else "Present Load")

    # ------------------------------------------------------------------ open / close

    def open(self) -> None:
        """Open the port at the configured baud; read the USB latency timer (Linux)."""
        if self._open:
            return
        if self._port is None:
            self._port = WaitingPortHandler(self.port_name)
        try:
            opened = self._port.setBaudRate(self.baud)
        except serial.SerialException as exc:
            raise BusError(self._open_failure(exc)) from None
        except OSError as exc:
            raise BusError(self._open_failure(exc)) from None
        if not opened:
            raise BusError(f"{self.port_name}: dynamixel-sdk cannot set {self.baud} baud on "
                           f"this port; choose another bus.baud (1000000, 2000000, 3000000, "
                           f"4000000)")
        self._open = True
        self._make_groups()
        self.latency_ms = read_latency_timer_ms(self.port_name)
        if self.latency_ms is not None and isinstance(self._port, WaitingPortHandler):
            self._port.latency_timer_ms = float(self.latency_ms)
        warning = latency_warning(self.port_name)
        if warning:
            self.warnings.append(warning)
        if self._id_list:
            self.stats.bytes_per_cycle = self.budget().bytes_per_cycle

    def _open_failure(self, exc: Exception) -> str:
        errno = getattr(exc, "errno", None)
        text = str(exc)
        if errno == 2 or "No such file" in text or "FileNotFound" in text:
            return (f"{self.port_name}: no such serial port; plug in the adapter, or list "
                    f"ports with 'trunkbot scan'")
        if errno == 13 or "Permission denied" in text or "Access is denied" in text:
            return (f"{self.port_name}: permission denied; add yourself to the dialout group "
                    f"('sudo usermod -aG dialout $USER', then log in again)")
        if errno in (21, 25) or "Inappropriate ioctl" in text or "Is a directory" in text:
            return (f"{self.port_name}: is not a serial port (a file or another device); "
                    f"give the adapter's port: 'trunkbot scan' lists the serial ports")
        if errno == 16 or "busy" in text.lower():
            return (f"{self.port_name}: the port is busy; close the other program using it "
                    f"(another trunkbot, Dynamixel Wizard)")
        return f"{self.port_name}: cannot open the serial port ({text}); check the adapter"

    def close(self, hold: bool | None = None) -> None:
        """Leave the servos holding (``hold=True``) or limp, then close the port.

        ``hold=None`` follows ``on_close``. Best effort: close() never raises for a servo that
        does not answer any more.
        """
        if not self._open:
            return
        if hold is None:
            hold = self.on_close == "hold"
        if not hold:
            for sid in self._id_list:
                with contextlib.suppress(BusError):
                    self.write_register(sid, "Torque Enable", 0, tries=1)
            self._torque_enabled = False
        with self._lock:
            with contextlib.suppress(*PORT_ERRORS, AttributeError):
                self._port.closePort()
            self._port.is_using = False
        self._open = False

    def __enter__(self) -> DynamixelBus:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._open

    @property
    def torque_enabled(self) -> bool:
        return self._torque_enabled

    def budget(self, fast_sync_read: bool | None = None) -> BusBudget:
        """The bus budget for this chain, baud, return delay and the measured latency timer."""
        fast = self.fast_sync_read if fast_sync_read is None else fast_sync_read
        return cycle_budget(len(self.servos), self.baud, self.return_delay_us,
                            float(self.latency_ms or 0), fast)

    # ------------------------------------------------------------------ SDK calls
    # Every packet goes out through one of the _sdk_* methods below, each run by _transact
    # under the lock; each returns (value, result, error). Outside this section the SDK is
    # only asked to open, close and re-baud the port and for its CRC and error texts.

    def _make_groups(self) -> None:
        if not self._id_list:
            return
        # The Sync Write's parameters, one row per servo: its id, then its Goal Position
        # little-endian. write_goals fills the goal bytes in place: one numpy copy a cycle
        # instead of the SDK GroupSyncWrite's dict of 40 entries and its rebuilt list.
        self._goal_params = np.zeros((len(self._id_list), 1 + self._goal.size), np.uint8)
        self._goal_params[:, 0] = self._id_list
        self._g_present = self._sync_read_group(self._present.address, self._present.size)
        self._g_goal = self._sync_read_group(self._goal.address, self._goal.size)
        first = next(iter(self._specs.values()))
        err = first.register("Hardware Error Status")
        load = self._load_register(first)
        volt = first.register("Present Input Voltage")
        temp = first.register("Present Temperature")
        self._g_error = self._sync_read_group(err.address, err.size)
        self._g_load = self._sync_read_group(load.address, load.size)
        self._g_volt_temp = self._sync_read_group(volt.address, temp.end - volt.address)
        torque = first.register("Torque Enable")
        self._g_torque = self._sync_read_group(torque.address, torque.size)

    def _sync_read_group(self, address: int, size: int) -> _Group:
        group = GroupSyncRead(self._port, self._ph, address, size)
        for sid in self._id_list:
            group.addParam(sid)
        return _Group(group, address, size)

    # Single-servo transactions go through the SDK's txRxPacket (what its ping, readTxRx and
    # writeTxRx call) so the reply's length can be checked: the SDK checks only the id, and a
    # late reply of the same servo to an earlier request (another register, another length)
    # would otherwise be taken as this one's answer.

    def _txrx_checked(self, txpacket: list[int], params: int) -> tuple[list[int], int, int]:
        rx, result, error = self._ph.txRxPacket(self._port, txpacket)
        if result != COMM_SUCCESS:
            return [], result, error
        length = rx[5] | rx[6] << 8  # instruction + error + params + CRC
        if length != params + 4 and not (length == 4 and error & 0x7F):
            return [], STALE_REPLY, 0  # (an error status may come without its data)
        return rx[9:9 + params], result, error

    def _sdk_ping(self, sid: int) -> tuple[int, int, int]:
        tx = [0] * 10
        tx[4], tx[5], tx[6], tx[7] = sid, 3, 0, INST_PING
        params, result, error = self._txrx_checked(tx, 3)
        number = params[0] | params[1] << 8 if len(params) == 3 else 0
        return number, result, error

    def _sdk_read(self, sid: int, address: int, size: int) -> tuple[list[int], int, int]:
        tx = [0] * 14
        tx[4], tx[5], tx[6], tx[7] = sid, 7, 0, INST_READ
        tx[8:12] = [address & 0xFF, address >> 8, size & 0xFF, size >> 8]
        return self._txrx_checked(tx, size)

    @staticmethod
    def _write_packet(sid: int, address: int, data: list[int]) -> list[int]:
        """A WRITE instruction packet as the SDK builds it (header and CRC filled on send)."""
        n = len(data)
        tx = [0] * (n + 12)
        tx[4], tx[5], tx[6], tx[7] = sid, (n + 5) & 0xFF, (n + 5) >> 8, INST_WRITE
        tx[8:10] = [address & 0xFF, address >> 8]
        tx[10:10 + n] = list(data)
        return tx

    def _sdk_write(self, sid: int, address: int, data: list[int]) -> tuple[None, int, int]:
        _, result, error = self._txrx_checked(self._write_packet(sid, address, data), 0)
        return None, result, error

    def _sdk_write_no_reply(self, sid: int, address: int, data: list[int]
                            ) -> tuple[None, int, int]:
        """A WRITE sent without waiting for its status packet (a servo whose Status Return
        Level is below 2 sends none)."""
        result = self._ph.txPacket(self._port, self._write_packet(sid, address, data))
        self._port.is_using = False
        return None, result, 0

    def _drain(self, patient: bool) -> None:
        """After a lost, corrupt or stale reply: discard what still arrives until the line
        has been quiet for one reply window (2 x latency timer + 2 ms, the SDK's margin) and,
        when ``patient``, ``LATE_REPLY_MARGIN`` x the latest lateness seen has passed since the
        last request, so a late status packet cannot be read as the answer to the next request.

        Protocol 2.0 has no sequence numbers: a late reply of the same servo and length is
        told from a fresh one only by when it comes, so every byte that arrives here teaches
        the bus how late this line's replies can be. Only single-register transactions wait
        for that: a late reply there could be another register's value. The control cycle's
        group reads do not (a late one is the same registers a cycle old, and a long wait
        would starve the servos' Bus Watchdog).
        """
        port = self._port
        latency = getattr(port, "latency_timer_ms", None)
        if latency is None:
            latency = self.latency_ms if self.latency_ms is not None else \
                sdk_port_handler.LATENCY_TIMER
        quiet_ms = 2.0 * float(latency) + 2.0
        virtual = bool(getattr(getattr(port, "clock", None), "virtual", False))
        sent = float(getattr(port, "packet_start_time", 0.0))  # when the last request left
        start = last = port.getCurrentTime()
        cap = DRAIN_CAP_WINDOWS * quiet_ms
        longest = cap if patient else 4 * quiet_ms  # the control cycle cannot wait long
        while True:
            data = port.readPort(4096)
            now = port.getCurrentTime()
            if data:
                self.stats.drained_bytes += len(data)
                last = now
                if 0.0 < now - sent < cap:
                    self.late_reply_ms = max(self.late_reply_ms, now - sent)
            trusted = min(LATE_REPLY_MARGIN * self.late_reply_ms, cap) if patient else 0.0
            if (now - last >= quiet_ms and now - sent >= trusted) or now - start >= longest:
                break
            if not data and not virtual and not isinstance(port, WaitingPortHandler):
                time.sleep(0.0005)  # a stock PortHandler returns at once: do not spin
        self._drain_needed = False

    def _sdk_reboot(self, sid: int) -> tuple[None, int, int]:
        tx = [0] * 10
        tx[4], tx[5], tx[6], tx[7] = sid, 3, 0, INST_REBOOT
        _, result, error = self._txrx_checked(tx, 0)
        return None, result, error

    def _sdk_broadcast_ping_raw(self) -> tuple[bytes, int, int]:
        """A broadcast PING sent by the SDK, and every byte heard in the SDK's own window
        (``broadcastPing`` would fold servos sharing an id into one)."""
        packet = [0] * 10
        packet[4], packet[5], packet[6], packet[7] = BROADCAST_ID, 3, 0, INST_PING
        result = self._ph.txPacket(self._port, packet)
        if result != COMM_SUCCESS:
            self._port.is_using = False
            return b"", result, 0
        per_byte_ms = 10_000.0 / self.baud
        self._port.setPacketTimeoutMillis(14 * MAX_ID * per_byte_ms + 3.0 * MAX_ID + 16.0)
        data = bytearray()
        while not self._port.isPacketTimeout():
            data += bytes(self._port.readPort(4096))
            time.sleep(0.002)  # nothing to gain from spinning: the window is fixed
        data += bytes(self._port.readPort(4096))
        self._port.is_using = False
        return bytes(data), COMM_SUCCESS, 0

    def _sdk_sync_write_goals(self) -> tuple[None, int, int]:
        params = self._goal_params.ravel().tolist()
        result = self._ph.syncWriteTxOnly(self._port, self._goal.address, self._goal.size,
                                          params, len(params))
        return None, result, 0

    def _sdk_group_read(self, group: _Group, fast: bool) -> tuple[None, int, int]:
        # Forget the last values first: a reply that leaves a servo out must not leave its
        # old bytes behind looking fresh.
        group.sdk.data_dict.update(self._blank)
        result = group.sdk.fastSyncRead() if fast else group.sdk.txRxPacket()
        return None, result, 0

    def _transact(self, what: str, call: Callable[[], tuple[Any, int, int]],
                  tries: int | None = None, patient: bool = True) -> tuple[Any, int]:
        """Run one SDK call under the lock; retry lost/corrupt replies. -> (value, error byte)

        Raises ``_NoReply`` when every try failed, ``BusError`` when the port itself fails.
        """
        if not self._open:
            raise BusError(f"{self.port_name}: the bus is not open (call open() first)")
        attempts = (self.retries + 1) if tries is None else tries
        result = COMM_RX_TIMEOUT
        for attempt in range(attempts):
            if attempt:
                self.stats.retries += 1
            with self._lock:
                try:
                    if self._drain_needed:
                        self._drain(patient)
                    value, result, error = call()
                except PORT_ERRORS as exc:
                    self._port.is_using = False
                    raise PortFailure(f"{self.port_name}: the serial port failed during {what} "
                                   f"({exc}); check the USB cable, then run 'trunkbot scan'"
                                   ) from None
                except (IndexError, ValueError, TypeError):
                    # The SDK's reply parsers index into the packet: a malformed reply that
                    # passed the CRC check (or a short one) surfaces as an IndexError.
                    self._port.is_using = False
                    value, result, error = None, COMM_RX_CORRUPT, 0
            if result == COMM_SUCCESS:
                if (error & 0x7F) == CRC_ERROR_NUMBER:
                    self.stats.crc_errors += 1  # the servo saw a corrupt instruction: resend
                    result = COMM_RX_CORRUPT
                    continue
                return value, error
            if result in (COMM_RX_TIMEOUT, COMM_RX_CORRUPT, STALE_REPLY):
                self._drain_needed = True  # the reply may still be on its way
            if result == COMM_RX_TIMEOUT:
                self.stats.timeouts += 1
            elif result == COMM_RX_CORRUPT:
                self.stats.crc_errors += 1
            elif result == STALE_REPLY:
                self.stats.stale_replies += 1
            elif result == COMM_PORT_BUSY:
                self._port.is_using = False  # only we use the port, under the lock
            elif result == COMM_TX_FAIL:
                raise BusError(f"{self.port_name}: could not send {what}; check the USB cable, "
                               f"then run 'trunkbot scan'")
            else:
                raise BusError(f"{self.port_name}: {what} failed: "
                               f"{self._ph.getTxRxResult(result)}")
        raise _NoReply(result)

    # ------------------------------------------------------------------ single registers

    def run_hint(self, command: str, flags: str = "") -> str:
        """``'trunkbot check --port /dev/ttyUSB0 --reboot'``: the command that looks at this
        chain, as advice in an error message ("check" or "scan")."""
        if self.emulated:
            return (f"'trunkbot {command} --port DEV{flags}' on the real trunk (this dry run's "
                    f"servos are emulated)")
        return f"'trunkbot {command} --port {self.port_name}{flags}'"

    def _check_status(self, sid: int, error: int, what: str) -> None:
        if error & ALERT_BIT:
            self.alerts.add(sid)  # a hardware error is latched: read_health() says which
        problem = status_error(error)
        if problem is not None:
            name, advice = problem
            raise BusError(f"{self.label(sid)}: {what} was refused with {name}: {advice}")

    def _silent(self, sid: int, what: str, result: int) -> BusError:
        """``what`` names the instruction: "a read of Firmware Version", "REBOOT"."""
        kind = {COMM_RX_TIMEOUT: "no reply", STALE_REPLY: "only late replies"}.get(
            result, "only corrupt replies")
        return ServoFault(
            f"{self.label(sid)}: {kind} to {what} after {self.retries + 1} tries; check its "
            f"cable and power, then run {self.run_hint('check')}", sid,
            self.label(sid))

    def read_register(self, sid: int, name: str, tries: int | None = None) -> int:
        """One register of one servo by its e-manual name (e.g. "Firmware Version")."""
        reg = self._spec_of(sid).register(name)
        what = f"a read of {name}"
        try:
            data, error = self._transact(what, lambda: self._sdk_read(sid, reg.address,
                                                                       reg.size), tries)
        except _NoReply as exc:
            raise self._silent(sid, what, exc.result) from None
        self._check_status(sid, error, what)
        return reg.decode(bytes(data))

    def write_register(self, sid: int, name: str, value: int, tries: int | None = None
                       ) -> None:
        """Write one register of one servo (acknowledged); the servo's refusal is a BusError
        naming the servo and the e-manual's error (Access Error for EEPROM with torque on)."""
        reg = self._spec_of(sid).register(name)
        data = reg.encode(int(value))
        self._check_unstuffed(reg.address, data)
        what = f"a write of {name} = {value}"
        try:
            _, error = self._transact(what, lambda: self._sdk_write(sid, reg.address,
                                                                     list(data)), tries)
        except _NoReply as exc:
            raise self._silent(sid, what, exc.result) from None
        self._check_status(sid, error, what)

    @staticmethod
    def _check_unstuffed(address: int, data: bytes) -> None:
        """The SDK sends packets without byte stuffing: refuse a payload that would need it."""
        payload = address.to_bytes(2, "little") + data
        if b"\xff\xff\xfd" in payload:
            raise ValueError("this write would need byte stuffing, which dynamixel-sdk 4.1 "
                             "does not do")

    def _ensure_register(self, sid: int, name: str, value: int) -> bool:
        """Write ``value`` only if it differs (EEPROM wears); True when it wrote."""
        if self.read_register(sid, name) == value:
            return False
        self.write_register(sid, name, value)
        return True

    # ------------------------------------------------------------------ the chain

    def ping(self, sid: int, tries: int | None = None) -> ServoInfo | None:
        """The servo's model number (PING), or None when it does not answer."""
        try:
            number, error = self._transact(f"a ping of id {sid}", lambda: self._sdk_ping(sid),
                                           tries)
        except _NoReply:
            return None
        if error & ALERT_BIT:
            self.alerts.add(sid)
        try:
            name: str | None = ct.model_by_number(number).name
        except KeyError:
            name = None
        return ServoInfo(id=sid, model_number=number, model_name=name)

    def ping_all(self) -> dict[int, ServoInfo | None]:
        """Ping every configured id: id -> ServoInfo, or None if silent. One retry each, then
        the silent ones once more with every retry, after the others: a host or line busy
        for a moment is not a missing servo."""
        answers = {sid: self.ping(sid, tries=min(2, self.retries + 1)) for sid in self._id_list}
        for sid in [sid for sid, info in answers.items() if info is None]:
            answers[sid] = self.ping(sid)
        return answers

    def survey(self) -> ChainReport:
        """The configured chain against what answers, without raising (``trunkbot check``)."""
        answers = self.ping_all()
        found: dict[int, ServoInfo] = {}
        missing: list[int] = []
        wrong: list[tuple[int, str, ServoInfo]] = []
        problems: list[str] = []
        for spec in self.servos:
            info = answers[spec.id]
            if info is None:
                missing.append(spec.id)
                continue
            self.ensure_status_replies(spec.id)
            firmware = self.read_register(spec.id, "Firmware Version")
            info = ServoInfo(info.id, info.model_number, info.model_name, firmware)
            found[spec.id] = info
            if info.model_number != self._specs[spec.id].model_number:
                wrong.append((spec.id, spec.model, info))
        if len(missing) > 4:
            problems.append(f"missing: {len(missing)} of {len(self.servos)} servos (ids "
                            f"{_id_ranges(missing)})")
        elif missing:
            problems.append("missing: " + ", ".join(self.label(i) for i in missing))
        for sid, expected, info in wrong[:4]:
            problems.append(f"{self.label(sid)} is {info.model_name or 'an unknown model'} "
                            f"(model number {info.model_number}), the config says {expected}")
        if len(wrong) > 4:
            problems.append(f"{len(wrong) - 4} more servos of another model (ids "
                            f"{_id_ranges([sid for sid, _, _ in wrong[4:]])})")
        if self._forced_fast is not None:
            fast = self._forced_fast
        else:
            fast = bool(found) and all(
                self._specs[sid].supports_fast_read(info.firmware or 0)
                for sid, info in found.items())
        return ChainReport(port=self.port_name, baud=self.baud, found=found,
                           missing=tuple(missing), wrong_model=tuple(wrong),
                           fast_sync_read=fast, problems=tuple(problems))

    def ensure_status_replies(self, sid: int) -> None:
        """Status Return Level 2 (the factory value, a RAM item) on a servo that answers a
        ping: below 2 it acknowledges no write (level 1) or no read either (level 0), and
        every later write would look like a cut cable. A note goes to ``warnings``."""
        try:
            level: int | None = self.read_register(sid, "Status Return Level")
        except BusError:
            level = None  # no reply to any try: level 0 (answers only PING), or a bad line
        if level is not None and level >= 2:
            return
        reg = self._spec_of(sid).register("Status Return Level")
        with contextlib.suppress(_NoReply):  # 2 is the factory value: harmless if it was
            self._transact("a write of Status Return Level = 2", lambda: self._sdk_write_no_reply(
                sid, reg.address, list(reg.encode(2))), tries=1)
        try:
            now = self.read_register(sid, "Status Return Level")
        except BusError:
            now = None
        if now != 2:
            if level is None:
                return  # still no reply to a read: not a setting, the caller will see why
            raise ServoFault(f"{self.label(sid)}: answers a ping but its Status Return Level "
                             f"({level}) cannot be set to 2; power-cycle it (2 is the factory "
                             f"value)", sid, self.label(sid))
        said = (f"had Status Return Level {level} (it acknowledged no write)" if level is not None
                else "answered no read until its Status Return Level was set")
        self.warnings.append(f"{self.label(sid)}: {said}; set it to 2, the factory value")

    def verify_chain(self) -> ChainReport:
        """Every configured id answers with its configured model, or one BusError listing
        every missing or wrong servo. Decides Fast Sync Read from the firmware versions."""
        report = self.survey()
        if not report.found:
            raise BusError(
                f"no servo answered on {self.port_name} at {self.baud} baud; check power and "
                f"wiring, or find the servos with {self.run_hint('scan', ' --all-bauds')}")
        if not report.ok:
            raise BusError(f"{self.port_name}: the chain differs from the config: "
                           f"{'; '.join(report.problems)}; fix the wiring or ids "
                           f"({self.run_hint('check')} shows all)")
        self.fast_sync_read = report.fast_sync_read
        if not report.fast_sync_read:
            old = sorted(f"{self.label(i)} v{s.firmware}" for i, s in report.found.items()
                         if not self._specs[i].supports_fast_read(s.firmware or 0))
            self.warnings.append(f"firmware without Fast Sync Read ({', '.join(old[:3])}"
                                 f"{' ...' if len(old) > 3 else ''}): using Sync Read; update "
                                 f"the firmware with Dynamixel Wizard for a faster loop")
        budget = self.budget()
        self.stats.bytes_per_cycle = budget.bytes_per_cycle
        too_fast = budget.warning(self.rate_hz) if self.rate_hz else None
        if too_fast:
            self.warnings.append(too_fast)
        return report

    # ------------------------------------------------------------------ configuration

    def configured_values(self, k: int) -> dict[str, int]:
        """The registers configure() sets on servo ``k`` (position in ``servos``)."""
        lo, hi = (int(v) for v in self.limits_ticks[k])
        return {
            "Return Delay Time": self.return_delay_us // 2,
            "Operating Mode": POSITION_CONTROL,
            # Direction and offset live in the config: the servo must not reverse or shift
            # its own positions (Drive Mode bit 0, Homing Offset); bit 2 = 0 keeps the
            # velocity-based profile that profile_velocity/acceleration are given in.
            "Drive Mode": 0,
            "Homing Offset": 0,
            "Min Position Limit": lo,
            "Max Position Limit": hi,
            "Profile Acceleration": self.profile_acceleration,
            "Profile Velocity": self.profile_velocity,
            "Bus Watchdog": self.watchdog_ms // 20,
        }

    def torque_off(self) -> None:
        """Torque off on every servo (each write acknowledged)."""
        for sid in self._id_list:
            self.write_register(sid, "Torque Enable", 0)
        self._torque_enabled = False

    def _latched_error(self, sid: int) -> str:
        """"servo 9 (joint 4 head): Overload Error latched; <advice>; clear it with ...": what
        a person needs when a latched error refuses torque."""
        clear = f"then clear it with {self.run_hint('check', ' --reboot')} or power-cycle it"
        try:
            bits = self.read_register(sid, "Hardware Error Status", tries=1)
        except BusError:
            return f"{self.label(sid)}: a hardware error is latched; {clear}"
        names = ", ".join(decode_hardware_error(bits)) or "a hardware error"
        return f"{self.label(sid)}: {names} latched; {hardware_error_advice(bits)}; {clear}"

    def use_config_frame(self) -> list[str]:
        """Torque off, then Drive Mode and Homing Offset 0 wherever they are not: Present
        Position is then the horn's own position, the frame the config's offsets and
        directions are in (what configure() also sets). Before calibrate and record read
        positions: a Homing Offset left by Dynamixel Wizard would otherwise end up in the
        calibration or the recording. Returns a note per servo that was changed."""
        self.torque_off()
        notes = []
        for sid in self._id_list:
            was = {name: self.read_register(sid, name) for name in ("Drive Mode",
                                                                    "Homing Offset")}
            changed = {name: v for name, v in was.items() if v != 0}
            for name in changed:
                self.write_register(sid, name, 0)
            if changed:
                what = " and ".join(f"{name} {v}" for name, v in changed.items())
                notes.append(f"{self.label(sid)}: had {what}, now 0 (trunkbot keeps each "
                             f"servo's offset and direction in the config)")
        return notes

    def configure(self) -> int:
        """Torque off, then write what the config says; returns how many EEPROM writes it did.

        EEPROM (only where the value differs): Return Delay Time, Drive Mode and Homing
        Offset (0), Operating Mode (position control), Min/Max Position Limit.
        RAM: Profile Acceleration/Velocity, Bus Watchdog.
        """
        self.torque_off()  # the EEPROM is locked while torque is on
        eeprom_writes = 0
        for k, sid in enumerate(self._id_list):
            values = self.configured_values(k)
            for name in ("Return Delay Time", "Drive Mode", "Homing Offset", "Operating Mode"):
                eeprom_writes += self._ensure_register(sid, name, values[name])
            eeprom_writes += self._set_position_limits(sid, values["Min Position Limit"],
                                                       values["Max Position Limit"])
            self._configure_ram(sid, values)
        return eeprom_writes

    def _set_position_limits(self, sid: int, lo: int, hi: int) -> int:
        cur_lo = self.read_register(sid, "Min Position Limit")
        cur_hi = self.read_register(sid, "Max Position Limit")
        order = [("Min Position Limit", lo, cur_lo), ("Max Position Limit", hi, cur_hi)]
        if lo > cur_hi:  # raise the max first, so min <= max holds after every write
            order.reverse()
        writes = 0
        for name, want, have in order:
            if want != have:
                self.write_register(sid, name, want)
                writes += 1
        return writes

    def _configure_ram(self, sid: int, values: dict[str, int]) -> None:
        self.write_register(sid, "Profile Acceleration", values["Profile Acceleration"])
        self.write_register(sid, "Profile Velocity", values["Profile Velocity"])
        # 0 first: it clears an expired watchdog (-1), which otherwise refuses every goal.
        self.write_register(sid, "Bus Watchdog", 0)
        if values["Bus Watchdog"]:
            self.write_register(sid, "Bus Watchdog", values["Bus Watchdog"])

    def torque_on_safely(self) -> np.ndarray:
        """Make each present position the goal, then enable torque: nothing jumps.

        Refuses (BusError naming the servos) when a servo sits outside its position limits,
        since holding there is impossible and going to the limit would be a jump.
        Returns the present positions ``(2N,)`` that became the goals.
        """
        present = self.read_present()
        lo, hi = self.limits_ticks[:, 0], self.limits_ticks[:, 1]
        outside = np.flatnonzero((present < lo) | (present > hi))
        if outside.size:
            where = ", ".join(f"{self.label(self._id_list[k])} at {present[k]} "
                              f"(limits {lo[k]}..{hi[k]})" for k in outside[:4])
            raise BusError(f"cannot hold the trunk where it is: {where}; move it by hand "
                           f"into range (torque is off) and try again")
        self.write_goals(present)
        goals = self._read_group(self._g_goal, "Goal Position")
        if not np.array_equal(goals, present):
            k = int(np.flatnonzero(goals != present)[0])
            raise BusError(f"{self.label(self._id_list[k])}: Goal Position reads {goals[k]} "
                           f"after writing {present[k]}; torque stays off (check the chain "
                           f"with {self.run_hint('check')})")
        # Every servo at once, in one Sync Write: the trunk is never held in part, and every
        # Bus Watchdog starts together (one write per servo took 40 replies' time, long
        # enough at a 16 ms latency timer for the first servos' watchdogs to expire).
        try:
            self._sync_write_byte("Torque Enable", 1)
            enabled = self._read_group(self._g_torque, "Torque Enable")
        except BaseException:  # Ctrl-C included: all or nothing
            with contextlib.suppress(BusError):
                self._sync_write_byte("Torque Enable", 0)
            raise
        refused = [sid for sid, on in zip(self._id_list, enabled, strict=True) if on != 1]
        if refused:
            # all or nothing: a trunk held by some servos and limp in others is worse
            self._sync_write_byte("Torque Enable", 0)
            more = f" (also: {', '.join(self.label(i) for i in refused[1:4])})" \
                if len(refused) > 1 else ""
            raise BusError(f"{self.label(refused[0])}: torque on was refused; torque is off "
                           f"again on every servo ({self._latched_error(refused[0])}){more}")
        self._torque_enabled = True
        return present

    def _sync_write_byte(self, name: str, value: int) -> None:
        """One Sync Write of a 1-byte register to every servo (no status packets)."""
        reg = self._common_register(name)
        params = [b for sid in self._id_list for b in (sid, int(value) & 0xFF)]
        try:
            self._transact(f"a Sync Write of {name} = {value}", lambda: (
                None, self._ph.syncWriteTxOnly(self._port, reg.address, reg.size, params,
                                               len(params)), 0), tries=1, patient=False)
        except _NoReply:
            raise BusError(f"{self.port_name}: Sync Write of {name} failed") from None

    # ------------------------------------------------------------------ the control cycle

    def write_goals(self, ticks: np.ndarray) -> None:
        """One Sync Write of every Goal Position; ``ticks`` ``(2N,)`` int, servo order.

        Values outside the position limits are clipped (and counted in
        ``stats.clipped_goals``): the servo would otherwise drop the whole goal.
        """
        t = np.asarray(ticks)
        if t.shape != (len(self._id_list),):
            raise ValueError(f"expected {len(self._id_list)} goal ticks, got shape {t.shape}")
        lo, hi = self.limits_ticks[:, 0], self.limits_ticks[:, 1]
        clipped = np.clip(t, lo, hi).astype("<u4")
        self.stats.clipped_goals += int(np.count_nonzero(clipped != t))
        size = self._goal.size
        self._goal_params[:, 1:] = clipped.view(np.uint8).reshape(-1, 4)[:, :size]
        try:
            self._transact("a Sync Write of Goal Position", self._sdk_sync_write_goals, tries=1,
                           patient=False)
        except _NoReply:  # a Sync Write has no reply to lose: only a port failure gets here
            raise BusError(f"{self.port_name}: Sync Write of goals failed") from None
        self.stats.writes += 1

    def read_present(self) -> np.ndarray:
        """Present Position of every servo, ``(2N,)`` int64 ticks in servo order."""
        ticks = self._read_group(self._g_present, "Present Position")
        self.stats.cycles += 1
        return ticks

    def _read_group(self, group: _Group, what: str) -> np.ndarray:
        """One (Fast) Sync Read of ``group``; values as signed little-endian integers."""
        fast = self.fast_sync_read
        kind = "Fast Sync Read" if fast else "Sync Read"
        try:
            self._transact(f"{kind} of {what}", lambda: self._sdk_group_read(group, fast),
                           patient=False)
        except _NoReply as exc:
            self._diagnose_group_failure(f"{kind} of {what}", exc.result)
            if not fast:
                raise BusError(f"{self.port_name}: {kind} of {what} keeps failing although "
                               f"every servo answers a ping; check for a noisy bus or lower "
                               f"bus.baud") from None
            # Every servo answers, but the Fast Sync Read does not: do not assume, fall back.
            self.fast_sync_read = False
            self.stats.fast_read_fallbacks += 1
            self.stats.bytes_per_cycle = self.budget().bytes_per_cycle
            self.warnings.append(f"{self.port_name}: Fast Sync Read failed although every "
                                 f"servo answers; using Sync Read from now on")
            return self._read_group(group, what)
        data = group.sdk.data_dict
        # Fast Sync Read leaves bytearrays, Sync Read lists of ints
        raw = b"".join([data[sid] for sid in self._id_list] if fast else
                       [bytes(data[sid]) for sid in self._id_list])
        size = group.size
        if len(raw) != size * len(self._id_list):
            # The SDK accepted a reply that left servos out (it checks membership only).
            k = next(k for k, sid in enumerate(self._id_list) if len(data[sid]) != size)
            raise BusError(f"{self.label(self._id_list[k])}: missing from the {kind} reply "
                           f"of {what}; check its firmware and wiring")
        dtype = {1: "i1", 2: "<i2", 4: "<i4"}.get(size)
        if dtype is not None:
            return np.frombuffer(raw, dtype=dtype).astype(np.int64)
        return np.frombuffer(raw, dtype=np.uint8).reshape(len(self._id_list), size)

    def _diagnose_group_failure(self, what: str, result: int) -> None:
        """After a group read failed every try: name the servos that do not answer a ping."""
        # every try of a ping: one lost reply on a noisy line must not single out a servo
        silent = [sid for sid in self._id_list if self.ping(sid) is None]
        if silent:
            more = ""
            if len(silent) > 1:
                more = f" (also silent: {', '.join(self.label(i) for i in silent[1:5])})"
            sid = silent[0]
            raise ServoFault(
                f"{self.label(sid)}: does not answer ({what} failed {self.retries + 1} times)"
                f"{more}; check its cable and power, then run {self.run_hint('check')}", sid,
                self.label(sid))

    # ------------------------------------------------------------------ health

    def read_health(self, handle: bool = True) -> list[HealthReading]:
        """Hardware Error Status, temperature, input voltage and current/load of every servo.

        With ``handle`` the hardware-error policy runs: ``stop`` raises ServoFault naming the
        servo and the error; ``reboot`` reboots the servo and resyncs it (goal := present,
        torque back on if it was), at most ``max_reboots`` times per servo. A resynced servo's
        reading has ``rebooted=True``: its present position may have moved while it was
        limp, so the caller should take the next goals from there.
        """
        errors = self._read_group(self._g_error, "Hardware Error Status")
        load = self._read_group(self._g_load, "Present Current/Load")
        volt_temp = self._read_group(self._g_volt_temp, "Present Input Voltage/Temperature")
        self._health_cache = {"load": load, "volt_temp": volt_temp}
        readings = self._health_readings(errors, load, volt_temp)
        if handle:
            readings = self._apply_fault_policy(readings)
        return readings

    # Hardware Error Status every other step; current/load and voltage/temperature in turn.
    _HEALTH_STEPS = ("error", "load", "error", "volt_temp")

    def read_health_step(self, handle: bool = True) -> list[HealthReading] | None:
        """One slice of `read_health` for the control loop: one group read per call.

        A whole `read_health` of 40 servos costs about as much wire time as a control cycle
        (three group reads), so a loop that did it in one cycle would miss that deadline.
        Here each call reads one register group: Hardware Error Status every other call (the
        fault policy runs on it), the others in turn. Returns the readings, with the latest
        values of the other registers, after each error read; None otherwise.
        """
        step = self._HEALTH_STEPS[self._health_step % len(self._HEALTH_STEPS)]
        self._health_step += 1
        cache = self._health_cache
        if cache is None:
            self.read_health(handle)  # the first call fills every register once
            return None
        if step == "load":
            cache["load"] = self._read_group(self._g_load, "Present Current/Load")
            return None
        if step == "volt_temp":
            cache["volt_temp"] = self._read_group(self._g_volt_temp,
                                                  "Present Input Voltage/Temperature")
            return None
        errors = self._read_group(self._g_error, "Hardware Error Status")
        readings = self._health_readings(errors, cache["load"], cache["volt_temp"])
        if handle:
            readings = self._apply_fault_policy(readings)
        return readings

    def _health_readings(self, errors: np.ndarray, load: np.ndarray, volt_temp: np.ndarray
                         ) -> list[HealthReading]:
        readings = []
        for k, spec in enumerate(self.servos):
            model = self._specs[spec.id]
            bits = int(errors[k]) & 0xFF
            row = bytes(volt_temp[k])
            voltage = int.from_bytes(row[0:2], "little") * ct.VOLTAGE_UNIT_V
            temperature = float(row[2])
            raw_load = int(load[k])
            current = load_pct = None
            if model.current_unit_ma is not None:
                current = raw_load * model.current_unit_ma / 1000.0
            else:
                load_pct = raw_load * 0.1  # Present Load: 0.1 % of maximum torque
            readings.append(HealthReading(
                id=spec.id, joint=spec.joint, role=spec.role, hardware_error=bits,
                errors=tuple(decode_hardware_error(bits)), temperature_c=temperature,
                voltage_v=round(voltage, 3), current_a=current, load_pct=load_pct))
        return readings

    def _fault_message(self, r: HealthReading, tail: str) -> str:
        torque = "its torque is off" if r.hardware_error & self._shutdown_bits(r.id) else \
            "it still holds"
        return (f"{self.label(r.id)}: {', '.join(r.errors)} latched, {torque}; "
                f"{hardware_error_advice(r.hardware_error)}; {tail}")

    def _shutdown_bits(self, sid: int) -> int:
        try:
            return self.read_register(sid, "Shutdown", tries=1)
        except BusError:
            return 0

    def _apply_fault_policy(self, readings: list[HealthReading]) -> list[HealthReading]:
        faulted = [r for r in readings if not r.ok]
        if not faulted:
            return readings
        if self.on_hardware_error == "stop":
            r = faulted[0]
            others = f" (also: {', '.join(self.label(f.id) for f in faulted[1:])})" \
                if len(faulted) > 1 else ""
            raise ServoFault(self._fault_message(
                r, f"then power-cycle it or clear it with {self.run_hint('check', ' --reboot')} "
                   f"(or set bus.on_hardware_error: reboot)"
                   f"{others}"),
                r.id, self.label(r.id), r.hardware_error)
        out = {r.id: r for r in readings}
        for r in faulted:
            count = self._reboot_count.get(r.id, 0)
            if count >= self.max_reboots:
                raise ServoFault(self._fault_message(
                    r, f"it came back {count} times after a reboot; remove the cause, then "
                       f"power-cycle it"), r.id, self.label(r.id), r.hardware_error)
            self.reboot(r.id)
            # a recovered fault is still news: an overheating or shocked servo wants a look
            self.warnings.append(
                f"{self.label(r.id)}: {', '.join(r.errors)} latched; rebooted and resynced it "
                f"(reboot {count + 1} of at most {self.max_reboots}, bus.on_hardware_error: "
                f"reboot); {hardware_error_advice(r.hardware_error)}")
            out[r.id] = HealthReading(**{**r.__dict__, "rebooted": True})
        return [out[r.id] for r in readings]

    def reboot(self, sid: int) -> None:
        """Reboot one servo (clears its hardware error) and resync it with the chain:
        RAM settings again and, if torque was on, goal := present before torque on."""
        k = self._id_list.index(sid)
        what = "REBOOT"
        try:
            _, error = self._transact(what, lambda: self._sdk_reboot(sid))
        except _NoReply as exc:
            raise self._silent(sid, what, exc.result) from None
        # the reply's alert bit is the error being cleared: only the error number counts
        self._check_status(sid, error & ~ALERT_BIT, what)
        self._reboot_count[sid] = self._reboot_count.get(sid, 0) + 1
        self.stats.reboots += 1
        deadline = time.monotonic() + REBOOT_WAIT_S
        while self.ping(sid, tries=1) is None:
            if time.monotonic() > deadline:
                raise ServoFault(f"{self.label(sid)}: does not answer after REBOOT; "
                                 f"power-cycle it", sid, self.label(sid))
            time.sleep(0.01)
        self.alerts.discard(sid)
        self._configure_ram(sid, self.configured_values(k))
        if self._torque_enabled:
            present = self.read_register(sid, "Present Position")
            lo, hi = (int(v) for v in self.limits_ticks[k])
            if not lo <= present <= hi:  # holding there is impossible, going back a jump
                raise ServoFault(f"{self.label(sid)}: rebooted, but it sits at {present}, "
                                 f"outside its limits {lo}..{hi}; its torque stays off",
                                 sid, self.label(sid))
            self.write_register(sid, "Goal Position", present)
            self.write_register(sid, "Torque Enable", 1)

    # ------------------------------------------------------------------ commissioning

    @staticmethod
    def sdk_supports_baud(baud: int) -> bool:
        """Whether dynamixel-sdk's PortHandler can set ``baud`` (4.5 Mbps, an X-series rate,
        is not in its list)."""
        return PortHandler("").getCFlagBaud(int(baud)) > 0

    def switch_baud(self, baud: int) -> None:
        """Talk at another baud rate from now on (scan, assign-id)."""
        with self._lock:
            try:
                ok = self._port.setBaudRate(int(baud))
            except PORT_ERRORS as exc:
                raise BusError(self._open_failure(exc)) from None
        if not ok:
            raise BusError(f"{self.port_name}: dynamixel-sdk cannot set {baud} baud")
        self.baud = int(baud)

    def broadcast_ping(self) -> tuple[list[ServoInfo], bool]:
        """Every servo answering a broadcast PING at the current baud, and whether garbled
        bytes came back too (servos sharing an id talk over each other on a real bus).

        The list keeps duplicates (two servos with id 1 are two entries); the SDK's own
        ``broadcastPing`` returns a dict and would fold them into one, which is exactly what
        assign-id must not miss, so the reply is split here. Listens for the SDK's window:
        252 ids x (14 bytes + 3 ms) + 16 ms, about 0.8 s at 1 Mbps and 4.4 s at 9600 baud.
        """
        raw, _ = self._transact("a broadcast ping", self._sdk_broadcast_ping_raw, tries=1)
        return self._split_ping_replies(raw)

    def _split_ping_replies(self, raw: bytes) -> tuple[list[ServoInfo], bool]:
        """Status packets of a broadcast PING: FF FF FD 00 ID 07 00 55 ERR M_L M_H FW CRC CRC."""
        found: list[ServoInfo] = []
        garbled = False
        k = 0
        while k < len(raw):
            start = raw.find(b"\xff\xff\xfd\x00", k)
            if start < 0:
                garbled = garbled or len(raw) - k > 0
                break
            garbled = garbled or start > k
            packet = raw[start:start + 14]
            crc_ok = len(packet) == 14 and self._ph.updateCRC(0, list(packet), 12) == (
                packet[12] | packet[13] << 8)
            if not crc_ok or packet[7] != 0x55:
                garbled = True
                k = start + 4
                continue
            number = packet[9] | packet[10] << 8
            try:
                name: str | None = ct.model_by_number(number).name
            except KeyError:
                name = None
            found.append(ServoInfo(packet[4], number, name, packet[11]))
            k = start + 14
        return found, garbled

    # ------------------------------------------------------------------ settings (check)

    def read_settings(self) -> dict[int, dict[str, int]]:
        """The registers configure() would set, as the servos hold them now (answering ids)."""
        out: dict[int, dict[str, int]] = {}
        for k, sid in enumerate(self._id_list):
            names = list(self.configured_values(k))
            try:
                out[sid] = {name: self.read_register(sid, name) for name in names}
            except ServoFault:
                continue
        return out

    def settings_differences(self, settings: dict[int, dict[str, int]] | None = None
                             ) -> list[tuple[int, str, int, int]]:
        """(id, register, on the servo, configured) for each setting that differs."""
        settings = self.read_settings() if settings is None else settings
        diffs = []
        for k, sid in enumerate(self._id_list):
            if sid not in settings:
                continue
            for name, want in self.configured_values(k).items():
                have = settings[sid][name]
                if have != want:
                    diffs.append((sid, name, have, want))
        return diffs
