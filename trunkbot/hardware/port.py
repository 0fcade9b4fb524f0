"""The serial port under the SDK: a PortHandler that waits in the kernel, and port failures.

Everything here is about the port itself (the device file, its baud rate, its errors), not
about the packets on it (``transport``) or the servos behind it (``bus``).
"""

from __future__ import annotations

import select

import serial
from dynamixel_sdk import PortHandler
from dynamixel_sdk import port_handler as sdk_port_handler

try:  # an adapter pulled out mid-run fails in tcflush/tcdrain with termios.error (not OSError)
    import termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError,
                                                    termios.error)
except ImportError:  # Windows
    PORT_ERRORS = (serial.SerialException, OSError)



def sdk_latency_timer_ms() -> float:
    """The latency timer the SDK's packet timeout assumes (16 ms; read at each call)."""
    return float(sdk_port_handler.LATENCY_TIMER)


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
        latency = (sdk_latency_timer_ms() if self.latency_timer_ms is None
                   else self.latency_timer_ms)
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + latency * 2.0 + 2.0

    def readPort(self, length: int) -> bytes:
        ser = self.ser
        fd = getattr(ser, "fd", None)
        if fd is not None and not ser.in_waiting:
            select.select([fd], [], [], self.WAIT_S)
        return ser.read(length)


def sdk_supports_baud(baud: int) -> bool:
    """Whether dynamixel-sdk's PortHandler can set ``baud`` (4.5 Mbps, an X-series rate,
    is not in its list)."""
    return PortHandler("").getCFlagBaud(int(baud)) > 0


def open_failure(port_name: str, exc: BaseException) -> str:
    """One line saying why ``port_name`` cannot be opened, and what to do about it."""
    errno = getattr(exc, "errno", None)
    text = str(exc)
    if errno == 2 or "No such file" in text or "FileNotFound" in text:
        return (f"{port_name}: no such serial port; plug in the adapter, or list "
                f"ports with 'trunkbot scan'")
    if errno == 13 or "Permission denied" in text or "Access is denied" in text:
        return (f"{port_name}: permission denied; add yourself to the dialout group "
                f"('sudo usermod -aG dialout $USER', then log in again)")
    if errno in (21, 25) or "Inappropriate ioctl" in text or "Is a directory" in text:
        return (f"{port_name}: is not a serial port (a file or another device); "
                f"give the adapter's port: 'trunkbot scan' lists the serial ports")
    if errno == 16 or "busy" in text.lower():
        return (f"{port_name}: the port is busy; close the other program using it "
                f"(another trunkbot, Dynamixel Wizard)")
    return f"{port_name}: cannot open the serial port ({text}); check the adapter"
