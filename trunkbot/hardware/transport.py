"""Dynamixel Protocol 2.0 through the unmodified dynamixel-sdk: packets, retries, the drain.

This is the vendor half of the bus (the servo-level half, registers by name and the chain's
policies, is ``servo_bus`` and the layers above it). Every packet trunkbot sends goes out
through one of the ``Transport`` methods below, each run by ``transact`` under one lock with a
bounded number of retries for a lost or corrupt status packet; each returns
``(value, result, error)``. Outside this module the SDK is only asked for its port's baud
rates (``port``) and for its group reads' data.

What the SDK (4.1) does that shapes this module:

- Group reads drop each servo's error byte, so hardware errors are read from Hardware Error
  Status (70) itself (``read_health``), never inferred from the alert bit of a group read.
- ``PortHandler.is_using`` is a plain flag, not a lock: ``Transport.lock`` is the lock.
- ``txPacket`` does not byte-stuff outgoing packets. Nothing we send needs it: goals are
  clipped to 0..4095 (bytes ``lo, hi<=0x0F, 0, 0``) and ids stay below 0xFD, so ``FF FF FD``
  cannot occur in a Sync Write; single writes are checked (``check_unstuffed``).
- The packet timeout assumes a 16 ms latency timer, so a lost reply costs ~35 ms.
- Its CRC-16 and its stuffing check are Python loops over every byte; the transport uses
  ``packet_handler.PacketHandler``, the SDK's handler with a C CRC (crcmod).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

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
)

from trunkbot.errors import BusError, PortFailure
from trunkbot.hardware.latency import read_latency_timer_ms
from trunkbot.hardware.packet_handler import PacketHandler
from trunkbot.hardware.port import (
    PORT_ERRORS,
    WaitingPortHandler,
    open_failure,
    sdk_latency_timer_ms,
)
from trunkbot.hardware.port_lock import PortLock, make_exclusive
from trunkbot.hardware.readings import BusStats
from trunkbot.hardware.sdk_types import SdkGroupRead, SdkPacketHandler, SdkPort

CRC_ERROR_NUMBER = 0x03  # status error "CRC Error": the servo got a corrupt instruction
# After a lost reply, the line is drained until LATE_REPLY_MARGIN x the latest lateness seen
# since open() has passed since the request (at most DRAIN_CAP_WINDOWS reply windows): a
# starved host or a slow adapter that was late once will be late again.
LATE_REPLY_MARGIN = 3.0
DRAIN_CAP_WINDOWS = 8
# transact's result for a status packet of the right id but the wrong length: a late reply
# to an earlier request (not one of the SDK's COMM_* codes, which are 0 and negative > -3002)
STALE_REPLY = -9001

Reply = tuple[Any, int, int]  # (value, SDK result code, status error byte)


class NoReply(Exception):
    """A transaction failed every try; the caller names the servo."""

    def __init__(self, result: int) -> None:
        super().__init__(result)
        self.result = result


@dataclass
class Group:
    """A Sync Read of one register block for the whole chain."""

    sdk: SdkGroupRead
    address: int
    size: int


def check_unstuffed(address: int, data: bytes) -> None:
    """The SDK sends packets without byte stuffing: refuse a payload that would need it."""
    payload = address.to_bytes(2, "little") + data
    if b"\xff\xff\xfd" in payload:
        raise ValueError("this write would need byte stuffing, which dynamixel-sdk 4.1 "
                         "does not do")


def write_packet(sid: int, address: int, data: Sequence[int]) -> list[int]:
    """A WRITE instruction packet as the SDK builds it (header and CRC filled on send)."""
    n = len(data)
    tx = [0] * (n + 12)
    tx[4], tx[5], tx[6], tx[7] = sid, (n + 5) & 0xFF, (n + 5) >> 8, INST_WRITE
    tx[8:10] = [address & 0xFF, address >> 8]
    tx[10:10 + n] = list(data)
    return tx


class Transport:
    """One serial line carrying Protocol 2.0 packets; counts into ``stats``.

    ``port`` is a device path or an SDK ``PortHandler`` instance (e.g. the emulator's
    in-process port); a path is opened as a ``WaitingPortHandler``.
    """

    def __init__(self, port: str | SdkPort, stats: BusStats, retries: int = 2) -> None:
        self._port: SdkPort | None
        if isinstance(port, str):
            self.port_name = port
            self._port = None  # open() makes it
        else:
            self.port_name = str(port.getPortName())
            self._port = port
        self.stats = stats
        self.retries = int(retries)
        self.ph: SdkPacketHandler = PacketHandler()  # the SDK's, with a C CRC
        self.lock = threading.Lock()
        self.is_open = False
        self.latency_ms: int | None = None  # the adapter's USB latency timer, when readable
        self._drain_needed = False  # a reply was lost: late bytes may still come
        # The latest a late reply has been seen to arrive after its request (ms): the line
        # is only trusted again once LATE_REPLY_MARGIN times that has passed since a request.
        self.late_reply_ms = 0.0
        # a port given by path is locked while open (an SDK port object: its maker's job)
        self._by_path = isinstance(port, str)
        self._lock: PortLock | None = None

    # ------------------------------------------------------------------ the port

    @property
    def port(self) -> SdkPort:
        """The SDK's port handler (made by ``open()`` for a device path)."""
        if self._port is None:
            raise BusError(f"{self.port_name}: the bus is not open (call open() first)")
        return self._port

    def open(self, baud: int) -> None:
        """Take the port's lock (`port_lock`: a second process is refused at once, naming
        the holder), open the port exclusively at ``baud``; read the USB latency timer."""
        if self._by_path and self._lock is None:
            lock = PortLock(self.port_name)
            lock.acquire()
            self._lock = lock
        if self._port is None:
            self._port = WaitingPortHandler(self.port_name)
        try:
            try:
                opened = self.port.setBaudRate(baud)
            except (serial.SerialException, OSError) as exc:
                raise BusError(open_failure(self.port_name, exc)) from None
            if not opened:
                raise BusError(f"{self.port_name}: dynamixel-sdk cannot set {baud} baud on "
                               f"this port; choose another bus.baud (1000000, 2000000, "
                               f"3000000, 4000000)")
        except BaseException:
            self._release_lock()
            raise
        if self._lock is not None:
            make_exclusive(self.port)
        self.is_open = True
        self.latency_ms = read_latency_timer_ms(self.port_name)
        if self.latency_ms is not None and isinstance(self.port, WaitingPortHandler):
            self.port.latency_timer_ms = float(self.latency_ms)

    def set_baud(self, baud: int) -> None:
        """Talk at another baud rate from now on."""
        with self.lock:
            try:
                ok = self.port.setBaudRate(int(baud))
            except PORT_ERRORS as exc:
                raise BusError(open_failure(self.port_name, exc)) from None
        if not ok:
            raise BusError(f"{self.port_name}: dynamixel-sdk cannot set {baud} baud")

    def close(self) -> None:
        with self.lock:
            with contextlib.suppress(*PORT_ERRORS, AttributeError):
                self.port.closePort()
            self.port.is_using = False
        self.is_open = False
        self._release_lock()

    def _release_lock(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def sync_read_group(self, address: int, size: int, ids: Sequence[int]) -> Group:
        group = GroupSyncRead(self.port, self.ph, address, size)
        for sid in ids:
            group.addParam(sid)
        return Group(group, address, size)

    # ------------------------------------------------------------------ packets
    # Single-servo transactions go through the SDK's txRxPacket (what its ping, readTxRx and
    # writeTxRx call) so the reply's length can be checked: the SDK checks only the id, and a
    # late reply of the same servo to an earlier request (another register, another length)
    # would otherwise be taken as this one's answer.

    def _txrx_checked(self, txpacket: list[int], params: int) -> tuple[list[int], int, int]:
        rx, result, error = self.ph.txRxPacket(self.port, txpacket)
        if result != COMM_SUCCESS:
            return [], result, error
        length = rx[5] | rx[6] << 8  # instruction + error + params + CRC
        if length != params + 4 and not (length == 4 and error & 0x7F):
            return [], STALE_REPLY, 0  # (an error status may come without its data)
        return rx[9:9 + params], result, error

    def ping(self, sid: int) -> tuple[int, int, int]:
        tx = [0] * 10
        tx[4], tx[5], tx[6], tx[7] = sid, 3, 0, INST_PING
        params, result, error = self._txrx_checked(tx, 3)
        number = params[0] | params[1] << 8 if len(params) == 3 else 0
        return number, result, error

    def read(self, sid: int, address: int, size: int) -> tuple[list[int], int, int]:
        tx = [0] * 14
        tx[4], tx[5], tx[6], tx[7] = sid, 7, 0, INST_READ
        tx[8:12] = [address & 0xFF, address >> 8, size & 0xFF, size >> 8]
        return self._txrx_checked(tx, size)

    def write(self, sid: int, address: int, data: Sequence[int]) -> tuple[None, int, int]:
        _, result, error = self._txrx_checked(write_packet(sid, address, data), 0)
        return None, result, error

    def write_no_reply(self, sid: int, address: int, data: Sequence[int]
                       ) -> tuple[None, int, int]:
        """A WRITE sent without waiting for its status packet (a servo whose Status Return
        Level is below 2 sends none)."""
        result = self.ph.txPacket(self.port, write_packet(sid, address, data))
        self.port.is_using = False
        return None, result, 0

    def reboot(self, sid: int) -> tuple[None, int, int]:
        tx = [0] * 10
        tx[4], tx[5], tx[6], tx[7] = sid, 3, 0, INST_REBOOT
        _, result, error = self._txrx_checked(tx, 0)
        return None, result, error

    def broadcast_ping_raw(self, baud: int) -> tuple[bytes, int, int]:
        """A broadcast PING sent by the SDK, and every byte heard in the SDK's own window
        (``broadcastPing`` would fold servos sharing an id into one)."""
        packet = [0] * 10
        packet[4], packet[5], packet[6], packet[7] = BROADCAST_ID, 3, 0, INST_PING
        result = self.ph.txPacket(self.port, packet)
        if result != COMM_SUCCESS:
            self.port.is_using = False
            return b"", result, 0
        per_byte_ms = 10_000.0 / baud
        self.port.setPacketTimeoutMillis(14 * MAX_ID * per_byte_ms + 3.0 * MAX_ID + 16.0)
        data = bytearray()
        while not self.port.isPacketTimeout():
            data += bytes(self.port.readPort(4096))
            time.sleep(0.002)  # nothing to gain from spinning: the window is fixed
        data += bytes(self.port.readPort(4096))
        self.port.is_using = False
        return bytes(data), COMM_SUCCESS, 0

    def split_ping_replies(self, raw: bytes) -> tuple[list[tuple[int, int, int]], bool]:
        """Status packets of a broadcast PING: FF FF FD 00 ID 07 00 55 ERR M_L M_H FW CRC CRC.
        -> ([(id, model number, firmware), ...] in arrival order, garbled bytes seen)."""
        found: list[tuple[int, int, int]] = []
        garbled = False
        k = 0
        while k < len(raw):
            start = raw.find(b"\xff\xff\xfd\x00", k)
            if start < 0:
                garbled = garbled or len(raw) - k > 0
                break
            garbled = garbled or start > k
            packet = raw[start:start + 14]
            crc_ok = len(packet) == 14 and self.ph.updateCRC(0, list(packet), 12) == (
                packet[12] | packet[13] << 8)
            if not crc_ok or packet[7] != 0x55:
                garbled = True
                k = start + 4
                continue
            found.append((packet[4], packet[9] | packet[10] << 8, packet[11]))
            k = start + 14
        return found, garbled

    def sync_write(self, address: int, size: int, params: list[int]) -> tuple[None, int, int]:
        """One Sync Write (no status packets); ``params`` is id, data bytes, id, ..."""
        result = self.ph.syncWriteTxOnly(self.port, address, size, params, len(params))
        return None, result, 0

    def group_read(self, group: Group, fast: bool, blank: dict[int, bytes]
                   ) -> tuple[None, int, int]:
        # Forget the last values first: a reply that leaves a servo out must not leave its
        # old bytes behind looking fresh.
        group.sdk.data_dict.update(blank)
        result = group.sdk.fastSyncRead() if fast else group.sdk.txRxPacket()
        return None, result, 0

    # ------------------------------------------------------------------ retry and drain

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
        port = self.port
        latency = getattr(port, "latency_timer_ms", None)
        if latency is None:
            latency = self.latency_ms if self.latency_ms is not None else sdk_latency_timer_ms()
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

    def transact(self, what: str, call: Callable[[], Reply], tries: int | None = None,
                 patient: bool = True) -> tuple[Any, int]:
        """Run one SDK call under the lock; retry lost/corrupt replies. -> (value, error byte)

        Raises ``NoReply`` when every try failed, ``BusError`` when the port itself fails.
        """
        if not self.is_open:
            raise BusError(f"{self.port_name}: the bus is not open (call open() first)")
        attempts = (self.retries + 1) if tries is None else tries
        result = COMM_RX_TIMEOUT
        for attempt in range(attempts):
            if attempt:
                self.stats.retries += 1
            with self.lock:
                try:
                    if self._drain_needed:
                        self._drain(patient)
                    value, result, error = call()
                except PORT_ERRORS as exc:
                    self.port.is_using = False
                    raise PortFailure(f"{self.port_name}: the serial port failed during {what} "
                                      f"({exc}); check the USB cable, then run 'trunkbot scan'"
                                      ) from None
                except (IndexError, ValueError, TypeError):
                    # The SDK's reply parsers index into the packet: a malformed reply that
                    # passed the CRC check (or a short one) surfaces as an IndexError.
                    self.port.is_using = False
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
                self.port.is_using = False  # only we use the port, under the lock
            elif result == COMM_TX_FAIL:
                raise BusError(f"{self.port_name}: could not send {what}; check the USB cable, "
                               f"then run 'trunkbot scan'")
            else:
                raise BusError(f"{self.port_name}: {what} failed: "
                               f"{self.ph.getTxRxResult(result)}")
        raise NoReply(result)
