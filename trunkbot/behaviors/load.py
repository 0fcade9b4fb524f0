"""Will the servos hold it? A static gravity-load check along a planned motion.

Segment i (P_i → P_(i+1)) carries joint i's two servos and its share of frame and skin
(``mass.structure_kg_per_m``), lumped at the segment's middle; ``mass.segments_kg`` replaces
that estimate. A gripper (``gripper.mass_kg``) is a point mass at the tip P_N.
Food held by the trunk is a point mass at its centre. The torque that joint i's
head (or pitch) servo must hold is the moment of everything beyond P_i about that servo's axis:

    τ = a · Σ_k (c_k − P_i) × (m_k g)        (g = (0, 0, −9.81) m/s²)

It is compared with the model's stall torque; servo masses and stall torques both come from
the shared servo data (`trunkbot.hardware.control_table`, the e-manual's figures). Static
only: inertia is not counted. A trunk's inertia about its root at the root's acceleration
limit can add a few N·m for a moment; a dynamic check (or a lower
``motion_limits.acceleration_dps2``) is left for later, and ``mass.max_load_fraction`` < 1
is only some room for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.config import TrunkConfig
from trunkbot.hardware import control_table
from trunkbot.model import TrunkModel

G = np.array([0.0, 0.0, -9.81])  # m/s²


def stall_torque_nm(model: str) -> float:
    """Stall torque (N·m) at the rated voltage, from the shared servo data."""
    return float(control_table.model(model).stall_torque_nm)


def servo_mass_kg(model: str) -> float:
    """What one configured servo (one id) weighs: the e-manual's Weight, halved for each axis
    of a dual-axis body."""
    return float(control_table.model(model).mass_per_axis_kg)


def segment_masses(config: TrunkConfig) -> np.ndarray:
    """Mass of each segment (N,) kg: its joint's two servos plus frame and skin."""
    if config.mass.segments_kg is not None:
        return np.array(config.mass.segments_kg, dtype=float)
    m = config.mass.structure_kg_per_m * np.asarray(config.lengths_m, dtype=float)
    for s in config.servos:
        m[s.joint] += servo_mass_kg(s.model)
    return m


def tip_mass_kg(config: TrunkConfig) -> float:
    """What the tip P_N carries besides food: the gripper (servo and fingers), if any."""
    gripper = getattr(config, "gripper", None)
    return float(gripper.mass_kg) if gripper is not None else 0.0


def stall_torques(config: TrunkConfig) -> np.ndarray:
    """(N, 2) N·m: each joint's head and pitch servo's stall torque."""
    out = np.empty((config.n_joints, 2))
    for s in config.servos:
        out[s.joint, 0 if s.role == "head" else 1] = stall_torque_nm(s.model)
    return out


def gravity_torques(model: TrunkModel, angles: np.ndarray, masses: np.ndarray,
                    payload_kg: float = 0.0, payload_at: np.ndarray | None = None,
                    tip_kg: float = 0.0) -> np.ndarray:
    """(N, 2) N·m: the gravity torque each head/pitch servo holds in pose ``angles`` (N, 2).

    ``payload_at`` (3,) m is the held food's centre (beyond every joint); ``tip_kg`` sits at
    the tip P_N (a gripper).
    """
    pose = model.pose(angles)
    p = pose.points
    centres = (p[:-1] + p[1:]) / 2  # (N, 3)
    forces = masses[:, None] * G  # (N, 3)
    # moment of segments k >= i about P_i: Σ_k c_k × F_k − P_i × Σ_k F_k (suffix sums)
    own = np.cross(centres, forces)
    m_suffix = np.cumsum(own[::-1], axis=0)[::-1]
    f_suffix = np.cumsum(forces[::-1], axis=0)[::-1]
    if payload_kg > 0 and payload_at is not None:
        fp = payload_kg * G
        m_suffix = m_suffix + np.cross(payload_at, fp)
        f_suffix = f_suffix + fp
    if tip_kg > 0:
        ft = tip_kg * G
        m_suffix = m_suffix + np.cross(p[-1], ft)
        f_suffix = f_suffix + ft
    moment = m_suffix - np.cross(p[:-1], f_suffix)  # (N, 3) about each P_i
    return np.stack([np.sum(moment * pose.head_axes, axis=1),
                     np.sum(moment * pose.pitch_axes, axis=1)], axis=1)


@dataclass(frozen=True)
class LoadReport:
    """The worst moment of a motion: fraction of stall torque, where and when."""

    worst_fraction: float
    joint: int
    role: str
    t_s: float
    torque_nm: float
    stall_nm: float

    def describe(self) -> str:
        return (f"joint {self.joint} {self.role} servo must hold {abs(self.torque_nm):.2f} N·m "
                f"at t={self.t_s:.2f} s, {self.worst_fraction:.0%} of its "
                f"{self.stall_nm:.2f} N·m stall torque")


def worst_load(model: TrunkModel, times: np.ndarray, angles: np.ndarray,
               payload_kg: np.ndarray | None = None, payload_at: np.ndarray | None = None,
               ) -> LoadReport:
    """Scan poses (T, N, 2) at ``times`` (T,); payload (T,) kg at (T, 3) m (0 = none)."""
    masses = segment_masses(model.config)
    stall = stall_torques(model.config)
    tip = tip_mass_kg(model.config)
    best = None
    for k in range(len(times)):
        pk = 0.0 if payload_kg is None else float(payload_kg[k])
        pa = None if payload_at is None else payload_at[k]
        tau_all = gravity_torques(model, angles[k], masses, pk, pa, tip)
        frac = np.abs(tau_all) / stall
        j, r = np.unravel_index(int(np.argmax(frac)), frac.shape)
        if best is None or frac[j, r] > best[0]:
            tau = tau_all[j, r]
            best = (float(frac[j, r]), int(j), int(r), float(times[k]), float(tau))
    assert best is not None
    f, j, r, t, tau = best
    return LoadReport(f, j, ("head", "pitch")[r], t, tau, float(stall[j, r]))
