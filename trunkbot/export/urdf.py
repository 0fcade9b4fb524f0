"""URDF for ROS, RViz and other tools: the trunk (and a scene) without meshes.

URDF has one joint per link, so joint i's two hinges are two links: ``jI_head`` turns link
``segI_head`` (massless, its frame at P_I: the joint's anchor) about y, and ``jI_pitch`` turns
``segI`` (the segment, with its mass and collision sphere) about x. A fixed joint puts the link
``tip`` at P_N. The root link ``world`` is trunkbot's world frame. Effort limits are the stall
torques, velocity limits the no-load speeds; ``dynamics`` carries the friction and damping.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from trunkbot.export.bodies import FINGER_MASS_SHARE, SceneBodies, TrunkBodies, table_box

_MASSLESS = '<inertial><mass value="1e-6"/><inertia ixx="1e-9" iyy="1e-9" izz="1e-9" ixy="0" ' \
            'ixz="0" iyz="0"/></inertial>'


def _v(values) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(values))


def rpy(r: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw of rotation ``r`` (3, 3): R = Rz(y) Ry(p) Rx(r)."""
    pitch = math.atan2(-r[2, 0], math.hypot(r[2, 1], r[2, 2]))
    if abs(math.cos(pitch)) < 1e-12:  # gimbal lock: fold yaw into roll
        return np.array([math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0])
    return np.array([math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])])


def to_urdf(trunk: TrunkBodies, scene: SceneBodies | None = None) -> str:
    out: list[str] = []
    w = out.append
    w('<?xml version="1.0"?>')
    w(f"<robot name={quoteattr(trunk.name)}>")
    w('  <link name="world"/>')
    parent = "world"
    for i in range(trunk.n):
        if i == 0:
            xyz, turn = trunk.base_position, rpy(trunk.base_rotation)
        else:
            xyz, turn = np.array([0.0, 0.0, trunk.lengths[i - 1]]), np.zeros(3)
        head_link, seg = f"seg{i}_head", f"seg{i}"
        w(f'  <link name="{head_link}">{_MASSLESS}</link>')
        for role, child, axis, origin, m in (
                ("head", head_link, "0 1 0", (xyz, turn), trunk.motors[i][0]),
                ("pitch", seg, "1 0 0", (np.zeros(3), np.zeros(3)), trunk.motors[i][1])):
            lo, hi = trunk.limits[i, 0 if role == "head" else 1]
            w(f'  <joint name="j{i}_{role}" type="revolute">')
            w(f'    <parent link="{parent}"/><child link="{child}"/>')
            w(f'    <origin xyz="{_v(origin[0])}" rpy="{_v(origin[1])}"/>')
            w(f'    <axis xyz="{axis}"/>')
            w(f'    <limit lower="{lo:.9g}" upper="{hi:.9g}" effort="{m.stall_torque_nm:g}" '
              f'velocity="{m.no_load_speed_rad_s:.6g}"/>')
            w(f'    <dynamics damping="{m.viscous_nms + m.emf_damping_nms:.6g}" '
              f'friction="{m.coulomb_nm:g}"/>')
            w("  </joint>")
            parent = child
        ix, iy, iz = trunk.inertias[i]
        w(f'  <link name="{seg}">')
        w(f'    <inertial><origin xyz="0 0 {trunk.lengths[i] / 2:.9g}"/>'
          f'<mass value="{trunk.masses[i]:.9g}"/><inertia ixx="{ix:.9g}" iyy="{iy:.9g}" '
          f'izz="{iz:.9g}" ixy="0" ixz="0" iyz="0"/></inertial>')
        w(f'    <collision><geometry><sphere radius="{trunk.radii[i]:.9g}"/></geometry>'
          f'</collision>')
        w("  </link>")
    last = trunk.n - 1
    w(f'  <link name="tip"><collision><geometry><sphere radius="{trunk.radii[-1]:.9g}"/>'
      f'</geometry></collision></link>')
    w(f'  <joint name="tip" type="fixed"><parent link="seg{last}"/><child link="tip"/>'
      f'<origin xyz="0 0 {trunk.lengths[last]:.9g}"/></joint>')
    g = trunk.gripper
    if g is not None:  # the servo on the tip, two pads on slides (the second mimics the first)
        servo_kg = g.mass_kg * (1 - 2 * FINGER_MASS_SHARE)
        pad_kg = g.mass_kg * FINGER_MASS_SHARE
        w(f'  <link name="gripper_servo"><inertial><mass value="{servo_kg:.9g}"/><inertia '
          f'ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>')
        w('  <joint name="gripper_servo" type="fixed"><parent link="tip"/>'
          '<child link="gripper_servo"/></joint>')
        depth, thick = g.pad_m
        for name, side in (("gripper", 1), ("gripper_b", -1)):
            w(f'  <link name="{name}"><inertial><mass value="{pad_kg:.9g}"/><inertia '
              f'ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial>'
              f'<collision><origin xyz="0 {side * thick / 2:.9g} {g.length_m / 2:.9g}"/>'
              f'<geometry><box size="{2 * depth:.9g} {thick:.9g} {g.length_m:.9g}"/>'
              f'</geometry></collision></link>')
            mimic = '<mimic joint="gripper"/>' if side < 0 else ""
            w(f'  <joint name="{name}" type="prismatic"><parent link="tip"/><child link="{name}"/>'
              f'<axis xyz="0 {side} 0"/><limit lower="0" upper="{g.opening_m / 2:.9g}" '
              f'effort="20" velocity="0.2"/>{mimic}</joint>')
    if scene is not None:
        centre, half = table_box(scene)
        w(f'  <link name="table"><collision><geometry><box size="{_v(2 * half)}"/></geometry>'
          f'</collision></link>')
        w(f'  <joint name="table" type="fixed"><parent link="world"/><child link="table"/>'
          f'<origin xyz="{_v(centre)}"/></joint>')
        for f in scene.foods:
            i = 0.4 * f.mass_kg * f.radius_m ** 2
            w(f'  <link name="{f.name}"><inertial><mass value="{f.mass_kg:.9g}"/><inertia '
              f'ixx="{i:.9g}" iyy="{i:.9g}" izz="{i:.9g}" ixy="0" ixz="0" iyz="0"/></inertial>'
              f'<collision><geometry><sphere radius="{f.radius_m:.9g}"/></geometry>'
              f'</collision></link>')
            w(f'  <joint name="{f.name}" type="floating"><parent link="world"/>'
              f'<child link="{f.name}"/><origin xyz="{_v(f.position)}"/></joint>')
    w("</robot>")
    return "\n".join(out) + "\n"
