"""The servos' static gravity load as a planning cost: batched, with analytic gradients.

The load model is `trunkbot.behaviors.load`'s (the check the plan must pass): segment k's mass
at its middle c_k, a gripper at the tip P_N, the food held at its centre x_f (beyond every
joint), and joint i's head/pitch servo holding τ_ia = a_ia · M_i, where

    M_i = Σ_(bodies b beyond P_i) (r_b − P_i) × F_b,   F_b = m_b g.

Here it is evaluated for K poses at once on a `kinematics.Chain`, and differentiated for the
optimisers (`optimise.optimise_path`, `grasp_search`). For L = Σ_ia w_ia τ_ia:

- through the bodies' positions: dL/dr_b = F_b × Σ_(i: b beyond i) W_i and
  dL/dP_i (as the pivot) = −(Σ_(b beyond i) F_b) × W_i, with W_i = Σ_a w_ia a_ia; these go
  back to the joints by `kinematics.backprop`;
- through the axes (they turn with the joints before them): a joint DOF ω turns a_ia by
  ω × a_ia, so it adds ω · Σ w_ia (a_ia × M_i) over the axes it turns: every axis of the
  joints beyond it, and, for a head DOF, its own joint's pitch axis (R_(i−1) Ry(head) x).

The cost is a hinge: Σ max(0, |τ_ia| / stall_ia − aim)², zero while every servo holds at most
``aim`` of its stall torque, so a path or pose the servos already hold is left as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.behaviors import load as static_load
from trunkbot.config import TrunkConfig
from trunkbot.planning import kinematics as kin
from trunkbot.planning.collision import Held

G = static_load.G
SPARE = 0.03  # the planner aims this far below mass.max_load_fraction: the timed motion is
# checked at other samples than the optimiser's, and a path between held poses needs room


@dataclass(frozen=True)
class Loads:
    """A trunk's masses and servos: ``masses`` (N,) kg per segment, ``stall`` (N, 2) N·m
    (head, pitch), ``tip_kg`` at P_N, ``limit`` (mass.max_load_fraction)."""

    masses: np.ndarray
    stall: np.ndarray
    tip_kg: float
    limit: float

    @classmethod
    def of(cls, config: TrunkConfig) -> Loads:
        return cls(static_load.segment_masses(config), static_load.stall_torques(config),
                   static_load.tip_mass_kg(config), float(config.mass.max_load_fraction))

    @property
    def aim(self) -> float:
        """What the optimisers aim for: ``limit`` less SPARE."""
        return self.limit - SPARE

    @property
    def pose_limit(self) -> float:
        """A key pose counts as held at or below this (a solve aimed at ``aim`` ends a little
        above it; the way between poses needs the rest of the room)."""
        return self.limit - SPARE / 3

    def _bodies(self, c: kin.Chain, payload_kg: float, payload_at: np.ndarray | None):
        """Moments M (K, N, 3) about each P_i, and the suffix forces (K, N, 3)."""
        p = c.points
        centres = (p[:, :-1] + p[:, 1:]) / 2
        forces = self.masses[None, :, None] * G  # (1, N, 3)
        own = kin.cross(centres, forces)
        m_suffix = np.cumsum(own[:, ::-1], axis=1)[:, ::-1]
        f_suffix = np.broadcast_to(np.cumsum(forces[:, ::-1], axis=1)[:, ::-1],
                                   m_suffix.shape).copy()
        if payload_kg > 0 and payload_at is not None:
            fp = payload_kg * G
            m_suffix += kin.cross(payload_at, fp)[:, None]
            f_suffix += fp
        if self.tip_kg > 0:
            ft = self.tip_kg * G
            m_suffix += kin.cross(p[:, -1], ft)[:, None]
            f_suffix += ft
        return m_suffix - kin.cross(p[:, :-1], f_suffix), f_suffix

    def torques(self, c: kin.Chain, payload_kg: float = 0.0,
                payload_at: np.ndarray | None = None) -> np.ndarray:
        """(K, N, 2) N·m: each head/pitch servo's gravity torque; ``payload_at`` (K, 3) m."""
        moment, _ = self._bodies(c, payload_kg, payload_at)
        return np.einsum("knaj,knj->kna", c.axes, moment)

    def fractions(self, model, angles: np.ndarray, payload_kg: float = 0.0,
                  held: Held | np.ndarray | None = None) -> np.ndarray:
        """(K, N, 2) |τ| / stall for poses (K, N, 2); the food ``held`` (if any) weighs
        ``payload_kg`` (a `Held`: carried; a point (3,) m: where it lies)."""
        c = kin.chain(model, np.asarray(angles, float))
        at = _food_at(c, held, payload_kg)
        return np.abs(self.torques(c, payload_kg, at)) / self.stall

    def weighted_gradient(self, c: kin.Chain, weights: np.ndarray, payload_kg: float = 0.0,
                          held: Held | np.ndarray | None = None) -> np.ndarray:
        """d/dq of Σ_ia weights_kia τ_kia, per pose: (K, N, 2)."""
        at = _food_at(c, held, payload_kg)
        moment, f_suffix = self._bodies(c, payload_kg, at)
        axes = c.axes  # (K, N, 2, 3)
        w_vec = np.einsum("kna,knaj->knj", weights, axes)  # W_i (K, N, 3)
        prefix = np.cumsum(w_vec, axis=1)  # Σ_(i<=k) W_i
        forces = self.masses[None, :, None] * G
        g_centres = kin.cross(forces, prefix)  # dL/dc_k = F_k × prefix_k
        gp = np.zeros(c.points.shape)
        gp[:, :-1] += 0.5 * g_centres
        gp[:, 1:] += 0.5 * g_centres
        gp[:, :-1] -= kin.cross(f_suffix, w_vec)  # each P_i as the pivot
        total = prefix[:, -1]  # every joint's W: the tip and the food are beyond them all
        if self.tip_kg > 0:
            gp[:, -1] += kin.cross(self.tip_kg * G, total)
        extra = extra_g = None
        seg = 0
        if at is not None and isinstance(held, Held):  # a food lying still has no gradient
            extra, extra_g = at, kin.cross(payload_kg * G, total)
            seg = held.hold - 1
        grad = kin.backprop(c, gp, extra, extra_g, seg)
        # through the axes: U_ia = w_ia (a_ia × M_i)
        u = weights[..., None] * kin.cross(axes, moment[:, :, None, :])  # (K, N, 2, 3)
        per_joint = u.sum(axis=2)  # (K, N, 3)
        beyond = np.cumsum(per_joint[:, ::-1], axis=1)[:, ::-1]  # Σ_(i>=j)
        later = np.zeros_like(beyond)
        later[:, :-1] = beyond[:, 1:]  # Σ_(i>j)
        turn = later[:, :, None, :] + np.zeros_like(u)
        turn[:, :, 0] += u[:, :, 1]  # a head DOF also turns its own joint's pitch axis
        return grad + np.einsum("knaj,knaj->kna", axes, turn)

    def penalty(self, model, angles: np.ndarray, payload_kg: float = 0.0,
                held: Held | np.ndarray | None = None, aim: float | None = None
                ) -> tuple[float, np.ndarray]:
        """Σ max(0, |τ|/stall − aim)² over poses (K, N, 2), and its gradient (K, N, 2)."""
        aim = self.aim if aim is None else aim
        q = np.asarray(angles, float)
        c = kin.chain(model, q)
        at = _food_at(c, held, payload_kg)
        tau = self.torques(c, payload_kg, at)
        over = np.maximum(np.abs(tau) / self.stall - aim, 0.0)
        if not over.any():
            return 0.0, np.zeros(q.shape)
        w = 2.0 * over * np.sign(tau) / self.stall
        return float(np.sum(over * over)), self.weighted_gradient(c, w, payload_kg, held)

    def jacobian(self, model, angles: np.ndarray, rows: np.ndarray, payload_kg: float = 0.0,
                 held: Held | np.ndarray | None = None) -> np.ndarray:
        """d(|τ|/stall)/dq (R, 2N) of one pose (N, 2) at the servos ``rows`` (flat i·2 + a)."""
        q = np.asarray(angles, float)[None]
        c = kin.chain(model, q)
        at = _food_at(c, held, payload_kg)
        tau = self.torques(c, payload_kg, at)[0].ravel()
        r = np.asarray(rows, int)
        w = np.zeros((r.size, tau.size))
        w[np.arange(r.size), r] = np.sign(tau[r]) / self.stall.ravel()[r]
        tiled = kin.Chain(*(np.broadcast_to(a, (r.size, *a.shape[1:])) for a in
                            (c.points, c.frames, c.axes)))
        grad = self.weighted_gradient(tiled, w.reshape(r.size, *q.shape[1:]), payload_kg,
                                      held)
        return grad.reshape(r.size, -1)


def _food_at(c: kin.Chain, held: Held | np.ndarray | None, payload_kg: float
             ) -> np.ndarray | None:
    """The food's centre (K, 3): carried (``held``, it moves with the trunk) or where it
    lies (a point (3,): at the grasp, the food is still where it was)."""
    if held is None or payload_kg <= 0:
        return None
    if isinstance(held, Held):
        return kin.attached(c, held.hold - 1, held.offset)
    return np.broadcast_to(np.asarray(held, float), (c.points.shape[0], 3))
