"""The bus layer's speed: host cost of a control cycle and the highest loop rate, vs the budget.

One control cycle of the default 40-servo trunk: ``JointMap.to_ticks`` -> ``write_goals`` (one
Sync Write) -> ``read_present`` (one Fast Sync Read) -> ``JointMap.to_angles``, through the
real dynamixel-sdk and a pseudo-terminal, with the other end in a separate process (the SDK
busy-waits: a thread in this process would be starved of the GIL).

Two kinds of other end:

- ``replay``: a minimal responder (this file, ``--serve-replay``) that answers each Fast Sync
  Read with the same, correct 328-byte status packet and, with wire timing, holds every byte
  for 10 bits at the baud rate, keeping the line busy like a real half-duplex bus. It has no
  servo model, so what is measured is the host and the wire: what the budget describes.
- ``emulator``: ``trunkbot virtual-bus --wire-timing``, the full emulated chain. Its Python
  servo model needs milliseconds per cycle itself (measured below, in-process), which a real
  chain does not: its rate is a lower bound for hardware.

Figures:

- host CPU per cycle (``time.process_time``; replay, no wire timing) and the wall time spent
  beyond the SDK's own calls (perf_counter around each SDK call, subtracted);
- the loop rate reached with wire timing at 1 Mbps and 4 Mbps beside the budget's figure for
  the same settings (return delay 0, no USB latency on a pty);
- the same rig with no host code at all (``rig_floor``): the ceiling the pty and the
  responder's process leave on this machine.

Run:  python benchmarks/bus.py [--seconds 3] [--out benchmarks/results/bus.md]
"""

from __future__ import annotations

import argparse
import os
import select
import subprocess
import sys
import time
import tty
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import dynamixel_sdk
import numpy as np
from machine import describe

from trunkbot.config import load_config
from trunkbot.hardware.budget import cycle_budget
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.sim.ports import sleep_until

HERE = Path(__file__).resolve().parent
FAST_SYNC_READ = 0x8A


# ------------------------------------------------------------------ the replay responder


def _replay_reply(ids: list[int]) -> bytes:
    """A correct Fast Sync Read status packet for Present Position of ``ids`` (all at 2048),
    built by the emulator so its CRCs are the real ones."""
    from trunkbot.sim.chain import Chain
    from trunkbot.sim.clock import VirtualClock

    chain = Chain.from_servo_map([(i, "XL430-W250") for i in ids], baud=1_000_000,
                                 clock=VirtualClock())
    ph = dynamixel_sdk.Protocol2PacketHandler()
    params = [132, 0, 4, 0, *ids]
    pkt = [0xFF, 0xFF, 0xFD, 0x00, 0xFE, (len(params) + 3) & 0xFF, (len(params) + 3) >> 8,
           FAST_SYNC_READ, *params, 0, 0]
    crc = ph.updateCRC(0, pkt, len(pkt) - 2)
    pkt[-2:] = [crc & 0xFF, crc >> 8]
    return chain.receive(bytes(pkt), 1_000_000)[0].data


def serve_replay(baud: int, wire_timing: bool, n_servos: int) -> None:
    """Answer Fast Sync Reads on a new pty until stdin closes; print the pty path first."""
    reply = _replay_reply(list(range(1, n_servos + 1)))
    byte_s = 10.0 / baud if wire_timing else 0.0
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    print(os.ttyname(slave), flush=True)
    buf = bytearray()
    line_free = 0.0  # when the half-duplex line is next idle (perf_counter seconds)
    while True:
        ready, _, _ = select.select([master, sys.stdin], [], [], 1.0)
        if sys.stdin in ready and not sys.stdin.readline():
            return
        if master not in ready:
            continue
        chunk = os.read(master, 65536)
        now = time.perf_counter()
        line_free = max(line_free, now) + len(chunk) * byte_s  # the request's own bytes
        buf += chunk
        while True:
            start = buf.find(b"\xff\xff\xfd\x00")
            if start < 0 or len(buf) < start + 7:
                break
            length = buf[start + 5] | buf[start + 6] << 8
            end = start + 7 + length
            if len(buf) < end:
                break
            instruction = buf[start + 7]
            del buf[:end]
            if instruction == FAST_SYNC_READ:
                line_free += len(reply) * byte_s
                sleep_until(line_free)
                os.write(master, reply)


# ------------------------------------------------------------------ measuring


@dataclass
class Run:
    responder: str
    baud: int
    wire_timing: bool
    cycles: int
    wall_s: float
    cpu_s: float
    sdk_s: float
    budget_hz: float
    median_cycle_s: float

    @property
    def median_rate_hz(self) -> float:
        return 1.0 / self.median_cycle_s

    @property
    def rate_hz(self) -> float:
        return self.cycles / self.wall_s

    @property
    def cpu_ms(self) -> float:
        return self.cpu_s / self.cycles * 1e3

    @property
    def beyond_sdk_ms(self) -> float:
        return (self.wall_s - self.sdk_s) / self.cycles * 1e3


