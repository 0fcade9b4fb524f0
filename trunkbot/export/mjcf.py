"""MJCF for MuJoCo: the trunk (and a scene) as `trunkbot.export.bodies` describes it.

Style after MuJoCo Menagerie's ``dynamixel_2r``: a default class for the servo joints
(armature, frictionloss), collision geoms in group 3. Each servo has a ``motor`` actuator of the
same name as its joint (torque, limited to the stall torque at the rated voltage): the
emulator's physics drives them with the firmware model (`trunkbot.sim.physics`); another
program can drive them too. The trunk's spheres do not collide with each other (neighbours
overlap by design; the physics report checks segment-to-segment contacts itself), only with
the table and the foods.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from trunkbot.export.bodies import (
    FINGER_MASS_SHARE,
    FOOD_FRICTION,
    TABLE_FRICTION,
    TRUNK_FRICTION,
    Gripper,
    SceneBodies,
    TrunkBodies,
    table_box,
)

TIMESTEP_S = 0.004
# The pads' contacts are stiff (MuJoCo's default softness would let a 5 g nut squeezed at a
# few newtons sink ~12 mm into each pad): a time constant of two steps, impedance near 1, and
# priority so that they win over the other geom's (MuJoCo then takes this geom's solref,
# solimp, friction and condim for the contact: the same friction and condim as mixing gives).
PAD_CONTACT = 'solref="0.008 1" solimp="0.99 0.999 0.001" priority="1"'


def _v(values) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(values))


def _fingers(w, indent: str, trunk: TrunkBodies, g: Gripper) -> None:
    """The gripper's two pads on the last segment at P_N: slides ``gripper`` (+y) and
    ``gripper_b`` (-y), 0 with the pads touching, ``opening_m / 2`` each fully open. The
    servo's figures are reflected through the linkage (``metres_per_rad`` per pad), half on
    each slide: armature J/(2c²), back-EMF and viscous damping b/(2c²)."""
    c2 = 2.0 * g.metres_per_rad ** 2
    m = g.motor
    tip = trunk.lengths[trunk.n - 1]
    depth, thick = g.pad_m
    half_z = g.length_m / 2.0
    mass = g.mass_kg * FINGER_MASS_SHARE
    # the servo: a body of its own (the segment's explicit inertial would ignore a geom's mass)
    w(f'{indent}<body name="gripper_servo" pos="0 0 {tip:.9g}">')
    w(f'{indent}  <geom name="gripper_servo" size="{trunk.radii[-1] / 3:.9g}" '
      f'mass="{g.mass_kg * (1 - 2 * FINGER_MASS_SHARE):.9g}" contype="0" conaffinity="0"/>')
    w(f'{indent}</body>')
    for name, side in (("gripper", 1), ("gripper_b", -1)):
        w(f'{indent}<body name="{name}" pos="0 0 {tip:.9g}">')
        w(f'{indent}  <joint name="{name}" type="slide" axis="0 {side} 0" '
          f'range="0 {g.opening_m / 2:.9g}" armature="{m.armature_kgm2 / c2:.6g}" '
          f'frictionloss="{m.coulomb_nm / abs(2 * g.metres_per_rad):.6g}" '
          f'damping="{(m.viscous_nms + m.emf_damping_nms) / c2:.6g}"/>')
        w(f'{indent}  <geom name="{name}" type="box" pos="0 {side * thick / 2:.9g} '
          f'{half_z:.9g}" size="{depth:.9g} {thick / 2:.9g} {half_z:.9g}" '
          f'mass="{mass:.9g}" {PAD_CONTACT} rgba="0.3 0.3 0.35 1"/>')
        w(f'{indent}</body>')


def to_mjcf(trunk: TrunkBodies, scene: SceneBodies | None = None,
            timestep_s: float = TIMESTEP_S) -> str:
    out: list[str] = []
    w = out.append
    w(f"<mujoco model={quoteattr(trunk.name)}>")
    w('  <compiler angle="radian" autolimits="true"/>')
    # implicitfast: the back-EMF braking (joint damping) is stiff for the light tip segments
    # elliptic friction cones with impratio 10 (MuJoCo's advice for grasping): with the default
    # pyramidal cones and impratio 1, friction is soft and a squeezed food creeps out of a
    # grip at centimetres a second under a steady load
    w(f'  <option timestep="{timestep_s:g}" integrator="implicitfast" gravity="0 0 -9.81" '
      f'cone="elliptic" impratio="10"/>')
    w("  <default>")
    w('    <default class="trunk">')
    w('      <joint type="hinge" limited="true"/>')
    w(f'      <geom type="sphere" contype="1" conaffinity="0" group="3" '
      f'friction="{TRUNK_FRICTION:g} 0.01 0.0001" condim="4"/>')
    w("    </default>")
    w("  </default>")
    w("  <worldbody>")
    if scene is not None:
        centre, half = table_box(scene)
        w(f'    <geom name="table" type="box" pos="{_v(centre)}" size="{_v(half)}" '
          f'contype="1" conaffinity="1" friction="{TABLE_FRICTION:g} 0.005 0.0001" '
          f'rgba="0.6 0.45 0.3 1"/>')
    bx, by = trunk.base_rotation[:, 0], trunk.base_rotation[:, 1]
    indent = "    "
    for i in range(trunk.n):
        pos = trunk.base_position if i == 0 else np.array([0.0, 0.0, trunk.lengths[i - 1]])
        frame = f' xyaxes="{_v(np.concatenate([bx, by]))}"' if i == 0 else ""
        w(f'{indent}<body name="seg{i}" pos="{_v(pos)}"{frame} childclass="trunk">')
        for role, axis, m, (a, b) in (("head", "0 1 0", trunk.motors[i][0], trunk.limits[i, 0]),
                                      ("pitch", "1 0 0", trunk.motors[i][1], trunk.limits[i, 1])):
            w(f'{indent}  <joint name="j{i}_{role}" axis="{axis}" range="{a:.9g} {b:.9g}" '
              f'armature="{m.armature_kgm2:g}" frictionloss="{m.coulomb_nm:g}" '
              f'damping="{m.viscous_nms + m.emf_damping_nms:.6g}"/>')
        w(f'{indent}  <inertial pos="0 0 {trunk.lengths[i] / 2:.9g}" '
          f'mass="{trunk.masses[i]:.9g}" diaginertia="{_v(trunk.inertias[i])}"/>')
        w(f'{indent}  <geom name="flesh{i}" size="{trunk.radii[i]:.9g}" '
          f'mass="0" rgba="0.55 0.55 0.6 0.5"/>')
        indent += "  "
    last = trunk.n - 1
    w(f'{indent}<site name="tip" pos="0 0 {trunk.lengths[last]:.9g}" size="0.005"/>')
    w(f'{indent}<geom name="flesh{trunk.n}" pos="0 0 {trunk.lengths[last]:.9g}" '
      f'size="{trunk.radii[-1]:.9g}" mass="0" rgba="0.55 0.55 0.6 0.5"/>')
    g = trunk.gripper
    if g is not None:
        _fingers(w, indent, trunk, g)
    for _ in range(trunk.n):
        indent = indent[:-2]
        w(f"{indent}</body>")
    if scene is not None:
        for f in scene.foods:
            w(f'    <body name="{f.name}" pos="{_v(f.position)}">')
            w("      <freejoint/>")
            w(f'      <geom name="{f.name}" type="sphere" size="{f.radius_m:.9g}" '
              f'mass="{f.mass_kg:.9g}" contype="1" conaffinity="1" condim="4" '
              f'friction="{FOOD_FRICTION:g} 0.01 0.0001" rgba="0.8 0.2 0.1 1"/>')
            w("    </body>")
    w("  </worldbody>")
    w("  <actuator>")
    for i in range(trunk.n):
        for role, m in (("head", trunk.motors[i][0]), ("pitch", trunk.motors[i][1])):
            t = m.stall_torque_nm
            w(f'    <motor name="j{i}_{role}" joint="j{i}_{role}" ctrlrange="{-t:g} {t:g}"/>')
    if g is not None:
        # the servo's torque on the pads' slide (the linkage halves it between them)
        w(f'    <motor name="gripper" joint="gripper" gear="{2 * abs(g.metres_per_rad):.9g}" '
          f'ctrlrange="{-g.motor.stall_torque_nm:g} {g.motor.stall_torque_nm:g}"/>')
    w("  </actuator>")
    if g is not None:  # the linkage: both pads slide alike
        w("  <equality>")
        w('    <joint joint1="gripper_b" joint2="gripper" polycoef="0 1 0 0 0"/>')
        w("  </equality>")
    w("</mujoco>")
    return "\n".join(out) + "\n"
