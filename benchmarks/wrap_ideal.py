"""The apple wrap with perfect servos: does the planned wrap itself hold the apple?

    nice .venv/bin/python benchmarks/wrap_ideal.py   # writes benchmarks/results/wrap-ideal.md

The physics dry run of `trunkbot feed apple --scene table` exits 6 (docs/physics.md). This
separates the two possible reasons: the servos (lag, sag, swing after a stop) or the wrap the
planner makes. The feed is planned as the command plans it (squeeze included) and played on the
same exported MuJoCo model (`trunkbot.export`: flesh spheres, table, the apple as a free body,
the same contact and friction parameters) by ideal joints: computed-torque control (the model's
own mass matrix and gravity, the plan's velocity and acceleration as feedforward, 5 Hz
bandwidth) with the servos' friction and back-EMF taken out. The joints then follow the plan to
within a tenth of a degree, so what the apple does is the wrap's doing. The apple moves only by
contacts.

Reported every 0.1 s around the grasp: which flesh spheres are within 10 mm of the apple, their
gap (negative: pressing into it), their bearing around the apple seen from above (x = 0°) and
their elevation above its centre; then the apple's fate.
"""

from __future__ import annotations

import argparse
import datetime as dt
from pathlib import Path

import mujoco
import numpy as np
from machine import describe

import trunkbot
from trunkbot.cli import build_parser
from trunkbot.commands.feed import physics_scene
from trunkbot.commands.plan import make_plan
from trunkbot.export.bodies import trunk_bodies
from trunkbot.export.mjcf import to_mjcf

HERE = Path(__file__).resolve().parent
BANDWIDTH_HZ = 5.0
NEAR_M = 0.01


