"""Physics benchmark: how fast a physics dry run is, and what torque the servos really give.

    nice .venv/bin/python benchmarks/physics.py     # writes benchmarks/results/physics.md
    nice .venv/bin/python benchmarks/physics.py --baseline REV   # also: before/after

Speed. The README's main feed (`feed apple --scene table --dry-run`) is planned once, as the
command plans it, and run ``--repeats`` times each through the real bus on the
emulated chain in virtual time: kinematic (the ideal position loop) and `--physics` (MuJoCo,
the firmware's position loop). For each run: the motion's virtual duration, the wall time and
the process CPU time of the whole run (bring-up included; every thread: the emulator serves
the pty from a thread), the CPU time of the motion loop alone, and their ratios, the real-time
factors. The machine is shared: the CPU-time ratio is the figure that does not depend on the
other processes, and the one the goal (>= 5x) is judged by; the wall ratio is shown with the
load average.

Before/after (``--baseline REV``): the physics run of the same feed, timed the same way, by
the trunkbot of git revision REV and by the working tree's, each in its own fresh process
(``python -S``, the package from that source, the same installed libraries), alternating
for ``--rounds`` rounds, so both meet the same machine load.

Torque. For the plan of every food of the built-in table scene, the static load check's
estimate (`trunkbot.behaviors.load.gravity_torques`: gravity on the plan's poses, the gripper
at the tip, the food while it is held) against the largest torque each servo's motor gave in
the physics run of the same plan (drive minus back-EMF at the shaft, stall-limited), per servo
class (model), as fractions of stall torque; and, for the main feed, per servo.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import statistics
import subprocess
import sys
import sysconfig
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
from machine import describe

import trunkbot
from trunkbot.behaviors.foods import load_scene
from trunkbot.behaviors.load import gravity_torques, segment_masses, stall_torques, tip_mass_kg
from trunkbot.cli import build_parser
from trunkbot.commands.feed import physics_scene
from trunkbot.commands.plan import make_plan
from trunkbot.controller import Controller
from trunkbot.errors import TrunkbotError
from trunkbot.execute import Target, run_trajectory

HERE = Path(__file__).resolve().parent
SCENE = "table"


def feed_plan(kind: str):
    """(trunk, plan) exactly as `trunkbot feed KIND --scene table --dry-run` plans it (the
    gripper channel and its dwells included)."""
    return make_plan(build_parser().parse_args(["feed", kind, "--scene", SCENE, "--dry-run"]))


def timed_run(trunk, plan, use_physics: bool, check_grip: bool = False) -> dict[str, object]:
    target = Target(dry_run=True, physics=use_physics)
    scene = physics_scene(argparse.Namespace(scene=SCENE), plan) if use_physics else None
    loop = {"cpu_s": 0.0}
    original = Controller.run

    def counted(self, trajectory):  # the motion loop's own CPU time (the whole process)
        t0 = time.process_time()
        try:
            return original(self, trajectory)
        finally:
            loop["cpu_s"] += time.process_time() - t0

    Controller.run = counted
    try:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        ex = run_trajectory(trunk.config, plan.trajectory, target, check_grip=check_grip,
                            dry_run_start=plan.trajectory.angles[0], physics_scene=scene)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    finally:
        Controller.run = original
    virtual = float(ex.report.telemetry.t_s[-1])
    return {"virtual_s": virtual, "wall_s": wall, "cpu_s": cpu, "loop_cpu_s": loop["cpu_s"],
            "completed": ex.report.completed, "stopped": ex.report.stopped,
            "physics": ex.physics}


def static_worst(trunk, plan) -> np.ndarray:
    """(N, 2) N·m: the largest |gravity torque| of each servo along the plan, as the static
    load check counts it (the gripper at the tip, the food from the grasp to the mouth)."""
    model = trunk.model
    masses = segment_masses(trunk.config)
    tip = tip_mass_kg(trunk.config)
    grasp = next((k.t_s for k in plan.key_poses if k.name in ("grasp", "wrapped")), None)
    food_m = np.nan_to_num(np.asarray(plan.food_m, dtype=float))
    worst = np.zeros((trunk.n_joints, 2))
    traj = plan.trajectory
    for k in range(0, traj.times.size, 5):
        t = traj.times[k]
        held = grasp is not None and grasp <= t <= plan.eaten_s
        tau = gravity_torques(model, traj.angles[k], masses,
                              plan.food.mass_kg if held else 0.0, food_m[k] if held else None,
                              tip)
        worst = np.maximum(worst, np.abs(tau))
    return worst


def _tabulate(runs: dict[str, list[dict[str, object]]]):
    """The runs' table rows, their medians as summary lines, and the median function
    (name, 'wall_s' | 'cpu_s' | 'loop_cpu_s') -> x real time."""
    lines = []
    for name, rs in runs.items():
        for k, r in enumerate(rs):
            lines.append(f"| {name} | {k + 1} | {r['virtual_s']:.2f} | {r['wall_s']:.2f} | "
                         f"{r['cpu_s']:.2f} | {r['loop_cpu_s']:.2f} | "
                         f"{r['virtual_s'] / r['wall_s']:.1f}x | "
                         f"{r['virtual_s'] / r['cpu_s']:.1f}x | "
                         f"{r['virtual_s'] / r['loop_cpu_s']:.1f}x |")

    def median(name: str, key: str) -> float:
        return statistics.median(r["virtual_s"] / r[key] for r in runs[name])

    summary = "\n".join(
        f"- {name}: median {median(name, 'cpu_s'):.1f}x real time by CPU "
        f"({median(name, 'loop_cpu_s'):.1f}x for the motion loop alone), "
        f"{median(name, 'wall_s'):.1f}x by wall clock" for name in runs)
    return lines, summary, median


def speed_section(trunk, plan, repeats: int) -> tuple[str, dict[str, object]]:
    runs: dict[str, list[dict[str, object]]] = {"kinematic": [], "physics": []}
    loads = [os.getloadavg()[0]]
    for _ in range(repeats):
        runs["kinematic"].append(timed_run(trunk, plan, False, check_grip=True))
        runs["physics"].append(timed_run(trunk, plan, True, check_grip=True))
        loads.append(os.getloadavg()[0])
    lines, summary, median = _tabulate(runs)
    goal = median("physics", "cpu_s")
    summary += (f"\n- the goal, the physics run at >= 5x real time by CPU: "
                f"{'met' if goal >= 5.0 else 'not met'} ({goal:.1f}x)")
    text = f"""## Speed: the README's main feed

