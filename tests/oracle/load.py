"""Can a trunk's servos hold a grasp pose? A static gravity load, and a holdable-pose search.

Independent of trunkbot's load model (`trunkbot.behaviors.load`) and its sizing: the masses are
the servo data's e-manual figures (`trunkbot.hardware.control_table`, which the bus and the
emulator read too), the frame and skin ``mass.structure_kg_per_m`` of the config, the gripper's
``gripper.mass_kg``; the kinematics are the oracle's (`kinematics`). Segment i (P_i → P_(i+1))
carries joint i's two servos and its frame and skin at its middle, the gripper sits at the tip
P_N and the food held at its centre. The servo about axis a at P_i holds

    τ = a · Σ_(masses beyond P_i) (r − P_i) × (m g)

where the head axis is the parent frame's y (R_(i-1) e_y, the head turn Ry) and the pitch axis
the segment frame's x (R_i e_x, the pitch turn Rx that follows it).

`holdable` asks: is there a valid grasp pose (the acceptance test of `grasp_pose`) whose load,
the food held, stays at or below ``limit`` of every servo's stall torque? It takes the plain
solver's pose when that one holds, else solves again with every servo's load fraction above
``limit`` (less a little to spare) as one more soft residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from threadpoolctl import threadpool_limits

from . import collision as co
from . import grasp_pose as gp
from .kinematics import base_frame, frames_points
from .spec import TrunkSpec

G = np.array([0.0, 0.0, -9.81])  # m/s²
SPARE = 0.02  # the search aims this far below the limit (the acceptance test: at the limit)
WEIGHT = 0.02  # residual per unit of load fraction over the aim (the others are metres)
FD_STEP = 1e-6  # rad, the load rows' finite-difference Jacobian


@dataclass(frozen=True)
class MassSpec:
    segment_kg: np.ndarray  # (N,) joint i's two servos + frame and skin, at segment i's middle
    tip_kg: float  # the gripper at P_N
    stall_nm: np.ndarray  # (N, 2) head, pitch
    limit: float  # mass.max_load_fraction


def mass_spec(cfg) -> MassSpec:
    """From a `trunkbot.config.TrunkConfig`: the servo data's masses and stall torques."""
    from trunkbot.hardware.control_table import MODELS

    n = cfg.n_joints
    lengths = np.array(cfg.lengths_m, dtype=float)
    if cfg.mass.segments_kg is not None:
        seg = np.array(cfg.mass.segments_kg, dtype=float)
    else:
        seg = cfg.mass.structure_kg_per_m * lengths
        for s in cfg.servos:
            spec = MODELS[s.model]
            seg[s.joint] += spec.mass_kg / spec.axes
    stall = np.zeros((n, 2))
    for s in cfg.servos:
        stall[s.joint, 0 if s.role == "head" else 1] = MODELS[s.model].stall_torque_nm
    tip = float(cfg.gripper.mass_kg) if getattr(cfg, "gripper", None) is not None else 0.0
    return MassSpec(seg, tip, stall, float(cfg.mass.max_load_fraction))


def torques(spec: TrunkSpec, mass: MassSpec, q: np.ndarray, food_kg: float = 0.0,
            food_at: np.ndarray | None = None) -> np.ndarray:
    """q (B, N, 2) rad -> (B, N, 2) N·m, each head/pitch servo's gravity torque."""
    frames, pts = frames_points(spec, q)
    n = spec.n
    base = np.broadcast_to(base_frame(spec.tilt_rad), (*frames.shape[:-3], 1, 3, 3))
    parents = np.concatenate([base, frames[..., :-1, :, :]], axis=-3)
    head_axis, pitch_axis = parents[..., :, :, 1], frames[..., :, :, 0]  # (B, N, 3)
    centres = (pts[..., :-1, :] + pts[..., 1:, :]) / 2
    out = np.zeros(q.shape)
    for i in range(n):
        pi = pts[..., i:i + 1, :]
        m = np.sum(np.cross(centres[..., i:, :] - pi, mass.segment_kg[i:, None] * G), axis=-2)
        m = m + np.cross(pts[..., n, :] - pts[..., i, :], mass.tip_kg * G)
        if food_kg > 0.0 and food_at is not None:
            m = m + np.cross(food_at - pts[..., i, :], food_kg * G)
        out[..., i, 0] = np.sum(m * head_axis[..., i, :], axis=-1)
        out[..., i, 1] = np.sum(m * pitch_axis[..., i, :], axis=-1)
    return out


