"""What trunkbot uses of dynamixel-sdk's objects, as Protocol types.

The SDK's classes carry no type hints. These Protocols name the part of their interface the bus
relies on, so the transport is typed against it and a stand-in port (the emulator's in-process
port, a ``WaitingPortHandler``) is checked against the same list. Method names are the SDK's.
"""

from __future__ import annotations

from typing import Any, Protocol


class SdkPort(Protocol):
    """``dynamixel_sdk.PortHandler``: the serial port and the SDK's packet timer."""

    is_using: bool  # the SDK's "busy" flag (a plain flag, not a lock)
    packet_start_time: float  # ms, when the last request left (the SDK's clock)

    def getPortName(self) -> str: ...

    def setBaudRate(self, baudrate: int) -> bool: ...

    def closePort(self) -> None: ...

    def readPort(self, length: int) -> bytes: ...

    def getCurrentTime(self) -> float: ...

    def setPacketTimeoutMillis(self, msec: float) -> None: ...

    def isPacketTimeout(self) -> bool: ...


class SdkPacketHandler(Protocol):
    """``dynamixel_sdk.Protocol2PacketHandler``: framing, CRC and the status-packet parser."""

    def txRxPacket(self, port: Any, txpacket: list[int]) -> tuple[list[int], int, int]: ...

    def txPacket(self, port: Any, txpacket: list[int]) -> int: ...

    def syncWriteTxOnly(self, port: Any, start_address: int, data_length: int,
                        param: list[int], param_length: int) -> int: ...

    def updateCRC(self, crc_accum: int, data_blk_ptr: Any, data_blk_size: int) -> int: ...

    def getTxRxResult(self, result: int) -> str: ...


class SdkGroupRead(Protocol):
    """``dynamixel_sdk.GroupSyncRead``: one Sync Read (or Fast Sync Read) of a register block."""

    data_dict: dict[int, Any]  # id -> the reply's bytes (list of ints, or a bytearray)

    def addParam(self, dxl_id: int) -> bool: ...

    def txRxPacket(self) -> int: ...

    def fastSyncRead(self) -> int: ...
