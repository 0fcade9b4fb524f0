"""Real-time dry runs of the control loop: achieved rate, jitter and missed deadlines.

Each run plays the same 4 s motion of the default 40-servo trunk on the emulated chain in real
time with wire timing (bytes × 10 / baud on the pseudo-terminal), through the real
dynamixel-sdk, at:
- 100 Hz (the default control rate), at 1 Mbps and 4 Mbps;
- the highest rate the bus budget allows at 1 Mbps and at 4 Mbps.

Run:  python benchmarks/loop.py [--seconds 4] [--out benchmarks/results/loop.md]

The emulator runs in the same process as the controller (as in `trunkbot feed --dry-run
--realtime`), so the host cost here includes the emulated servos' work: on hardware the loop
has the whole CPU to itself. Figures from one run are comparable with each other; across
machines compare ratios (achieved / target).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
from machine import describe

import trunkbot
from trunkbot.execute import Target, run_trajectory
from trunkbot.hardware.budget import cycle_budget
from trunkbot.motion.trajectory import Phase, Trajectory


def motion(trunk: trunkbot.Trunk, seconds: float) -> Trajectory:
    """Straight -> a reached pose -> straight, smooth, sampled at 200 Hz."""
    goal = trunk.reach([0.3, 0.1, -0.5]).angles
    t = np.linspace(0.0, seconds, int(seconds * 200) + 1)
    s = np.sin(np.pi * t / seconds) ** 2
    return Trajectory(t, s[:, None, None] * goal[None], (Phase("bench", 0.0, seconds),))


def one_run(trunk: trunkbot.Trunk, traj: Trajectory, baud: int, rate_hz: float) -> dict:
    cfg = trunk.config
    cfg = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, baud=baud, rate_hz=rate_hz))
    ex = run_trajectory(cfg, traj, Target(dry_run=True, realtime=True))
    r = ex.report
    cycles = r.telemetry.cycle_ms
    return {
        "baud": baud, "target_hz": rate_hz, "achieved_hz": r.loop.rate_hz,
        "missed": r.loop.missed, "cycles": r.loop.cycles,
        "p50_ms": float(np.percentile(cycles, 50)), "p99_ms": float(np.percentile(cycles, 99)),
        "max_ms": float(cycles.max()), "completed": r.completed,
        "retries": ex.bus_stats.get("retries", 0),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--out", default="benchmarks/results/loop.md")
    args = ap.parse_args()
    trunk = trunkbot.load()
    traj = motion(trunk, args.seconds)
    n = len(trunk.config.servos)
    rows = []
    for baud in (1_000_000, 4_000_000):
        budget = cycle_budget(n, baud, 0, 0.0, True)
        for rate in (100.0, math.floor(budget.max_rate_hz)):
            row = one_run(trunk, traj, baud, rate)
            row["budget_hz"] = budget.max_rate_hz
            rows.append(row)
            print(f"  {baud / 1e6:g} Mbps at {rate:g} Hz: {row['achieved_hz']:.1f} Hz, "
                  f"{row['missed']} missed", file=sys.stderr)
    lines = [
        "| baud | target Hz | budget Hz | achieved Hz | achieved / target | missed "
        "| p50 cycle ms | p99 cycle ms | max cycle ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['baud'] / 1e6:g} Mbps | {r['target_hz']:g} | {r['budget_hz']:.0f} "
            f"| {r['achieved_hz']:.1f} | {r['achieved_hz'] / r['target_hz']:.2f} "
            f"| {r['missed']} / {r['cycles']} | {r['p50_ms']:.2f} | {r['p99_ms']:.2f} "
            f"| {r['max_ms']:.2f} |")
    text = (f"Real-time dry runs, 40 servos, wire timing, {args.seconds:g} s motion.\n"
            f"Machine: {describe('dynamixel-sdk')}\n\n" + "\n".join(lines) + "\n")
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