def reach_table(trunk, plan) -> list[str]:
    """For each point a wrap could start from: the arc P_first..P_N would cover around the
    apple (each segment covers l_i / (r + w_i) of its ring, the flesh 4 mm off the food) and
    whether the trunk up to P_first reaches the nearest point of its ring (at the height where
    its flesh clears the table) from the root."""
    model = trunk.model
    c = np.asarray(plan.food_start_m, dtype=float)
    r, top = plan.food.radius_m, plan.table.top_z_m
    w, lengths, p0 = model.radii, model.lengths, model.base_position
    along = np.concatenate([[0.0], np.cumsum(lengths)])
    rows = []
    for first in range(model.n // 4, model.n - 2):
        ring = r + (w[first:-1] + w[first + 1:]) / 2 + 0.004
        arc = np.degrees((lengths[first:] / ring).sum())
        toward = (c[:2] - p0[:2]) / np.linalg.norm(c[:2] - p0[:2])
        near = np.append(c[:2] - toward * (r + w[first] + 0.004),
                         max(c[2], top + w[first] + 0.006))
        need = float(np.linalg.norm(near - p0))
        rows.append(f"| P{first} | {w[first] * 1000:.0f} | {arc:.0f}° | {need:.3f} | "
                    f"{along[first]:.3f} | {'yes' if along[first] >= need else 'no'} |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "results" / "wrap-ideal.md")
    args = ap.parse_args()
    trunk, plan = make_plan(build_parser().parse_args(
        ["feed", "apple", "--scene", "table", "--dry-run"]))
    scene = physics_scene(argparse.Namespace(scene="table"), plan)
    m = mujoco.MjModel.from_xml_string(to_mjcf(trunk_bodies(trunk.config), scene.bodies))
    d = mujoco.MjData(m)
    n = trunk.n_joints
    names = [f"j{i}_{r}" for i in range(n) for r in ("head", "pitch")]
    qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in names])
    dof = np.array([m.jnt_dofadr[m.joint(j).id] for j in names])
    m.dof_damping[dof] = 0.0  # ideal servos: no back-EMF, no gear friction
    m.dof_frictionloss[dof] = 0.0
    traj = plan.trajectory
    angles = traj.angles.reshape(traj.times.size, -1)

    def planned(t: float) -> np.ndarray:
        return np.array([np.interp(t, traj.times, angles[:, j]) for j in range(angles.shape[1])])

    food = m.body("food0_apple").id
    food_geom, table = m.geom("food0_apple").id, m.geom("table").id
    flesh = [m.geom(f"flesh{i}").id for i in range(n + 1)]
    radius = float(m.geom_size[food_geom][0])
    d.qpos[qadr] = angles[0]
    mujoco.mj_forward(m, d)
    rest = d.xpos[food].copy()
    w = 2 * np.pi * BANDWIDTH_HZ
    h = m.opt.timestep
    grasp = next(k.t_s for k in plan.key_poses if k.name == "wrapped")
    lift = next(k.t_s for k in plan.key_poses if k.name == "lift")
    rows, worst_err, highest, closest, pressed = [], 0.0, -np.inf, np.inf, 0.0
    full = np.zeros((m.nv, m.nv))
    t, step = 0.0, 0
    while t < traj.times[-1]:
        q0, q1, q2 = planned(t), planned(t + h), planned(t + 2 * h)
        err = q0 - d.qpos[qadr]
        worst_err = max(worst_err, float(np.abs(err).max()))
        acc = np.zeros(m.nv)
        acc[dof] = (q2 - 2 * q1 + q0) / h**2 + w * w * err + 2 * w * ((q1 - q0) / h - d.qvel[dof])
        mujoco.mj_fullM(m, d, full)
        d.qfrc_applied[dof] = (full @ acc)[dof] + d.qfrc_bias[dof]
        mujoco.mj_step(m, d)
        t, step = t + h, step + 1
        p = d.xpos[food]
        highest = max(highest, float(p[2] - rest[2]))
        closest = min(closest, float(np.linalg.norm(p - scene.mouth)))
        for c in d.contact[:d.ncon]:
            if food_geom in (c.geom1, c.geom2) and table not in (c.geom1, c.geom2):
                pressed = max(pressed, -float(c.dist))
        if grasp - 0.3 <= t <= lift + 0.3 and step % 25 == 0:
            near = []
            for i, g in enumerate(flesh):
                v = d.geom_xpos[g] - p
                gap = float(np.linalg.norm(v)) - float(m.geom_size[g][0]) - radius
                if gap < NEAR_M:
                    bearing = np.degrees(np.arctan2(v[1], v[0]))
                    elev = np.degrees(np.arcsin(v[2] / np.linalg.norm(v)))
                    near.append(f"P{i} {gap * 1000:+.1f} mm {bearing:.0f}°/{elev:.0f}°")
            rows.append(f"| {t:.2f} | {(p[2] - rest[2]) * 1000:+.1f} | "
                        f"{'; '.join(near) or '—'} |")
    final = d.xpos[food]
    moved = float(np.linalg.norm(final[:2] - rest[:2]))
    text = f"""# The apple wrap with ideal servos

`nice .venv/bin/python benchmarks/wrap_ideal.py` ({dt.date.today().isoformat()}, trunkbot
{trunkbot.__version__}); machine: {describe("mujoco")}.

`feed apple --scene table --dry-run` planned as the command plans it (squeeze included:
wrapped at {grasp:.2f} s, lift from {lift:.2f} s, at the mouth at {plan.eaten_s:.2f} s), played on
the exported MuJoCo model by ideal joints (computed torque, {BANDWIDTH_HZ:g} Hz, the plan's
velocity and acceleration fed forward, no servo friction or back-EMF). Worst joint error over
the whole feed: {np.degrees(worst_err):.2f}°.

Flesh spheres within {NEAR_M * 1000:.0f} mm of the apple (gap, bearing around the apple from
above / elevation above its centre), from 0.3 s before the wrap closes to 0.3 s after the lift
starts:

| t s | apple rise mm | flesh near the apple |
|---|---|---|
""" + "\n".join(rows) + f"""

- deepest the flesh pressed into the apple: {pressed * 1000:.1f} mm
- the apple's highest rise above where it lay: {highest * 1000:.1f} mm (lifted: > 10 mm)
- closest to the mouth: {closest * 1000:.0f} mm; at the end it lies {moved * 1000:.0f} mm from
  where it was, {(final[2] - rest[2]) * 1000:+.1f} mm in height

## Which wrap could hold it

Friction holds the apple only between flesh on opposite sides of it, more than 180° around it.
A wrap from P_first to the tip covers, around the apple, each segment's length over the radius
of its ring (r + w + 4 mm); P_first must also reach that ring from the root (its nearest point,
with the flesh clear of the table top):

| wrap from | flesh w mm | arc around the apple | P_first needs m | trunk up to it m | reaches |
|---|---|---|---|---|---|
""" + "\n".join(reach_table(trunk, plan)) + "\n"
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
