"""A dry run's hardware: the configured chain, emulated behind a pseudo-terminal, and the real bus.

`dry_run_bus(cfg)` builds exactly the servos the trunk's config names, serves them on a pty and
opens a `DynamixelBus` on that pty — the same code path as hardware, from the SDK down. It sits
above both: the simulator never imports the real bus.

- Virtual time (default): the emulator runs in this process and shares the controller's
  `VirtualClock`; a 10 s motion takes well under 10 s (the clock jumps over the controller's
  sleeps and advances by each packet's wire time) and every run is the same. The pty is
  served from the controller's own thread: each packet the SDK writes is answered before its
  write returns (`VirtualBus.pump`), so no thread switch costs CPU per packet. With a fault
  plan that delays replies (latency), which must hold a reply back in real time while the
  SDK's timeout runs, a server thread answers instead.
- ``realtime=True``: the emulator runs in a child process with wire timing (bytes × 10 / baud
  on the pty), like a device at the end of a cable. In one process the SDK's busy-waiting
  receive loop would hold the GIL while the emulator waits for it, and the loop rate would
  measure Python's thread switching instead of the bus.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from trunkbot.config import TrunkConfig
from trunkbot.hardware.bus import DynamixelBus, WaitingPortHandler
from trunkbot.hardware.joint_map import JointMap
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import Clock, RealClock, VirtualClock
from trunkbot.sim.emulated_trunk import chain_process, emulated_chain
from trunkbot.sim.faults import FaultPlan
from trunkbot.sim.ports import VirtualBus, open_virtual_bus

# When a server thread answers (latency faults), the SDK's receive loop and the emulator share
# the GIL: each reply would wait up to Python's 5 ms thread switch interval for it.
_FAST_SWITCH_S = 1e-4


@dataclass
class DryRun:
    bus: DynamixelBus
    chain: Chain | None  # None in real time: the chain lives in the child process
    clock: Clock
    virtual_bus: VirtualBus | None
    joint_map: JointMap
    physics: Any = None  # the PhysicsWorld driving the chain (dry runs with physics)


# In virtual time the emulator shares this process's CPU; on a loaded machine a server thread
# (latency faults) can wait longer than the SDK's 34 ms packet timeout, and a spurious timeout
# leaves a late reply on the line. A pseudo-terminal has no latency timer to honour, so give
# the SDK more room.
VIRTUAL_TIME_LATENCY_MS = 50.0


class EmulatorPortHandler(WaitingPortHandler):
    """The SDK's port to the emulated chain in this process (virtual time).

    Pumped (``vbus.pumped``, no latency faults): ``writePort`` has the emulator answer the
    packet before it returns, so the reply is on its way before the SDK waits for it.

    Otherwise a server thread answers. The SDK times a status packet out on the wall clock; on
    a loaded machine that thread may simply not have run yet, and a spurious timeout (a retry,
    a late reply on the line) would make two runs of the same motion differ. In both modes a
    packet times out only once its timeout has passed *and* the emulator is quiet (it has read
    and answered everything, or an injected latency holds the reply back) with no reply bytes
    waiting: exactly when a servo would not answer. ``HARD_LIMIT_MS`` bounds the wait should
    the emulator die.
    """

    HARD_LIMIT_MS = 5000.0
    # The reply is computed in this process (before the wait, or by the server thread, which
    # each 1 ms wake-up would take the GIL from). A byte arriving ends the wait at once; a
    # packet times out at most this much later.
    WAIT_S = 0.02

    def __init__(self, port_name: str, vbus: VirtualBus, latency_timer_ms: float | None = None
                 ) -> None:
        super().__init__(port_name, latency_timer_ms=latency_timer_ms)
        self.vbus = vbus

    def writePort(self, packet) -> int:
        written = super().writePort(packet)
        if self.vbus.pumped:  # the emulator answers now, in this thread
            self.vbus.pump(written)
        return written

    def readPort(self, length: int) -> bytes:
        if self.vbus.pumped:
            self.vbus.flush()
        return super().readPort(length)

    def isPacketTimeout(self) -> bool:
        elapsed = self.getTimeSinceStart()
        if elapsed <= self.packet_timeout:
            return False
        # quiet first, then the buffer: a reply written just before "quiet" is in the buffer
        if elapsed < self.HARD_LIMIT_MS and not (self.vbus.quiet() and not self.ser.in_waiting):
            return False
        self.packet_timeout = 0
        return True


def _delays_replies(faults: FaultPlan | None) -> bool:
    """Whether ``faults`` may hold status packets back (latency, now or scheduled)."""
    return faults is not None and (faults.latency_s > 0 or any(
        event.kind == "latency-ms" for event in faults.scheduled))


def _ready(cfg: TrunkConfig, port: str, latency_timer_ms: float | None = None,
           vbus: VirtualBus | None = None) -> DynamixelBus:
    handler = (WaitingPortHandler(port, latency_timer_ms=latency_timer_ms) if vbus is None
               else EmulatorPortHandler(port, vbus, latency_timer_ms=latency_timer_ms))
    bus = DynamixelBus.from_config(cfg, port=handler)
    bus.open()
    try:
        bus.verify_chain()
        bus.configure()
        bus.torque_on_safely()
    except BaseException:
        bus.close()
        raise
    return bus


@contextlib.contextmanager
def dry_run_bus(cfg: TrunkConfig, *, realtime: bool = False, faults: FaultPlan | None = None,
                start_angles: np.ndarray | None = None, physics: Any = None
                ) -> Iterator[DryRun]:
    """The bus opened, checked, configured and holding torque, on an emulated chain.

    ``physics``: a `trunkbot.sim.physics.PhysicsScene` (virtual time only) puts the chain's
    servos in front of a MuJoCo trunk in that scene instead of the ideal position loop.
    """
    if faults is not None:  # in real time the chain is built in the child: check here
        faults.check_ids(cfg.bus_ids)
    jm = JointMap.from_config(cfg)
    if realtime:
        with chain_process(cfg, faults, start_angles) as port:
            bus = _ready(cfg, port)
            try:
                yield DryRun(bus=bus, chain=None, clock=RealClock(), virtual_bus=None,
                             joint_map=jm)
            finally:
                bus.close()
        return
    clock = VirtualClock()
    chain = emulated_chain(cfg, clock, faults=faults, start_angles=start_angles)
    world = None
    if physics is not None:
        from trunkbot.sim.physics import PhysicsWorld

        world = PhysicsWorld(cfg, chain, physics, start_angles=start_angles)
    switch = sys.getswitchinterval()
    sys.setswitchinterval(_FAST_SWITCH_S)
    try:
        with open_virtual_bus(chain, pumped=not _delays_replies(faults)) as vbus:
            bus = _ready(cfg, vbus.port, VIRTUAL_TIME_LATENCY_MS, vbus)
            try:
                yield DryRun(bus=bus, chain=chain, clock=clock, virtual_bus=vbus, joint_map=jm,
                             physics=world)
            finally:
                bus.close()
    finally:
        sys.setswitchinterval(switch)
