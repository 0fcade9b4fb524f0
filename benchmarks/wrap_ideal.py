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
import itertools
from pathlib import Path

import mujoco
import numpy as np
from machine import describe

import trunkbot
from trunkbot import ik
from trunkbot.cli import build_parser
from trunkbot.commands.feed import physics_scene
from trunkbot.commands.plan import make_plan
from trunkbot.export.bodies import trunk_bodies
from trunkbot.export.mjcf import to_mjcf

HERE = Path(__file__).resolve().parent
# Ideal joints, but as stiff as servos: computed torque's stiffness is the mass matrix times
# (2π·f)², and at 5 Hz the light tip joints would hold a squeeze with a hundredth of an N·m/rad
# where their XL330s' position loops give about 3.5 (e-manual gains, P 1170).
BANDWIDTH_HZ = 15.0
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


def ring_goals(model, c, r, top, first, b0_deg, turn, gap=0.004, clear=0.012):
    """Goals for every point P_first..P_N on its ring (r + w + gap) round the food, each as
    far round from the last as a taut chord (0.95 of the segment) reaches, starting at the
    bearing ``b0_deg``, going round anticlockwise seen from above (``turn`` 1) or clockwise
    (-1); each flesh sphere ``clear`` above the table top. Returns the goals and the arc
    (degrees) from the first goal to the last."""
    w, lengths = model.radii, model.lengths
    b = np.radians(b0_deg)
    goals, last = [], None
    for k in range(first, model.n + 1):
        ring = r + w[k] + gap
        if last is not None:
            prev = r + w[last] + gap
            chord = 0.95 * lengths[last]
            b += turn * np.arccos(np.clip((ring**2 + prev**2 - chord**2) / (2 * ring * prev),
                                          -1, 1))
        z = max(c[2], top + w[k] + clear)
        goals.append(ik.Goal(k, np.array([c[0] + ring * np.cos(b), c[1] + ring * np.sin(b), z])))
        last = k
    return goals, abs(np.degrees(b) - b0_deg)


def pincer(model, q, c, r, first, depth):
    """The two ends of the wrap (P_first and the tip) moved towards each other along the
    horizontal chord between them until their flesh is ``depth`` inside the food's surface:
    a squeeze at the arc's ends (pressing the arc's middle pushes the food out of its open
    side)."""
    p = model.fk(q)
    u = p[model.n] - p[first]
    u[2] = 0.0
    u /= np.linalg.norm(u)
    out = []
    for k, d in ((first, u), (model.n, -u)):
        v = p[k] - c
        reach = r + model.radii[k] - depth
        b = v @ d
        s = -b - np.sqrt(max(b * b - (v @ v - reach * reach), 0.0))
        out.append(ik.Goal(k, p[k] + d * max(s, 0.0)))
    return out


