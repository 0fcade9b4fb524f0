"""Dynamixel Protocol 2.0 framing, written from the ROBOTIS e-manual and independent of the SDK.

Packet: ``FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAMS... | CRC_L CRC_H``; LEN counts
INST + PARAMS + CRC *after* byte stuffing; the CRC (CRC-16, polynomial 0x8005, initial 0,
no reflection) covers everything from the header up to the CRC, stuffing included.

Byte stuffing (e-manual "Packet Process"): on transmission, inside INST..PARAMS, every
``FF FF FD`` is followed by an extra ``FD``; on reception the CRC is checked on the bytes as
received and only then is each ``FF FF FD FD`` turned back into ``FF FF FD``. Status packets
of Fast Sync Read / Fast Bulk Read are *not* stuffed (e-manual note), and the SDK's fast
parser does not unstuff them either.

The receiving side of a servo works like the firmware: find a header, read LEN, collect LEN
bytes, check the CRC. Garbage before a header is skipped; a packet whose CRC fails is
consumed as a whole (the servo received LEN bytes) and reported as :class:`CrcMismatch`.
"""

from __future__ import annotations

from dataclasses import dataclass

import crcmod.predefined

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC
MIN_LENGTH = 3  # INST + CRC
# The largest LEN the emulator accepts; the SDK never sends more than 1024 bytes in total.
MAX_LENGTH = 2048


class Instruction:
    """Instruction field values (e-manual Protocol 2.0)."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    CONTROL_TABLE_BACKUP = 0x20
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class ErrorCode:
    """Error number (bits 0..6) of the status packet's error byte; bit 7 is the alert."""

    NONE = 0x00
    RESULT_FAIL = 0x01
    INSTRUCTION = 0x02
    CRC = 0x03
    DATA_RANGE = 0x04
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    ACCESS = 0x07
    ALERT = 0x80


crc16_buypass = crcmod.predefined.mkPredefinedCrcFun("crc-16-buypass")


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """Dynamixel CRC-16 of ``data``, continuing from ``crc`` (0 for a new packet): the
    e-manual's CRC-16/BUYPASS (polynomial 0x8005, MSB first), computed by crcmod."""
    return crc16_buypass(data if type(data) is bytes else bytes(data), crc)


_STUFFED = b"\xff\xff\xfd"  # the header's pattern, which stuffing breaks up inside a packet


def stuff(body: bytes | bytearray) -> bytes:
    """Insert an FD after every ``FF FF FD`` in INST..PARAMS (``body``)."""
    if _STUFFED not in body:  # most packets: nothing to insert
        return bytes(body)
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes | bytearray) -> bytes:
    """Remove the FD after every ``FF FF FD`` (the inverse of :func:`stuff`)."""
    if _STUFFED not in body:  # most packets: nothing to remove
        return bytes(body)
    out = bytearray()
    i = 0
    n = len(body)
    while i < n:
        b = body[i]
        out.append(b)
        if (b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF
                and i + 1 < n and body[i + 1] == 0xFD):
            i += 1  # skip the stuffing byte
        i += 1
    return bytes(out)


def build_packet(packet_id: int, instruction: int, params: bytes | bytearray = b"",
                 stuffing: bool = True) -> bytes:
    """A complete packet (header, LEN, CRC); byte-stuffed unless ``stuffing`` is False."""
    body = bytes([instruction]) + bytes(params)
    if stuffing:
        body = stuff(body)
    length = len(body) + 2
    head = HEADER + bytes([packet_id, length & 0xFF, length >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


def build_status(packet_id: int, error: int, params: bytes | bytearray = b"") -> bytes:
    """A status packet (instruction 0x55) with ``error`` and ``params``, byte-stuffed."""
    return build_packet(packet_id, Instruction.STATUS, bytes([error & 0xFF]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """A received packet whose CRC matched; ``params`` are unstuffed."""

    id: int
    instruction: int
    params: bytes
    raw: bytes  # as it came off the wire (stuffed)


@dataclass(frozen=True)
class CrcMismatch:
    """A complete packet whose CRC did not match (the firmware answers CRC Error)."""

    id: int
    instruction: int
    raw: bytes


class PacketParser:
    """Splits a byte stream into packets, tolerant of garbage and of packets cut in pieces.

    ``feed(data)`` returns the packets completed by ``data``; incomplete bytes wait for
    the next call. ``discard_partial()`` drops a half-received packet, as the firmware does
    after a silence on the line.
    """

    def __init__(self, max_length: int = MAX_LENGTH) -> None:
        self._buf = bytearray()
        self._max_length = max_length

    @property
    def pending(self) -> int:
        """Bytes received but not yet part of a complete packet."""
        return len(self._buf)

    def discard_partial(self) -> None:
        self._buf.clear()

    def feed(self, data: bytes | bytearray) -> list[Packet | CrcMismatch]:
        self._buf += data
        out: list[Packet | CrcMismatch] = []
        while True:
            item = self._next()
            if item is None:
                return out
            out.append(item)

    def _next(self) -> Packet | CrcMismatch | None:
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a possible header prefix (FF, FF FF, FF FF FD) for the next feed
                keep = 0
                for k in (3, 2, 1):
                    if len(buf) >= k and bytes(buf[-k:]) == HEADER[:k]:
                        keep = k
                        break
                del buf[: len(buf) - keep]
                return None
            if start:
                del buf[:start]
            if len(buf) < 7:
                return None
            length = buf[5] | (buf[6] << 8)
            packet_id = buf[4]
            if length < MIN_LENGTH or length > self._max_length or packet_id in (0xFD, 0xFF):
                del buf[:1]  # not a real header: look further on
                continue
            total = 7 + length
            if len(buf) < total:
                return None
            raw = bytes(buf[:total])
            del buf[:total]
            crc = raw[-2] | (raw[-1] << 8)
            if crc16(raw[:-2]) != crc:
                return CrcMismatch(packet_id, raw[7], raw)
            body = unstuff(raw[7:-2])
            return Packet(packet_id, body[0], body[1:], raw)


def parse_status(raw: bytes) -> tuple[int, int, bytes]:
    """(id, error, params) of one complete, stuffed status packet; ValueError if malformed.

    Used by tests and tools that read the emulator's replies without the SDK.
    """
    if not raw.startswith(HEADER) or len(raw) < 11:
        raise ValueError("not a status packet")
    length = raw[5] | (raw[6] << 8)
    if len(raw) != 7 + length:
        raise ValueError(f"length field {length} does not match {len(raw) - 7} bytes")
    if crc16(raw[:-2]) != (raw[-2] | (raw[-1] << 8)):
        raise ValueError("CRC mismatch")
    body = unstuff(raw[7:-2])
    if body[0] != Instruction.STATUS:
        raise ValueError(f"instruction 0x{body[0]:02X} is not STATUS")
    return raw[4], body[1], body[2:]
