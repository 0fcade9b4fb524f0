"""The configured trunk's servos, emulated: exactly the chain its config names.

`emulated_chain(cfg, clock)` builds the chain in this process (served on a pty with
`sim.ports.open_virtual_bus`); `chain_process(cfg)` serves it from a child process with wire
timing, like a device at the end of a cable, and yields the pty's path. `trunkbot.dry_run`
opens the real bus on either.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from collections.abc import Iterator

import numpy as np

from trunkbot.config import TrunkConfig
from trunkbot.errors import BusError
from trunkbot.hardware.joint_map import JointMap
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import Clock, RealClock
from trunkbot.sim.faults import FaultPlan
from trunkbot.sim.ports import open_virtual_bus


def emulated_chain(cfg: TrunkConfig, clock: Clock, *, faults: FaultPlan | None = None,
                   start_angles: np.ndarray | None = None) -> Chain:
    """The configured servos at the pose ``start_angles`` (N, 2) rad (default: ticks 2048)."""
    positions = None
    if start_angles is not None:
        ticks = JointMap.from_config(cfg).to_ticks(start_angles)
        positions = {s.id: int(t) for s, t in zip(cfg.servos, ticks, strict=True)}
    servo_map = [(s.id, s.model) for s in cfg.servos]
    if getattr(cfg, "gripper", None) is not None:  # the tip gripper shares the bus
        servo_map.append((cfg.gripper.id, cfg.gripper.model))
    return Chain.from_servo_map(servo_map, baud=cfg.bus.baud, clock=clock, faults=faults,
                                positions=positions)


def _serve_in_child(cfg: TrunkConfig, faults: FaultPlan | None,
                    start_angles: np.ndarray | None, conn, stop) -> None:
    """Child process: serve the chain with wire timing until told to stop."""
    chain = emulated_chain(cfg, RealClock(), faults=faults, start_angles=start_angles)
    with open_virtual_bus(chain, wire_timing=True) as vbus:
        conn.send(vbus.port)
        stop.wait()


@contextlib.contextmanager
def chain_process(cfg: TrunkConfig, faults: FaultPlan | None,
                   start_angles: np.ndarray | None) -> Iterator[str]:
    """The chain served in a child process with wire timing; yields its pty's path."""
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    parent, child = ctx.Pipe()
    stop = ctx.Event()
    proc = ctx.Process(target=_serve_in_child, args=(cfg, faults, start_angles, child, stop),
                       daemon=True, name="trunkbot-emulated-chain")
    proc.start()
    try:
        if not parent.poll(20.0):
            raise BusError("the emulated chain did not start (no pseudo-terminal after 20 s)")
        yield parent.recv()
    finally:
        stop.set()
        proc.join(timeout=5.0)
        if proc.is_alive():
            proc.terminate()
