"""Trajectory optimisation (CHOMP/TrajOpt-like) and constrained pose optimisation, by scipy.

- `optimise_path`: the control poses of a clamped cubic B-spline between two fixed ends (the
  curve stays within the convex hull of its control poses, so within the joint limits, and
  per joint it turns back no more often than its control polygon: no overshoot, no wiggle
  the poses do not have). Cost: smoothness of the deformation
  (Σ ||d_(k+1) − d_k||², d = q − seed: the thesis's blend it was seeded from is bent, not
  replaced), style (Σ ||d_k||²), turning back (a servo's control poses stepping against its
  start-to-end direction farther than the style's do — for a servo that ends where it
  starts, any step beyond the style's: a back-and-forth on the way to the goal; dropped when
  no clear path has it) and obstacles (μ Σ max(0, buffer − margin)² at
  SUBSAMPLES points per knot interval); L-BFGS-B within the joint limits, analytic gradients
  (`collision.World.penalty`). The obstacle weight μ is raised until the densely sampled path
  is clear (TrajOpt's penalty loop), each round warm-started from the last.
- `clear_pose`: one pose, as close as possible to a seed, holding its goals (equalities) and
  clear of everything (inequalities, one per pair near contact): SLSQP.

Deterministic: the same inputs give the same path (no random restarts here).
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline
from scipy.optimize import minimize

from trunkbot.planning import kinematics as kin
from trunkbot.planning.collision import CHECK_TOL_M, World

log = logging.getLogger(__name__)

BUFFER_M = 0.004  # optimise to this much beyond the requirement; the check needs 0
ACCEPT_M = 0.0005  # an optimised spline is taken with this much to spare at its dense samples
# (the timed motion samples it elsewhere)
DENSE_STEP_RAD = 0.015  # a path is checked every this much of its largest joint's travel
STYLE_WEIGHT = 0.05
BACK_WEIGHT = 100.0  # (× the smoothness's scale) per rad² a servo turns back beyond the style
PENALTIES = (1e3, 1e4, 1e5, 1e6, 1e7)
MAX_ITERATIONS = 60  # per stage; each stage runs to convergence (no early stop once clear):
# the result is then a smooth function of the scene, and close scenes give close paths
SUBSAMPLES = 3  # obstacle cost points per knot interval of an optimised spline
ACTIVE_M = 0.04  # clear_pose constrains the pairs within this of contact at the seed


def densify(poses: np.ndarray, step: float = DENSE_STEP_RAD) -> np.ndarray:
    """The piecewise-linear path through poses (K, N, 2), sampled every ``step`` rad of its
    largest joint travel: (S, N, 2), the poses included."""
    out = [poses[:1]]
    for a, b in itertools.pairwise(poses):
        n = max(1, int(np.ceil(np.abs(b - a).max() / step)))
        f = np.linspace(0.0, 1.0, n + 1)[1:, None, None]
        out.append(a[None] + f * (b - a)[None])
    return np.concatenate(out)


def path_margin(world: World, poses: np.ndarray) -> float:
    """The smallest margin along the piecewise-linear path through ``poses`` (m)."""
    return float(world.worst(densify(poses)).min())


@dataclass
class PathResult:
    poses: np.ndarray  # (K, N, 2), the ends included: the knots of ``curve``
    margin_m: float  # the smallest margin along the densely sampled curve
    rounds: int
    curve: str = "linear"  # "linear" (the poses as given) or "spline" (`spline_basis`)
    need_m: float = ACCEPT_M  # a spline's margin to be taken (`accept_of`)

    @property
    def clear(self) -> bool:
        return self.margin_m >= (self.need_m if self.curve == "spline" else -CHECK_TOL_M)


def accept_of(world: World, seed: np.ndarray) -> float:
    """The margin an optimised spline through ``seed`` must keep: ACCEPT_M, or less when an
    end pose (fixed, and clear) has less: a pose moved clear just to its requirement (a
    cleared keyframe, a lift by least squares) would otherwise bar every spline from it."""
    ends = float(world.worst(np.asarray(seed)[[0, -1]]).min())
    return min(ACCEPT_M, max(ends, -CHECK_TOL_M))


def bspline_knots(count: int) -> tuple[np.ndarray, int]:
    """(knot vector, degree) of the clamped uniform B-spline with ``count`` control poses over
    [0, 1]: cubic when there are four or more, else of degree count − 1 (a Bézier curve)."""
    k = min(3, count - 1)
    inner = np.linspace(0.0, 1.0, count - k + 1)
    return np.concatenate([np.zeros(k), inner, np.ones(k)]), k


def spline_basis(knots: int, samples: int) -> np.ndarray:
    """B (S, K): the clamped B-spline of K control poses (`bspline_knots`), sampled at S
    uniform parameters, is B @ poses (the curve is linear in its control poses; it passes
    through the first and the last)."""
    t, k = bspline_knots(knots)
    return BSpline(t, np.eye(knots), k)(np.linspace(0.0, 1.0, samples))


def spline_samples(poses: np.ndarray, step: float = DENSE_STEP_RAD) -> np.ndarray:
    """The B-spline of control poses ``poses`` (K, N, 2), at least every ``step`` rad of
    its control polygon's largest joint travel (the curve travels no farther)."""
    travel = float(np.abs(np.diff(poses, axis=0)).max(axis=(1, 2)).sum())
    s = max(2, int(np.ceil(2.0 * travel / step)) + 1)
    flat = poses.reshape(poses.shape[0], -1)
    return (spline_basis(poses.shape[0], s) @ flat).reshape(s, *poses.shape[1:])