`feed apple --scene {SCENE} --dry-run`, planned once ({len(plan.trajectory.times)} samples at
{trunk.config.bus.rate_hz:g} Hz), each run through the real bus on the emulated chain in
virtual time. x real time = the motion's virtual duration / the run's time: wall, the
process's CPU time over all its threads (bring-up included), or the CPU time of the motion
loop alone. Load average (1 min) over the runs: {min(loads):.1f}–{max(loads):.1f} on
{os.cpu_count()} CPUs, so wall time is shared; the CPU ratio is the fair figure.

| run | # | virtual s | wall s | CPU s | loop CPU s | x real time (wall) | x (CPU) | x (loop CPU) |
|---|---|---|---|---|---|---|---|---|
""" + "\n".join(lines) + "\n\n" + summary + "\n"
    return text, runs["physics"][0]


def speed_json(repeats: int) -> None:
    """``--speed-json``: plan the main feed and print its physics runs' timings (JSON)."""
    trunk, plan = feed_plan("apple")
    runs = [timed_run(trunk, plan, True, check_grip=True) for _ in range(repeats)]
    print(json.dumps([{k: r[k] for k in ("virtual_s", "wall_s", "cpu_s", "loop_cpu_s")}
                      for r in runs]))


def timed_elsewhere(source: Path, repeats: int) -> list[dict[str, float]]:
    """The physics runs of ``speed_json`` in a fresh process whose ``trunkbot`` is the one in
    ``source`` (-S: no .pth files, so not the editable install; the same site-packages)."""
    paths = dict.fromkeys([str(source), sysconfig.get_paths()["purelib"],
                           sysconfig.get_paths()["platlib"]])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    out = subprocess.run([sys.executable, "-S", str(Path(__file__).resolve()), "--speed-json",
                          str(repeats)], env=env, check=True, capture_output=True, text=True,
                         timeout=1200).stdout
    return json.loads(out.strip().splitlines()[-1])


def baseline_section(rev: str, rounds: int) -> str:
    """Before/after: REV's trunkbot against the working tree's, alternating."""
    root = HERE.parent
    sha = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", rev], check=True,
                         capture_output=True, text=True).stdout.strip()
    runs: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        archive = Path(tmp) / "src.tar"
        subprocess.run(["git", "-C", str(root), "archive", "-o", str(archive), sha, "trunkbot"],
                       check=True)
        with tarfile.open(archive) as tar:
            tar.extractall(Path(tmp) / "before", filter="data")
        for _ in range(rounds):
            runs["before"] += timed_elsewhere(Path(tmp) / "before", 2)
            runs["after"] += timed_elsewhere(root, 2)
            loads.append(os.getloadavg()[0])
    lines, summary, _ = _tabulate(runs)
    cpu = {name: statistics.median(r["cpu_s"] for r in rs) for name, rs in runs.items()}
    summary += (f"\n- CPU per run, median: {cpu['before']:.2f} s before, {cpu['after']:.2f} s "
                f"after ({1 - cpu['after'] / cpu['before']:.0%} less)")
    return f"""## Before and after: {sha} against this tree

The physics run of the same feed, by the trunkbot of {sha} ("before") and by this tree's
("after"), each in a fresh process (planning included there, not timed), alternating for
{rounds} rounds of two runs each. Load average (1 min): {min(loads):.1f}–{max(loads):.1f}.

| code | # | virtual s | wall s | CPU s | loop CPU s | x real time (wall) | x (CPU) | x (loop CPU) |
|---|---|---|---|---|---|---|---|---|
""" + "\n".join(lines) + "\n\n" + summary + "\n"