def fractions(spec: TrunkSpec, mass: MassSpec, q: np.ndarray, food_kg: float = 0.0,
              food_at: np.ndarray | None = None) -> np.ndarray:
    """(B, N, 2): each servo's load as a fraction of its stall torque."""
    return np.abs(torques(spec, mass, q, food_kg, food_at)) / mass.stall_nm


@dataclass(frozen=True)
class HoldResult:
    exists: bool  # a valid grasp pose (the plain solver's)
    holdable: bool  # a valid grasp pose the servos hold, the food held
    fraction: float  # the worst servo's load fraction in the first pose found (nan: none)
    held_fraction: float  # ... in the holdable pose (nan: none)
    worst: str  # "joint J head|pitch" of the first pose found ("" if none)
    torque_nm: float  # that servo's torque
    angles: np.ndarray | None = None  # (N, 2) rad, the holdable pose (None: none)


class _LoadProblem(gp._Problem):
    """The grasp-pose problem with the servos' load as one more soft residual."""

    def __init__(self, spec: TrunkSpec, scene: co.Scene, grasp: str, mass: MassSpec,
                 food_kg: float) -> None:
        super().__init__(spec, scene, grasp)
        self.mass, self.food_kg = mass, food_kg

    def _load_rows(self, x: np.ndarray) -> np.ndarray:
        q = x.reshape(-1, self.n, 2)
        f = fractions(self.spec, self.mass, q, self.food_kg, self.scene.food)
        return WEIGHT * np.maximum(0.0, f - (self.mass.limit - SPARE)).reshape(len(q), -1)

    def residuals_jac(self, x: np.ndarray, jac: bool = True):
        res, jm = super().residuals_jac(x, jac)
        rows = self._load_rows(x)[0]
        if not jac:
            return np.concatenate([res, rows]), None
        xs = x[None, :] + FD_STEP * np.eye(x.size)
        jl = ((self._load_rows(xs) - rows[None, :]) / FD_STEP).T  # (2N, 2N)
        assert jm is not None
        return np.concatenate([res, rows]), np.concatenate([jm, jl])


def holdable(spec: TrunkSpec, mass: MassSpec, scene: co.Scene, grasp: str, food_kg: float,
             seeds: int = gp.SEEDS, rng_seed: int = 0) -> HoldResult:
    """Whether a grasp pose exists, and one the servos hold with the food (``food_kg`` at
    ``scene.food``)."""
    with threadpool_limits(1):
        first = gp.solve(spec, scene, grasp, seeds, rng_seed)
        if not first.found:  # the benchmark's solver warm-starts from neighbours: more seeds
            first = gp.solve(spec, scene, grasp, 3 * seeds, rng_seed + 1)
        if not first.found:
            return HoldResult(False, False, float("nan"), float("nan"), "", 0.0)
        q0 = first.angles
        tau = torques(spec, mass, q0[None], food_kg, scene.food)[0]
        frac = np.abs(tau) / mass.stall_nm
        j, r = np.unravel_index(int(np.argmax(frac)), frac.shape)
        worst = f"joint {j} {('head', 'pitch')[r]}"
        f0 = float(frac.max())
        if f0 <= mass.limit:
            return HoldResult(True, True, f0, f0, worst, float(tau[j, r]), q0)
        prob = _LoadProblem(spec, scene, grasp, mass, food_kg)
        lo, hi = prob.lo, prob.hi
        rng = np.random.default_rng(rng_seed)
        starts = [q0.ravel(), np.clip(spec.rest.ravel(), lo, hi), np.zeros_like(lo)]
        while len(starts) < seeds + 1:
            starts.append(rng.uniform(0.5 * lo, 0.5 * hi))
        for x0 in starts:
            x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
            res = least_squares(prob.fun, x0, jac=prob.jac, bounds=(lo, hi), method="trf",
                                max_nfev=80, xtol=1e-10, ftol=1e-10, gtol=1e-10)
            q = res.x.reshape(spec.n, 2)
            if prob.why_not(q):
                continue
            fq = float(fractions(spec, mass, q[None], food_kg, scene.food).max())
            if fq <= mass.limit:
                return HoldResult(True, True, f0, fq, worst, float(tau[j, r]), q)
        return HoldResult(True, False, f0, float("nan"), worst, float(tau[j, r]))
