"""Fixtures shared by the tests that talk to the emulated chain over a pseudo-terminal."""

from __future__ import annotations

import sys
from collections.abc import Iterator

import pytest
from dynamixel_sdk import port_handler
from hypothesis import settings

# Property tests bound their work by example counts, never by the wall clock: a per-example
# deadline fails on a loaded 2-core machine although nothing is wrong.
settings.register_profile("trunkbot", deadline=None)
settings.load_profile("trunkbot")


@pytest.fixture
def patient_sdk(monkeypatch: pytest.MonkeyPatch) -> None:
    """Give the SDK a 50 ms USB latency timer instead of 16: its wait for a status packet
    (2 x timer + 2 ms) then survives a loaded CI machine delaying the pty server's thread.
    Timeouts still happen, only later; nothing about the emulator changes."""
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 50)


@pytest.fixture
def quick_thread_switches() -> Iterator[None]:
    """The pty server is a thread of this process and the SDK busy-waits holding the GIL: a
    short switch interval lets the server answer in microseconds instead of 5 ms."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    yield
    sys.setswitchinterval(old)
