"""Physics benchmark: how fast a physics dry run is, and what torque the servos really give.

    nice .venv/bin/python benchmarks/physics.py     # writes benchmarks/results/physics.md

The README's main feed (`feed apple --scene table --dry-run`) is planned once (load check off,
as a dry run does) and run twice through the real bus on the emulated chain in virtual time:
kinematic (the ideal position loop) and `--physics` (MuJoCo, the firmware's position loop).
For each: the motion's virtual duration, the wall time and the process CPU time of the run
(every thread: the emulator runs on the pty thread), and their ratio, the real-time factor.
The machine is shared: CPU time is the figure that does not depend on the other processes.

The torque table compares, for every servo, the static gravity estimate along the plan
(`trunkbot.behaviors.load.gravity_torques`, the static load check, no payload) with the
largest torque its motor gave in physics (the drive minus back-EMF at the shaft; stall-limited).
"""

from __future__ import annotations

import argparse
import datetime as dt
import time
from pathlib import Path

import numpy as np
from machine import describe

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import load_scene
from trunkbot.behaviors.load import gravity_torques, segment_masses, stall_torques
from trunkbot.commands.feed import physics_scene
from trunkbot.execute import Target, run_trajectory
from trunkbot.sim import physics

HERE = Path(__file__).resolve().parent


def timed_run(trunk, plan, use_physics: bool) -> dict[str, object]:
    target = Target(dry_run=True, physics=use_physics)
    scene = physics_scene(argparse.Namespace(scene="table"), plan) if use_physics else None
    spent = {"s": 0.0}
    original = physics.PhysicsWorld._advance

    def counted(self, now):  # the physics' own share of the run
        t0 = time.process_time()
        original(self, now)
        spent["s"] += time.process_time() - t0

    physics.PhysicsWorld._advance = counted
    try:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        ex = run_trajectory(trunk.config, plan.trajectory, target,
                            dry_run_start=plan.trajectory.angles[0], physics_scene=scene)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    finally:
        physics.PhysicsWorld._advance = original
    virtual = float(ex.report.telemetry.t_s[-1])
    return {"virtual_s": virtual, "wall_s": wall, "cpu_s": cpu, "physics_cpu_s": spent["s"],
            "completed": ex.report.completed, "stopped": ex.report.stopped,
            "physics": ex.physics}


def static_worst(trunk, plan) -> np.ndarray:
    """(N, 2) N·m: the largest |gravity torque| of each servo along the plan."""
    masses = segment_masses(trunk.config)
    worst = np.zeros((trunk.n_joints, 2))
    for q in plan.trajectory.angles[::5]:
        worst = np.maximum(worst, np.abs(gravity_torques(trunk.model, q, masses)))
    return worst


def main() -> None:
    trunk = trunkbot.load()
    plan = plan_feed(trunk.model, "apple", scene=load_scene("table"),
                     options=FeedOptions(load_check="warn"))
    kin = timed_run(trunk, plan, False)
    phys = timed_run(trunk, plan, True)
    static = static_worst(trunk, plan)
    stall = stall_torques(trunk.config)
    rows = []
    for k, s in enumerate(phys["physics"]["servos"]):
        j, r = divmod(k, 2)
        given = s["worst_torque_fraction"] * stall[j, r]
        rows.append(f"| {s['servo']} | {stall[j, r]:.2f} | {static[j, r]:.2f} | "
                    f"{static[j, r] / stall[j, r]:.0%} | {given:.2f} | "
                    f"{s['worst_torque_fraction']:.0%} | {s['worst_tracking_deg']:.1f} |")

    def line(name: str, r: dict[str, object]) -> str:
        return (f"| {name} | {r['virtual_s']:.2f} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | "
                f"{r['physics_cpu_s']:.2f} | {r['virtual_s'] / r['wall_s']:.1f}x | "
                f"{r['virtual_s'] / r['cpu_s']:.1f}x |")

    p = phys["physics"]
    food = p["food"]
    stopped = "" if phys["stopped"] is None else f" (stopped: {phys['stopped']})"
    header = ("| servo | stall N·m | static worst N·m | static / stall | physics worst N·m | "
              "physics / stall | worst tracking deg |")
    text = f"""# Physics dry runs: speed and torque

`nice .venv/bin/python benchmarks/physics.py` ({dt.date.today().isoformat()}); machine:
{describe("mujoco", "dynamixel-sdk")}.

The README's main feed, `feed apple --scene table --dry-run`, planned once
({len(plan.trajectory.times)} samples at {trunk.config.bus.rate_hz:g} Hz), run through the real
bus on the emulated chain in virtual time. Real-time factor = the motion's virtual duration /
the run's time (wall, or the process's CPU time over all its threads; the machine is shared, so
wall time depends on the other processes).
"physics" is the CPU time spent stepping MuJoCo and the firmware model.

| run | virtual s | wall s | CPU s | physics CPU s | x real time (wall) | x real time (CPU) |
|---|---|---|---|---|---|---|
{line("kinematic", kin)}
{line("physics", phys)}

Physics run: completed {phys["completed"]}{stopped};
the apple {food["fate"]}, eaten {food["eaten"]}, closest flesh-to-apple gap
{food["trunk_gap_min_m"]} m; tip sag against the plan up to {p["tip_sag_max_m"]:.3f} m at
t={p["tip_sag_t_s"]:.2f} s.

## Torque: static estimate against physics, same plan

Static: the largest gravity torque of the plan's poses (the load check's estimate, no payload,
no inertia). Physics: the largest torque the motor gave (stall-limited, so a servo at 100 % was
asked for more than it has). Tracking: the servo's worst |profile - present|.

{header}
|---|---|---|---|---|---|---|
""" + "\n".join(rows) + "\n"
    out = HERE / "results" / "physics.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