def play_long_wrap(trunk, plan, scene, first, b0_deg, turn, depth, cone, bandwidth_hz):
    """Above the food -> wrapped -> squeezed (pincer) -> lifted 8 cm, then 20 cm, each a
    min-jerk move between IK poses, played by the ideal joints on the exported model with
    ``cone`` ('elliptic' with impratio 10, as exported; 'pyramidal': MuJoCo's defaults).
    Returns one row of the results table."""
    model = trunk.model
    c = np.asarray(plan.food_start_m, dtype=float)
    r, top = plan.food.radius_m, plan.table.top_z_m
    goals, arc = ring_goals(model, c, r, top, first, b0_deg, turn)

    def solve(gl, start):
        return ik.solve(model, gl, method="dls", start=start, tol=1e-3).angles

    def up(gl, h):
        return [ik.Goal(g.point, g.position + np.array([0.0, 0.0, h])) for g in gl]

    q_above = solve(up(goals, 0.10), np.zeros((model.n, 2)))
    q_half = solve(up(goals, 0.05), q_above)
    q_wrap = solve(goals, q_half)
    q_sq = solve(pincer(model, q_wrap, c, r, first, depth), q_wrap)
    held = model.fk(q_sq)
    lift = [[ik.Goal(k, held[k] + np.array([0.0, 0.0, h])) for k in range(first, model.n + 1)]
            for h in (0.08, 0.20)]
    q_l1 = solve(lift[0], q_sq)
    q_l2 = solve(lift[1], q_l1)
    keys = [(0.0, q_above), (1.0, q_above), (2.0, q_half), (3.0, q_wrap), (3.3, q_wrap),
            (4.0, q_sq), (4.3, q_sq), (5.5, q_l1), (7.0, q_l2), (8.0, q_l2)]
    xml = to_mjcf(trunk_bodies(trunk.config), scene.bodies)
    if cone == "pyramidal":
        xml = xml.replace(' cone="elliptic" impratio="10"', "")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    names = [f"j{i}_{s}" for i in range(model.n) for s in ("head", "pitch")]
    qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in names])
    dof = np.array([m.jnt_dofadr[m.joint(j).id] for j in names])
    m.dof_damping[dof] = 0.0
    m.dof_frictionloss[dof] = 0.0

    def planned(t):
        for (t0, a), (t1, b) in itertools.pairwise(keys):
            if t <= t1:
                s = min(1.0, max(0.0, (t - t0) / (t1 - t0)))
                return (a + (10 * s**3 - 15 * s**4 + 6 * s**5) * (b - a)).ravel()
        return keys[-1][1].ravel()

    food = m.body("food0_apple").id
    fg = m.geom("food0_apple").id
    d.qpos[qadr] = planned(0.0)
    mujoco.mj_forward(m, d)
    rest = d.xpos[food].copy()
    w, h = 2 * np.pi * bandwidth_hz, m.opt.timestep
    full = np.zeros((m.nv, m.nv))
    t, squeeze_n = 0.0, 0.0
    f6 = np.zeros(6)
    while t < keys[-1][0]:
        q0, q1, q2 = planned(t), planned(t + h), planned(t + 2 * h)
        acc = np.zeros(m.nv)
        acc[dof] = ((q2 - 2 * q1 + q0) / h**2 + w * w * (q0 - d.qpos[qadr])
                    + 2 * w * ((q1 - q0) / h - d.qvel[dof]))
        mujoco.mj_fullM(m, d, full)
        d.qfrc_applied[dof] = (full @ acc)[dof] + d.qfrc_bias[dof]
        mujoco.mj_step(m, d)
        t += h
        if 4.0 <= t <= 4.3:  # closed, standing: the ends' push on the food
            total = 0.0
            for i in range(d.ncon):
                if fg in (d.contact[i].geom1, d.contact[i].geom2) \
                        and m.geom("table").id not in (d.contact[i].geom1, d.contact[i].geom2):
                    mujoco.mj_contactForce(m, d, i, f6)
                    total += f6[0]
            squeeze_n = max(squeeze_n, total)
    rise = float(d.xpos[food][2] - rest[2])
    return (f"| P{first} | {b0_deg:.0f}° {'anticlockwise' if turn > 0 else 'clockwise'} | "
            f"{arc:.0f}° | {depth * 1000:.0f} mm | {cone} | {squeeze_n:.1f} N | "
            f"{rise * 1000:+.0f} mm | {'held' if rise > 0.15 else 'not held'} |")


LONG_WRAPS = [  # (first, bearing of its goal, turn, squeeze depth, cone)
    (11, -140.0, 1, 0.008, "elliptic"),
    (11, -140.0, 1, 0.004, "elliptic"),
    (11, -140.0, 1, 0.008, "pyramidal"),
    (11, -100.0, -1, 0.008, "elliptic"),
    (11, 160.0, -1, 0.008, "elliptic"),
    (12, -140.0, 1, 0.008, "elliptic"),
    (14, -140.0, 1, 0.008, "elliptic"),
]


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

Two regions of flesh at the ends of an arc θ round the apple, squeezed towards each other,
hold it by friction when the chord between them lies inside both friction cones:
(180° − θ)/2 < atan μ, so θ > 90° for μ = 1.0 (the contact's, the larger of the trunk's 1.0
and the apple's 0.8). With the contacts an elevation e above the equator the condition is
cos e · sin(θ/2) > cos(atan μ). A wrap from P_first to the tip covers, around the apple, each
segment's length over the radius of its ring (r + w + 4 mm); P_first must also reach that ring
from the root (its nearest point, with the flesh clear of the table top):

| wrap from | flesh w mm | arc around the apple | P_first needs m | trunk up to it m | reaches |
|---|---|---|---|---|---|
""" + "\n".join(reach_table(trunk, plan)) + """

## A long wrap, laid by hand

Not planned (no path from rest, no clearance or load checks): every point from P_first to the
tip gets a goal on its ring round the apple (`ring_goals`, each flesh sphere 12 mm above the
table), starting at a bearing and going round; IK poses above the apple (10 and 5 cm),
wrapped, squeezed, lifted 8 and 20 cm, joined by min-jerk moves and played by the same ideal
joints from the pose above. The squeeze is a pincer (`pincer`): the wrap's two ends move
towards each other along the chord between them until their flesh is the depth inside the
apple's surface. "Squeeze" is the largest total normal force of the flesh on the apple while
the wrap stands closed; "rise" is the apple's height at the end against where it lay (the
wrap lifts 20 cm); "elliptic" is the export's contact model (elliptic friction cones,
impratio 10), "pyramidal" MuJoCo's default (pyramidal cones, impratio 1).

| wrap from | first goal at | arc | squeeze depth | cone | squeeze | rise | apple |
|---|---|---|---|---|---|---|---|
""" + "\n".join(play_long_wrap(trunk, plan, scene, *v, BANDWIDTH_HZ) for v in LONG_WRAPS) + "\n"
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
