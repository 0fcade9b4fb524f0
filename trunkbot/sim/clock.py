"""Time sources for the emulated chain: virtual time for tests, real time for loop-rate figures.

The servos' motion model, the Bus Watchdog, Realtime Tick and scheduled faults all read the
chain's clock. Every bus transaction reports its wire time (bytes x 10 / baud plus the
Return Delay Time) through :meth:`Clock.on_wire`:

- :class:`VirtualClock` advances by that amount (and by explicit ``advance``/``sleep``), so a
  simulated run of 10 s of bus traffic takes a fraction of that in wall time and every run is
  the same;
- :class:`RealClock` ignores it (real time passes anyway); the port sleeps for it when wire
  timing is on, so loop-rate figures measured against the emulator mean something.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """What the emulator needs from a clock (seconds, monotonic)."""

    virtual: bool

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...

    def on_wire(self, seconds: float) -> None: ...


class RealClock:
    """Monotonic wall time, starting at 0 when created."""

    virtual = False

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)

    def on_wire(self, seconds: float) -> None:
        """Real time passes by itself; the port decides whether to sleep for the wire."""


class VirtualClock:
    """Time that moves only when told: ``advance``/``sleep``, or the wire time of traffic.

    ``wire_time`` (default True) makes each transaction advance the clock by its wire time;
    with it False the clock moves only on explicit ``advance``/``sleep`` calls.
    Thread-safe: the pty server thread and a test thread may both move it.
    """

    virtual = True

    def __init__(self, start: float = 0.0, wire_time: bool = True) -> None:
        self._t = float(start)
        self._lock = threading.Lock()
        self.wire_time = wire_time

    def now(self) -> float:
        return self._t  # one attribute read is atomic: no lock (it is read very often)

    def advance(self, seconds: float) -> float:
        """Move time forward by ``seconds`` (>= 0) and return the new time."""
        if seconds < 0:
            raise ValueError(f"a clock cannot go back ({seconds} s)")
        with self._lock:
            self._t += seconds
            return self._t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.advance(seconds)

    def on_wire(self, seconds: float) -> None:
        if self.wire_time and seconds > 0:
            self.advance(seconds)