def _start(responder: str, baud: int, wire_timing: bool) -> tuple[subprocess.Popen, str]:
    if responder == "replay":
        cmd = [sys.executable, str(Path(__file__).resolve()), "--serve-replay", str(baud)]
        if wire_timing:
            cmd.append("--wire-timing")
    else:
        cmd = [sys.executable, "-m", "trunkbot", "virtual-bus", "--baud", str(baud)]
        if wire_timing:
            cmd.append("--wire-timing")
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None
    return proc, proc.stdout.readline().strip()


def _stop(proc: subprocess.Popen) -> None:
    if proc.stdin:
        proc.stdin.close()
    proc.terminate()
    proc.wait(timeout=5)


def measure(responder: str, baud: int, wire_timing: bool, seconds: float) -> Run:
    cfg = load_config()
    jm = JointMap.from_config(cfg)
    proc, port = _start(responder, baud, wire_timing)
    try:
        bus = DynamixelBus.from_config(cfg, port=port, baud=baud,
                                       fast_sync_read=True if responder == "replay" else None)
        bus.open()
        if responder == "emulator":  # the full bring-up, as a motion command does it
            bus.verify_chain()
            bus.configure()
            bus.torque_on_safely()
        sdk = [0.0]
        write_sdk, read_sdk = bus.link.sync_write, bus.link.group_read

        def timed_write(address: int, size: int, params: list[int]) -> tuple[None, int, int]:
            t = time.perf_counter()
            out = write_sdk(address, size, params)
            sdk[0] += time.perf_counter() - t
            return out

        def timed_read(group: Any, fast: bool, blank: dict[int, bytes]
                       ) -> tuple[None, int, int]:
            t = time.perf_counter()
            out = read_sdk(group, fast, blank)
            sdk[0] += time.perf_counter() - t
            return out

        bus.link.sync_write = timed_write  # type: ignore[method-assign]
        bus.link.group_read = timed_read  # type: ignore[method-assign]
        ticks = jm.to_ticks(np.zeros((jm.n_joints, 2)))
        for _ in range(20):  # warm up
            bus.write_goals(ticks)
            bus.read_present()
        sdk[0] = 0.0
        cycles = 0
        durations = []
        t0, c0 = time.perf_counter(), time.process_time()
        end = t0 + seconds
        while time.perf_counter() < end:  # the cycle: write + read
            start = time.perf_counter()
            bus.write_goals(ticks)
            bus.read_present()
            durations.append(time.perf_counter() - start)
            cycles += 1
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if bus.stats.timeouts or bus.stats.crc_errors:
            print(f"note: {responder} {baud}: {bus.stats.timeouts} timeouts, "
                  f"{bus.stats.crc_errors} bad CRCs", file=sys.stderr)
        bus.close(hold=False)
    finally:
        _stop(proc)
    budget = cycle_budget(len(cfg.servos), baud, 0, 0.0, True).max_rate_hz
    return Run(responder, baud, wire_timing, cycles, wall, cpu, sdk[0], budget,
               float(np.median(durations)))