def torque_section(trunk, scene, main_food: str, main_run: dict[str, object]) -> str:
    stall = stall_torques(trunk.config)
    models = sorted({s.model for s in trunk.config.servos},
                    key=lambda m: -max(stall[s.joint, 0 if s.role == "head" else 1]
                                       for s in trunk.config.servos if s.model == m))
    cells: dict[str, dict[str, str]] = {}
    outcomes = []
    per_servo = None
    for kind in dict.fromkeys(it.kind for it in scene.items):
        try:
            _, plan = feed_plan(kind)
        except TrunkbotError as exc:
            outcomes.append(f"- {kind}: not planned ({exc})")
            continue
        run = main_run if kind == main_food else timed_run(trunk, plan, True,
                                                           check_grip=True)
        phys = run["physics"]
        food = phys["food"]
        stop = "" if run["stopped"] is None else f", stopped: {run['stopped'][:90]}"
        outcomes.append(f"- {kind} ({plan.grasp}): completed {run['completed']}{stop}; "
                        f"{food['fate']}, eaten {food['eaten']}; tip sag up to "
                        f"{phys['tip_sag_max_m'] * 1000:.0f} mm")
        static = static_worst(trunk, plan) / stall
        given = np.array([s["worst_torque_fraction"] for s in phys["servos"]]).reshape(-1, 2)
        cells[kind] = {}
        for model in models:
            mask = np.zeros_like(static, dtype=bool)
            for s in trunk.config.servos:
                if s.model == model:
                    mask[s.joint, 0 if s.role == "head" else 1] = True
            cells[kind][model] = (f"{static[mask].max():.0%} → {given[mask].max():.0%}")
        if kind == main_food:
            per_servo = (static, given, phys)
    foods = list(cells)
    header = "| servo class | " + " | ".join(foods) + " |"
    rows = [f"| {m} ({sum(s.model == m for s in trunk.config.servos)}) | "
            + " | ".join(cells[f][m] for f in foods) + " |" for m in models]
    text = f"""## Torque: the static estimate against physics, same plan

Each cell: the worst servo of that class, static estimate → physics, as fractions of stall
torque. Static: the load check's gravity torque on the plan's poses (gripper at the tip, the
food from the grasp to the mouth; no inertia, no friction, no servo lagging its profile).
Physics: the largest torque the motor gave while the dry run played the same plan (drive minus
back-EMF; a servo at 100 % was asked for more than it has).

{header}
|---|{"---|" * len(foods)}
""" + "\n".join(rows) + "\n\nThe physics runs:\n" + "\n".join(outcomes) + "\n"
    if per_servo is not None:
        static, given, phys = per_servo
        lines = []
        for k, s in enumerate(phys["servos"]):
            j, r = divmod(k, 2)
            lines.append(f"| {s['servo']} | {stall[j, r]:.2f} | {static[j, r]:.0%} | "
                         f"{given[j, r]:.0%} | {s['worst_tracking_deg']:.1f} |")
        text += f"""
### Per servo, the main feed ({main_food})

| servo | stall N·m | static / stall | physics / stall | worst tracking deg |
|---|---|---|---|---|
""" + "\n".join(lines) + "\n"
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="runs of each kind (default 3)")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "physics.md")
    ap.add_argument("--baseline", metavar="REV",
                    help="also time git revision REV's trunkbot against this tree's")
    ap.add_argument("--rounds", type=int, default=3, help="before/after rounds (default 3)")
    ap.add_argument("--speed-json", type=int, metavar="N", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.speed_json:
        speed_json(args.speed_json)
        return
    trunk, plan = feed_plan("apple")
    scene = load_scene(SCENE)
    speed, main_run = speed_section(trunk, plan, max(1, args.repeats))
    torque = torque_section(trunk, scene, "apple", main_run)
    if args.baseline:
        speed += "\n" + baseline_section(args.baseline, max(1, args.rounds))
    text = (f"""# Physics dry runs: speed and torque

`nice .venv/bin/python benchmarks/physics.py` ({dt.date.today().isoformat()}, trunkbot
{trunkbot.__version__}); machine: {describe("mujoco", "dynamixel-sdk")}.

""" + speed + "\n" + torque)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