def optimise_path(world: World, seed: np.ndarray, style: np.ndarray | None = None,
                  buffer: float = BUFFER_M, own_turns: bool = True) -> PathResult:
    """`_optimise_path` with the cost of turning back (a path with no back-and-forth on the
    way), and, when that finds no clear path, without it (a clear path first)."""
    res = _optimise_path(world, seed, style, buffer, own_turns, BACK_WEIGHT)
    if res.clear or res.rounds == 0:
        return res
    return _optimise_path(world, seed, style, buffer, own_turns, 0.0)


def _optimise_path(world: World, seed: np.ndarray, style: np.ndarray | None,
                   buffer: float, own_turns: bool, back_weight: float) -> PathResult:
    """Optimise the interior knots of ``seed`` (K, N, 2) (its first and last pose stay) for
    a clear, smooth B-spline (`spline_basis`) near ``style`` (default: the seed). The obstacle
    cost is taken at SUBSAMPLES points of the spline per knot interval (through
    `spline_basis`, so its gradient is exact), the result checked on the spline sampled
    densely. A servo turning back between control poses farther than the style does (any
    turn, without ``own_turns``) costs ``back_weight`` × scale per rad²."""
    model = world.model
    # rounded far below any servo's resolution: the two sides of a mirrored scene then start
    # from exactly mirrored seeds (their blends differ in the last bits), and the optimiser,
    # whose iterations amplify such bits, plans exactly mirrored paths
    seed = np.round(np.asarray(seed, dtype=float), 12)
    kk = seed.shape[0]
    k = kk - 2
    if k <= 0:
        return PathResult(seed, path_margin(world, seed), 0)
    style = seed if style is None else np.round(np.asarray(style, dtype=float), 12)
    shape = (k, model.n, 2)
    lo = np.broadcast_to(model.lower(), shape).ravel()
    hi = np.broadcast_to(model.upper(), shape).ravel()
    scale = float(k + 1)
    basis = spline_basis(kk, (kk - 1) * SUBSAMPLES + 1)  # (S, K)
    inner_basis = basis[:, 1:-1]
    fixed = basis[:, [0, -1]] @ seed[[0, -1]].reshape(2, -1)  # the ends' share, (S, D)
    # (N, 2) each servo's direction from start to end (none for one that ends where it
    # starts: rounding must not pick a side, or mirrored scenes would plan unmirrored paths)
    travel = seed[-1] - seed[0]
    way = np.where(np.abs(travel) > 1e-9, np.sign(travel), 0.0)
    # the style's own turns back are free (``own_turns``: the thesis's blends), a sampled
    # path's are not (its zig-zags are chance). A servo that ends where it starts
    # (``still``: one that waits at a stop, `planning.stops`) has no way to turn back from:
    # for it any motion counts, beyond the style's own.
    style_step = np.diff(style, axis=0)
    still = np.broadcast_to(way[None] == 0.0, style_step.shape)
    seed_back = np.where(still, np.abs(style_step),
                         np.maximum(-way[None] * style_step, 0.0)) * float(own_turns)

    def cost(x: np.ndarray, mu: float) -> tuple[float, np.ndarray]:
        inner = x.reshape(shape)
        dev = inner - style[1:-1]
        # smoothness of the deformation (CHOMP's metric on x − style): the thesis's own path
        # costs nothing, an obstacle bends it locally and smoothly, and a small change of the
        # scene gives a small change of the path
        full = np.concatenate([np.zeros((1, *shape[1:])), dev, np.zeros((1, *shape[1:]))])
        d = np.diff(full, axis=0)
        smooth = scale * float(np.sum(d * d))
        g = 2 * scale * (d[:-1] - d[1:])
        g += 2 * STYLE_WEIGHT * dev
        samples = (fixed + inner_basis @ x.reshape(k, -1)).reshape(-1, model.n, 2)
        pv, pg = world.penalty(samples, buffer)
        g += mu * (inner_basis.T @ pg.reshape(pg.shape[0], -1)).reshape(shape)
        # a servo turned back farther than the style turns it: a back-and-forth on the way
        # (the B-spline turns back only where its control poses do)
        poly = np.concatenate([seed[:1], inner, seed[-1:]])
        step = np.diff(poly, axis=0)
        over = np.maximum(np.where(still, np.abs(step), -way[None] * step) - seed_back, 0.0)
        gb = 2 * back_weight * scale * over * np.where(still, np.sign(step), -way[None])
        g += gb[:-1] - gb[1:]
        back = back_weight * scale * float(np.sum(over * over))
        return (smooth + STYLE_WEIGHT * float(np.sum(dev * dev)) + mu * pv + back,
                g.ravel())

    def knots(x: np.ndarray) -> np.ndarray:
        return np.concatenate([seed[:1], x.reshape(shape), seed[-1:]])

    x = seed[1:-1].ravel().copy()
    need = accept_of(world, seed)
    rounds, margin, poses = 0, -np.inf, seed
    for r, mu in enumerate(PENALTIES):
        rounds += 1
        res = minimize(cost, x, args=(mu,), jac=True, method="L-BFGS-B",
                       bounds=list(zip(lo, hi, strict=True)),
                       options={"maxiter": MAX_ITERATIONS, "ftol": 1e-7})
        x = res.x
        poses = knots(x)
        last, margin = margin, float(world.worst(spline_samples(poses)).min())
        log.debug("optimise_path: mu=%g margin=%.4f (%s)", mu, margin, res.message)
        if margin >= need:
            break
        # Hopeless: even if every round left gained as much as this one did (they gain less:
        # the penalty's pull saturates), the path would not clear. The later rounds cost the
        # most (a stiffer problem), and a leg that fails here goes on to another seed or OMPL.
        left = len(PENALTIES) - 1 - r
        if r > 0 and margin + left * max(margin - last, 0.0) < need:
            break
    return PathResult(poses, margin, rounds, "spline", need)