def rig_floor(baud: int, seconds: float, n_servos: int = 40) -> Run:
    """The replay rig with no host code in the loop: the cycle's two packets, built once,
    written with ``os.write`` and the reply read with ``os.read``. What the pseudo-terminal
    and the responder's process leave of the budget on this machine: no host code can beat it.
    """
    from trunkbot.sim.protocol import build_packet

    ids = list(range(1, n_servos + 1))
    goals = b"".join(bytes([i, 0, 8, 0, 0]) for i in ids)  # id + 2048 as 4 bytes
    sync_write = build_packet(0xFE, 0x83, bytes([116, 0, 4, 0]) + goals)
    fast_read = build_packet(0xFE, FAST_SYNC_READ, bytes([132, 0, 4, 0, *ids]))
    reply_len = len(_replay_reply(ids))
    proc, port = _start("replay", baud, True)
    fd = os.open(port, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    durations = []
    try:
        end = time.perf_counter() + seconds
        t0 = time.perf_counter()
        while time.perf_counter() < end:
            start = time.perf_counter()
            os.write(fd, sync_write)
            os.write(fd, fast_read)
            got = 0
            while got < reply_len:
                select.select([fd], [], [], 1.0)
                got += len(os.read(fd, 4096))
            durations.append(time.perf_counter() - start)
        wall = time.perf_counter() - t0
    finally:
        os.close(fd)
        _stop(proc)
    budget = cycle_budget(n_servos, baud, 0, 0.0, True).max_rate_hz
    return Run("no host code", baud, True, len(durations), wall, 0.0, wall, budget,
               float(np.median(durations)))


def joint_map_cost_ms(n: int = 2000) -> float:
    """to_ticks + to_angles of the default trunk: what the controller adds to each cycle."""
    jm = JointMap.from_config(load_config())
    angles = np.full((jm.n_joints, 2), 0.1)
    t = time.perf_counter()
    for _ in range(n):
        angles = jm.to_angles(jm.to_ticks(angles))
    return (time.perf_counter() - t) / n * 1e3


def emulator_cost_ms(n_cycles: int = 200) -> float:
    """Wall time the emulated chain itself spends per cycle (in-process, no pty, no wire)."""
    from trunkbot.sim.chain import Chain
    from trunkbot.sim.clock import RealClock
    from trunkbot.sim.ports import InProcessPort

    cfg = load_config()
    chain = Chain.from_servo_map([(s.id, s.model) for s in cfg.servos], baud=cfg.bus.baud,
                                 clock=RealClock())
    bus = DynamixelBus.from_config(cfg, port=InProcessPort(chain))
    bus.open()
    bus.verify_chain()
    ticks = bus.read_present()
    spent = 0.0
    receive = chain.receive

    def timed(data: bytes, baud: int | None = None) -> list[Any]:
        nonlocal spent
        t = time.perf_counter()
        out = receive(data, baud)
        spent += time.perf_counter() - t
        return out

    chain.receive = timed  # type: ignore[method-assign]
    for _ in range(n_cycles):
        bus.write_goals(ticks)
        bus.read_present()
    bus.close()
    return spent / n_cycles * 1e3


# ------------------------------------------------------------------ report


def report(runs: list[Run], emulator_ms: float, joint_map_ms: float, host: str,
           repeat: int) -> str:
    lines = [
        "# Bus benchmark (benchmarks/bus.py)",
        "",
        f"Machine: {host}.",
        "",
        "Default trunk, 40 servos; one cycle = `write_goals` (one Sync Write of 40 goals) + "
        "`read_present` (one Fast Sync Read of 40 present positions), through dynamixel-sdk "
        "and a pseudo-terminal; the other end runs in its own process. Budget: 596 bytes per "
        "cycle, return delay 0, no USB latency (a pty has none).",
        "",
        "| responder | baud | wire timing | budget (Hz) | loop rate, mean (Hz) | "
        "1 / median cycle (Hz) | of budget (mean / median) | host CPU / cycle (ms) | "
        "beyond SDK calls (ms) |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in runs:
        share = (f"{100 * r.rate_hz / r.budget_hz:.0f} % / "
                 f"{100 * r.median_rate_hz / r.budget_hz:.0f} %") if r.wire_timing else "-"
        host = ("- | -" if r.responder == "no host code" else
                f"{r.cpu_ms:.3f} | {r.beyond_sdk_ms:.3f}")
        lines.append(
            f"| {r.responder} | {r.baud:,} | {'yes' if r.wire_timing else 'no'} | "
            f"{r.budget_hz:.0f} | {r.rate_hz:.0f} | {r.median_rate_hz:.0f} | {share} | "
            f"{host} |")
    lines += [
        "",
        f"The emulated chain itself needs {emulator_ms:.2f} ms per cycle (its Python servo "
        "model, measured in-process), which the emulator rows include and a real chain "
        "does not; the replay rows isolate the host and the wire. The 'no host code' rows "
        "are the replay rig with the cycle's bytes built once and moved with os.write and "
        "os.read: what the pseudo-terminal and the responder's process cost on this machine, "
        "the ceiling for any host code here.",
        "",
        f"Each row is the fastest of {repeat} runs of {runs[0].wall_s:.0f} s. The mean rate "
        "counts every cycle, including those where another process on this machine took the "
        "CPU from the loop or the responder; the median cycle shows the loop when it is not "
        "preempted.",
        "",
        "Host CPU is this process's CPU time per cycle (the bus's PortHandler sleeps in "
        "`select` while the reply is on the wire instead of spinning like the SDK's own); "
        "'beyond SDK calls' is the wall time of the cycle outside dynamixel-sdk calls "
        "(packing goals, unpacking positions, the lock, retry bookkeeping). The controller's "
        f"JointMap conversions (to_ticks + to_angles) add {joint_map_ms:.3f} ms per cycle.",
        "",
    ]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="per run (default 3)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs per row; the fastest is kept (default 3)")
    parser.add_argument("--out", type=Path, default=HERE / "results" / "bus.md")
    parser.add_argument("--serve-replay", type=int, metavar="BAUD", help=argparse.SUPPRESS)
    parser.add_argument("--wire-timing", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve_replay:
        serve_replay(args.serve_replay, args.wire_timing, 40)
        return 0
    host = describe("dynamixel-sdk")
    rows = [("replay", 1_000_000, False)] + [
        (responder, baud, True) for responder in ("replay", "emulator")
        for baud in (1_000_000, 4_000_000)]
    runs = []
    for responder, baud, wire in rows:
        tries = [measure(responder, baud, wire, args.seconds) for _ in range(args.repeat)]
        runs.append(max(tries, key=lambda r: r.rate_hz))
    for baud in (1_000_000, 4_000_000):
        tries = [rig_floor(baud, args.seconds) for _ in range(args.repeat)]
        runs.append(max(tries, key=lambda r: r.rate_hz))
    text = report(runs, emulator_cost_ms(), joint_map_cost_ms(), host, args.repeat)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
