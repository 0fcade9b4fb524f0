"""Does a valid grasp pose exist? Multi-seed `scipy.optimize.least_squares`, independent of
trunkbot's IK and planner.

A valid **pinch** pose: the tip's flesh rests on top of the food (tip within ``TIP_TOL_M`` of
the point r + w_N above its centre); the last two segments point straight down (each within
``VERTICAL_DEG``); all flesh ``clearance_m`` clear of the table, the other items and the
head; the flesh up to P_(N-1) ``clearance_m`` clear of the food (the last segment and the tip
may touch it); non-adjacent parts of the trunk ``clearance_m`` apart; within the joint limits.

A valid **wrap** pose (THESIS.md §5: three points around the food, from the side): the
wrapping points P_k1, P_k2, P_N (P14, P17, P20 of 20) each with its flesh between
``-CONTACT_PRESS_M`` and ``WRAP_GAP_MAX_M`` of the food's surface; beside the food, not above
it (their centres no higher than the food's top); arranged around it the thesis's way: the
middle one on the side of the food away from the trunk (food on the left: its right side,
within ±45°), the first ahead of it and the tip behind it, going round, each at least 15° on;
the same clearances, with the flesh from the segment that leads to P_k1 on allowed to touch the
food (pressing at most ``CONTACT_PRESS_M`` into it).

The solver drives soft residuals (goal errors, hinge penalties for every clearance, with 2 mm
to spare) to zero from several seeds; a pose counts only when the acceptance test above, not the
solver's cost, passes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from threadpoolctl import threadpool_limits

from . import collision as co
from .kinematics import base_frame, frames_points
from .spec import TrunkSpec

TIP_TOL_M = 0.002
VERTICAL_DEG = 12.0
CONTACT_PRESS_M = 0.003  # soft flesh against a soft food: this much pressing in is contact
WRAP_GAP_TARGET_M = 0.005  # foods.yaml wrap_gap_m
WRAP_GAP_MAX_M = 0.020  # the simulator's hold rule (25 mm) less the planner's 5 mm margin
WRAP_MIDDLE_DEG = 45.0
WRAP_STEP_DEG = 15.0
SPARE_M = 0.002
SEEDS = 4


@dataclass(frozen=True)
class GraspResult:
    found: bool
    grasp: str
    angles: np.ndarray | None  # (N, 2) rad, the valid pose (or the best try)
    why: str  # the failed acceptance test of the best try ("" when found)
    seeds_tried: int


def _side_sign(food: np.ndarray) -> float:
    return 1.0 if float(food[1]) >= 0.0 else -1.0  # THESIS.md §2: y >= 0 is taken from the left


class _Problem:
    def __init__(self, spec: TrunkSpec, scene: co.Scene, grasp: str) -> None:
        self.spec, self.scene, self.grasp = spec, scene, grasp
        self.fl = co.flesh(spec)
        self.n = spec.n
        self.c0 = co.contact_from(self.n, grasp)
        # the residuals' self-contact hinge uses a thinned set of pairs (the acceptance
        # test uses all of them): the Jacobian costs in proportion
        step = max(1, self.fl.k // 2)
        pa, pb = self.fl.self_pairs.T
        self.pairs = self.fl.self_pairs[(pa % step == 0) & (pb % step == 0)]
        self.free = np.arange(self.fl.seg.size) <= self.fl.first_sample_of_point(self.c0)
        self.lo = spec.limits[:, :, 0].ravel()
        self.hi = spec.limits[:, :, 1].ravel()
        f, r = scene.food, scene.food_radius
        self.tip_goal = f + np.array([0.0, 0.0, r + spec.radii[-1]])
        self.wp = co.wrap_points(self.n)
        self.sign = _side_sign(f)
        self.base = base_frame(spec.tilt_rad)

    # -- geometry shared by the residuals and the acceptance test --------------------------

    def measures(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """q (B, N, 2) -> named arrays (B, ...)."""
        frames, pts = frames_points(self.spec, q)
        c = self.fl.centres(pts)
        env = co.env_gap(self.spec, self.fl, self.scene, c)
        food_gap = co.sphere_gap(c, self.fl.radius, self.scene.food, self.scene.food_radius)
        out = {"pts": pts, "frames": frames, "c": c, "food_gap": food_gap, **env}
        return out

    def _bearings(self, pts: np.ndarray) -> np.ndarray:
        """(B, 3) bearing (rad) of each wrapping point around the food, rotated so that the
        side away from the trunk (food on the left: its right) is 0 and "going round" is
        decreasing, mirrored for food on the right."""
        d = pts[:, list(self.wp), :2] - self.scene.food[:2]
        x, y = d[..., 0], self.sign * d[..., 1]
        # rotate by +90°: the food's right (-y) goes to 0
        return np.arctan2(x, -y)

    def residuals_jac(self, x: np.ndarray, jac: bool = True
                      ) -> tuple[np.ndarray, np.ndarray | None]:
        """The residuals (M,) of pose x (2N,) and, with ``jac``, their Jacobian (M, 2N).

        Analytic: joint i turns everything beyond P_i about its axis through P_i, so
        dP_k/dq = axis × (P_k − P_i) for i < k, and a segment direction d_j turns as axis × d_j
        for i <= j. Every residual is a distance (or angle) of a few points, so its row is that
        distance's gradient (a unit vector) times those points' Jacobians.
        """
        spec, fl, n = self.spec, self.fl, self.n
        frames, pts = frames_points(spec, x.reshape(1, n, 2))
        frames, pts = frames[0], pts[0]
        c = fl.centres(pts)
        r = fl.radius
        want = spec.clearance_m + SPARE_M
        rows: list[np.ndarray] = []  # residual values, each (m,)
        grads: list[np.ndarray] = []  # each (m, 2N)
        if jac:
            parents = np.concatenate([self.base[None], frames[:-1]])
            axes = np.stack([parents[:, :, 1], frames[:, :, 0]], 1)  # (N, 2, 3) head, pitch
            lever = pts[None, :, :] - pts[:-1, None, :]  # (N, N+1, 3): P_k − P_i
            lever *= (np.arange(n)[:, None] < np.arange(n + 1)[None, :])[:, :, None]
            jp = np.cross(axes[:, :, None, :], lever[:, None, :, :])  # (N, 2, N+1, 3)
            jp = jp.transpose(2, 3, 0, 1).reshape(n + 1, 3, 2 * n)  # (N+1, 3, 2N)
            i = np.minimum(fl.seg, n - 1)
            t = np.where(fl.seg >= n, 1.0, fl.frac)[:, None, None]
            jc = jp[i] * (1 - t) + jp[i + 1] * t  # (S, 3, 2N)

        def add(value: np.ndarray, grad_c: np.ndarray | None, jrows: np.ndarray | None,
                active: np.ndarray | None = None) -> None:
            """value (m,); d value / d point = grad_c (m, 3) on Jacobians jrows (m, 3, 2N)."""
            rows.append(value if active is None else np.where(active, value, 0.0))
            if jac:
                g = np.einsum("mj,mjk->mk", grad_c, jrows)
                grads.append(g if active is None else g * active[:, None])

        def hinge_gap(gap: np.ndarray, unit: np.ndarray, jrows, floor: float) -> None:
            """Penalise gap < floor: residual floor − gap, gradient −unit."""
            add(np.maximum(0.0, floor - gap), -unit, jrows, gap < floor)

        # table
        top, edge = self.scene.table_top, self.scene.table_edge
        dist = co.table_distance(c, top, edge)
        normal = np.zeros_like(c)
        if edge is None:
            normal[:, 2] = 1.0
        else:
            dx, dz = edge - c[:, 0], c[:, 2] - top
            out = np.hypot(np.maximum(dx, 0), np.maximum(dz, 0))
            inside = (dx <= 0) & (dz <= 0)
            safe = np.maximum(out, 1e-12)
            normal[:, 0] = np.where(inside, np.where(-dx < -dz, -1.0, 0.0),
                                    -np.maximum(dx, 0) / safe)
            normal[:, 2] = np.where(inside, np.where(-dx < -dz, 0.0, 1.0),
                                    np.maximum(dz, 0) / safe)
        hinge_gap(dist - r, normal, jc if jac else None, want)
        # spheres: other items, the head, the food (free flesh), the food (grasping flesh)
        spheres = [(np.asarray(p, float), rr, None, want) for p, rr in self.scene.others]
        spheres += [(p, rr, None, want) for p, rr in
                    zip(spec.head_centres, spec.head_radii, strict=True)]
        spheres += [(self.scene.food, self.scene.food_radius, self.free, want),
                    (self.scene.food, self.scene.food_radius, ~self.free, 0.0)]
        for centre, radius, which, floor in spheres:
            sel = slice(None) if which is None else which
            d = c[sel] - centre
            norm = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
            hinge_gap(norm - r[sel] - radius, d / norm[:, None], jc[sel] if jac else None,
                      floor)
        # itself
        if self.pairs.size:
            a, b = self.pairs[:, 0], self.pairs[:, 1]
            d = c[a] - c[b]
            norm = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
            hinge_gap(norm - r[a] - r[b], d / norm[:, None],
                      (jc[a] - jc[b]) if jac else None, want)
        eye = np.eye(3)
        if self.grasp == "pinch":
            add(pts[-1] - self.tip_goal, eye, np.repeat(jp[-1:], 3, 0) if jac else None)
            for j in (n - 2, n - 1):
                dj = frames[j, :, 2]
                jd = None
                if jac:
                    # d d_j / dq_(i,a) = axis_(i,a) × d_j for i <= j
                    turn = np.cross(axes, dj)  # (N, 2, 3)
                    turn[j + 1:] = 0.0
                    jd = np.repeat(turn.transpose(2, 0, 1).reshape(1, 3, 2 * n), 2, 0)
                add(0.05 * dj[:2], 0.05 * eye[:2], jd)
        else:
            ks = list(self.wp)
            d = pts[ks] - self.scene.food
            norm = np.linalg.norm(d, axis=1)
            jk = jp[ks] if jac else None
            add(norm - spec.radii[ks] - self.scene.food_radius - WRAP_GAP_TARGET_M,
                d / norm[:, None], jk)
            above = pts[ks, 2] - (self.scene.food[2] + self.scene.food_radius)
            add(np.maximum(0.0, above), np.tile(eye[2], (3, 1)), jk, above > 0)
            # bearings b = atan2(u, v), u = dx, v = −sign·dy (see _bearings)
            u, v = d[:, 0], -self.sign * d[:, 1]
            b = np.arctan2(u, v)
            q2 = np.maximum(u * u + v * v, 1e-12)
            gb = np.stack([v / q2, self.sign * u / q2, np.zeros(3)], 1)  # db/dP (3, 3)
            step = math.radians(WRAP_STEP_DEG) + 0.05
            add(0.03 * b[1:2], 0.03 * gb[1:2], jk[1:2] if jac else None)
            for hi_k, lo_k in ((0, 1), (1, 2)):
                short = step - (b[hi_k] - b[lo_k])
                active = np.array([short > 0])
                if jac:
                    g = 0.05 * (np.einsum("j,jk->k", gb[lo_k], jk[lo_k])
                                - np.einsum("j,jk->k", gb[hi_k], jk[hi_k]))
                    rows.append(np.array([max(0.0, 0.05 * short)]))
                    grads.append(g[None] * active[:, None])
                else:
                    rows.append(np.array([max(0.0, 0.05 * short)]))
        res = np.concatenate(rows)
        return res, (np.concatenate(grads) if jac else None)

    def why_not(self, q: np.ndarray) -> str:
        """'' when ``q`` (N, 2) is a valid grasp pose, else the first failed test."""
        if np.any(q.ravel() < self.lo - 1e-9) or np.any(q.ravel() > self.hi + 1e-9):
            return "outside the joint limits"
        m = {k: v[0] for k, v in self.measures(q[None]).items()}
        cl = self.spec.clearance_m
        for k in ("table", "items", "head"):
            if k in m and m[k].min() < cl - 1e-6:
                return f"{k} clearance {m[k].min() * 1000:.1f} mm"
        if m["food_gap"][self.free].min() < cl - 1e-6:
            return f"food clearance {m['food_gap'][self.free].min() * 1000:.1f} mm"
        if m["food_gap"][~self.free].min() < -CONTACT_PRESS_M - 1e-6:
            return f"presses {-m['food_gap'][~self.free].min() * 1000:.1f} mm into the food"
        if float(co.self_gap(self.fl, m["c"][None])[0]) < cl - 1e-6:
            return "touches itself"
        pts, frames = m["pts"], m["frames"]
        if self.grasp == "pinch":
            err = float(np.linalg.norm(pts[-1] - self.tip_goal))
            if err > TIP_TOL_M:
                return f"tip {err * 1000:.1f} mm off"
            tilt = np.degrees(np.arccos(np.clip(-frames[-2:, 2, 2], -1, 1)))
            if tilt.max() > VERTICAL_DEG:
                return f"last segments {tilt.max():.0f}° from vertical"
            return ""
        ks = list(self.wp)
        gap = (np.linalg.norm(pts[ks] - self.scene.food, axis=-1) - self.spec.radii[ks]
               - self.scene.food_radius)
        if gap.max() > WRAP_GAP_MAX_M or gap.min() < -CONTACT_PRESS_M - 1e-6:
            return f"wrapping points {gap.min() * 1000:.0f}..{gap.max() * 1000:.0f} mm off it"
        if np.any(pts[ks, 2] > self.scene.food[2] + self.scene.food_radius + 1e-6):
            return "a wrapping point above the food"
        b = np.degrees(self._bearings(pts[None])[0])
        if abs(b[1]) > WRAP_MIDDLE_DEG:
            return f"middle point {b[1]:.0f}° off the far side"
        if b[0] - b[1] < WRAP_STEP_DEG or b[1] - b[2] < WRAP_STEP_DEG:
            return "not going round the food"
        return ""

    # -- solving -----------------------------------------------------------------------------

    def fun(self, x: np.ndarray) -> np.ndarray:
        return self.residuals_jac(x, jac=False)[0]

    def jac(self, x: np.ndarray) -> np.ndarray:
        jm = self.residuals_jac(x)[1]
        assert jm is not None
        return jm


def solve(spec: TrunkSpec, scene: co.Scene, grasp: str, seeds: int = SEEDS,
          rng_seed: int = 0, warm: list[np.ndarray] | None = None) -> GraspResult:
    """The first valid ``grasp`` ("pinch" | "wrap") pose for ``scene.food`` from up to
    ``seeds`` starts: ``warm`` poses (N, 2) first (e.g. a neighbour's solution), the rest pose,
    the straight trunk, then random poses (``rng_seed``)."""
    # The SVDs here are small (hundreds x 2N): more BLAS threads than one only contend.
    with threadpool_limits(1):
        return _solve(spec, scene, grasp, seeds, rng_seed, warm or [])


def _solve(spec: TrunkSpec, scene: co.Scene, grasp: str, seeds: int, rng_seed: int,
           warm: list[np.ndarray]) -> GraspResult:
    prob = _Problem(spec, scene, grasp)
    rng = np.random.default_rng(rng_seed)
    lo, hi = prob.lo, prob.hi
    starts = [np.clip(np.asarray(w, dtype=float).ravel(), lo, hi) for w in warm]
    starts += [np.clip(spec.rest.ravel(), lo, hi), np.clip(np.zeros_like(lo), lo, hi)]
    seeds += len(warm)
    while len(starts) < seeds:
        starts.append(rng.uniform(0.5 * lo, 0.5 * hi))
    best, best_why, best_cost = None, "no seed tried", math.inf
    for k, x0 in enumerate(starts[:seeds]):
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        res = least_squares(prob.fun, x0, jac=prob.jac, bounds=(lo, hi), method="trf",
                            max_nfev=60, xtol=1e-10, ftol=1e-10, gtol=1e-10)
        q = res.x.reshape(spec.n, 2)
        why = prob.why_not(q)
        if not why:
            return GraspResult(True, grasp, q, "", k + 1)
        if res.cost < best_cost:
            best, best_why, best_cost = q, why, res.cost
    return GraspResult(False, grasp, best, best_why, seeds)
