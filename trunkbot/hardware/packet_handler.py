"""dynamixel-sdk's Protocol 2.0 packet handler, with its two per-byte Python loops made cheap.

The SDK computes every packet's CRC-16 in a Python loop (over a 256-entry table it builds
anew on each call) and copies every outgoing packet byte by byte to look for ``FF FF FD``.
On the 40-servo trunk at 4 Mbps those two loops were a fifth of the host's time per control
cycle, spent while the line stood idle. Everything else -- framing, timeouts, parsing, the
group reads and writes -- is the SDK's own code, unchanged.

- ``updateCRC`` is crcmod's C implementation of CRC-16/BUYPASS (polynomial 0x8005, initial
  value 0, no reflection): the e-manual's CRC, with the SDK's signature and results.
- ``addStuffing`` hands a packet to the SDK's own only when it holds ``FF FF FD`` (the SDK
  returns every other packet unchanged), so behaviour is the SDK's for every packet,
  including its trap: txPacket drops the stuffed copy (see ``transport.check_unstuffed``).
"""

from __future__ import annotations

from typing import Any

import crcmod.predefined
from dynamixel_sdk import Protocol2PacketHandler
from dynamixel_sdk.protocol2_packet_handler import PKT_INSTRUCTION, PKT_LENGTH_H, PKT_LENGTH_L

crc16_buypass = crcmod.predefined.mkPredefinedCrcFun("crc-16-buypass")
STUFFING_PATTERN = b"\xff\xff\xfd"


class PacketHandler(Protocol2PacketHandler):
    """``dynamixel_sdk.Protocol2PacketHandler`` with a C CRC and no copy for stuffing."""

    def updateCRC(self, crc_accum: int, data_blk_ptr: Any, data_blk_size: int) -> int:
        return crc16_buypass(bytes(data_blk_ptr[:data_blk_size]), crc_accum)

    def addStuffing(self, packet: list[int]) -> list[int]:
        length = packet[PKT_LENGTH_L] | packet[PKT_LENGTH_H] << 8
        # the SDK looks for the pattern ending at INST .. the last parameter (not the CRC)
        scanned = bytes(packet[PKT_INSTRUCTION - 2:PKT_INSTRUCTION + length - 2])
        if STUFFING_PATTERN not in scanned:
            return packet
        return super().addStuffing(packet)