@dataclass
class PoseResult:
    angles: np.ndarray  # (N, 2)
    margin_m: float  # the pose's smallest margin
    goal_error_m: float  # the largest goal error

    def ok(self, tol: float) -> bool:
        return self.margin_m >= -CHECK_TOL_M and self.goal_error_m <= tol


def _goal_points(world: World, q: np.ndarray, ks: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Positions (G, 3) and Jacobian (3G, 2N) of goal bodies ``ks`` of one pose: P_k for
    k <= N, the held food for k = N + 1."""
    model = world.model
    c = kin.chain(model, q[None])
    pts = np.empty((ks.size, 3))
    segs = np.empty(ks.size, dtype=int)
    held = ks > model.n
    pts[~held] = c.points[0, ks[~held]]
    segs[~held] = ks[~held] - 1  # P_k moves with joints 0 … k−1
    if held.any():
        assert world.held is not None, "a goal on the held food needs a world that holds one"
        pts[held] = kin.attached(c, world.held.hold - 1, world.held.offset)[0]
        segs[held] = world.held.hold - 1
    jac = kin.point_jacobians(c, pts, segs)  # (G, 3, 2N)
    return pts, jac.reshape(-1, jac.shape[2])


def _goal_error(world: World, q: np.ndarray, goals: list[tuple[int, np.ndarray]]) -> float:
    if not goals:
        return 0.0
    pts, _ = _goal_points(world, q, np.array([k for k, _ in goals]))
    return float(max(np.linalg.norm(p - t) for p, (_, t) in zip(pts, goals, strict=True)))


def clear_pose(world: World, seed: np.ndarray, goals: list[tuple[int, np.ndarray]],
               buffer: float = BUFFER_M, rounds: int = 3) -> PoseResult:
    """The pose nearest ``seed`` (N, 2) that meets ``goals`` [(body, target (3,))] and keeps
    ``buffer`` beyond every requirement (SLSQP). A body is a point P_k (0 … N) or, as N + 1,
    the food the world's trunk holds."""
    model = world.model
    q0 = np.asarray(seed, dtype=float)
    ks = np.array([k for k, _ in goals], dtype=int)
    targets = np.array([t for _, t in goals]).reshape(-1)
    bounds = list(zip(model.lower().ravel(), model.upper().ravel(), strict=True))
    x = q0.ravel().copy()
    best = PoseResult(q0, float(world.worst(q0[None])[0]), _goal_error(world, q0, goals))
    memo: dict[bytes, np.ndarray] = {}

    def rows_of(v: np.ndarray) -> np.ndarray:
        key = v.tobytes()
        if key not in memo:
            memo.clear()
            memo[key] = world.margin_rows(v.reshape(model.n, 2))
        return memo[key]

    for _ in range(rounds):
        rows = np.flatnonzero(world.margin_rows(x.reshape(model.n, 2)) < ACTIVE_M)
        cons = [{"type": "ineq",
                 "fun": lambda v, r=rows: rows_of(v)[r] - buffer,
                 "jac": lambda v, r=rows: world.margin_jacobian(v.reshape(model.n, 2), r)}]
        if ks.size:
            def eq(v: np.ndarray) -> np.ndarray:
                return _goal_points(world, v.reshape(model.n, 2), ks)[0].ravel() - targets

            def eq_jac(v: np.ndarray) -> np.ndarray:
                return _goal_points(world, v.reshape(model.n, 2), ks)[1]

            cons.append({"type": "eq", "fun": eq, "jac": eq_jac})
        res = minimize(lambda v: (float(np.sum((v - q0.ravel()) ** 2)), 2 * (v - q0.ravel())),
                       x, jac=True, method="SLSQP", bounds=bounds, constraints=cons,
                       options={"maxiter": 60, "ftol": 1e-9})
        x = np.clip(res.x, model.lower().ravel(), model.upper().ravel())
        q = x.reshape(model.n, 2)
        out = PoseResult(q, float(world.worst(q[None])[0]), _goal_error(world, q, goals))
        if out.margin_m >= -CHECK_TOL_M:
            return out
        if out.goal_error_m <= 1e-3 and out.margin_m > best.margin_m:
            best = out
    return best
