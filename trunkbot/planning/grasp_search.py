"""Grasp poses by least squares, for when the thesis's goal IK finds none that is clear.

The thesis's goals (`trunkbot.behaviors.grasp`) fix more than a grasp needs: a pinch puts the
point two segments back exactly above the tip, a wrap puts its three points on one layout
around the food. Near the edge of reach, over a high table or in a crowded scene those goals
can leave no clear pose even where a grasp exists. Here a grasp is what it must be instead:

- **pinch**: the tip's flesh resting on the top of the food, the last two segments within
  ``VERTICAL_DEG`` of straight down (they still come down onto it);
- **wrap**: the wrapping points (`grasp.wrap_points`) each ``wrap_gap_m`` from the food's
  surface, beside it (no higher than its top), going round it the thesis's way (the middle one
  near the side of the food the layout puts it, the first ahead, the tip behind, each at least
  ``WRAP_STEP_DEG`` on);

and everything clear in the stretch's `collision.World` (``BUFFER_M`` to spare). These are
soft residuals (hinges for every margin) driven to zero by `scipy.optimize.least_squares`
within the joint limits from several starts; a pose counts only when its acceptance test
passes (the world's margins, the tip, the tilt, the plan's hold rule), not the solver's cost.

`raise_poses` then walks a grasp pose up (the way down, reversed; and the lift), each pose the
same grasp raised by a height, solved from the last: the joints move one way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from trunkbot.behaviors import grasp as g
from trunkbot.model import TrunkModel
from trunkbot.planning import kinematics as kin
from trunkbot.planning.collision import CHECK_TOL_M, Held, World
from trunkbot.planning.load_cost import Loads

VERTICAL_DEG = 10.0  # a pinch's last two segments at most this far from straight down
VERTICAL_AIM_DEG = 6.0  # the hinge aims this far in (the acceptance allows VERTICAL_DEG)
WRAP_STEP_DEG = 15.0  # each wrapping point at least this far on round the food (aim: +5°)
WRAP_MIDDLE_WEIGHT = 0.02  # the middle point's pull toward its side (m per rad)
TIP_WEIGHT = 1.0
BUFFER_M = 0.002  # the margins' hinge aims this far beyond the requirement
LOAD_WEIGHT = 0.05  # residual per unit of load fraction above the aim (the others are m)
ANCHOR_WEIGHT = 0.0005  # m per rad: each joint's pull toward the start it was solved from
FIRM_ANCHOR_WEIGHT = 0.005  # m per rad: the first stage's pull (`_Problem.solve`)
MAX_EVALS = 80  # least_squares evaluations per start
RANDOM_STARTS = 3  # seeded random starts after the given ones
RANDOM_SEED = 9


@dataclass(frozen=True)
class GraspSpec:
    """What the grasp pose must meet: ``kind`` "pinch" | "wrap", the food's centre (3,) m and
    radius, the gap a wrap leaves (m), the height (m) the grasp is raised by, and the side."""

    kind: str
    food: np.ndarray
    radius_m: float
    wrap_gap_m: float
    side: str
    raise_m: float = 0.0

    def raised(self, h: float) -> GraspSpec:
        return GraspSpec(self.kind, self.food, self.radius_m, self.wrap_gap_m, self.side, h)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class LoadAim:
    """The servos' static load as one more soft residual (`load_cost`): each servo's load
    fraction above ``loads.aim``, with ``payload_kg`` of food at the food's centre (0: none
    held, the way down), or, once ``held`` (the lift), where the trunk carries it."""

    loads: Loads
    payload_kg: float = 0.0
    held: Held | None = None

    def without_food(self) -> LoadAim:
        return LoadAim(self.loads, 0.0)


class _Problem:
    def __init__(self, world: World, spec: GraspSpec, load: LoadAim | None = None) -> None:
        self.world, self.spec, self.load = world, spec, load
        m: TrunkModel = world.model
        self.m, self.n = m, m.n
        self.lo, self.hi = m.lower().ravel(), m.upper().ravel()
        self.centre = np.asarray(spec.food, float) + np.array([0.0, 0.0, spec.raise_m])
        self.tip_goal = self.centre + np.array([0.0, 0.0, spec.radius_m + m.radii[-1]])
        self.wp = np.array(g.wrap_points(self.n))
        self.sign = 1.0 if spec.side == "left" else -1.0
        self.aim_sin = math.sin(math.radians(VERTICAL_AIM_DEG))
        self.anchor = np.zeros(2 * self.n)  # the start of the current solve

    def _points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = kin.chain(self.m, q[None])
        jp = kin.point_jacobians(c, c.points[0], np.arange(-1, self.n))  # (N+1, 3, 2N)
        return c.points[0], jp

    def residuals(self, x: np.ndarray, jac: bool, anchor_weight: float = ANCHOR_WEIGHT
                  ) -> tuple[np.ndarray, np.ndarray | None]:
        q = x.reshape(self.n, 2)
        rows_all = self.world.margin_rows(q)
        finite = np.isfinite(rows_all)
        margins = np.where(finite, rows_all, 1.0)
        active = margins < BUFFER_M
        r = [np.where(active, BUFFER_M - margins, 0.0)]
        jr: list[np.ndarray] = []
        pts, jp = self._points(q)
        if jac:
            j = np.zeros((margins.size, 2 * self.n))
            idx = np.flatnonzero(active)
            if idx.size:
                j[idx] = -self.world.margin_jacobian(q, idx)
            jr.append(j)
        if self.spec.kind == "pinch":
            r.append(TIP_WEIGHT * (pts[-1] - self.tip_goal))
            if jac:
                jr.append(TIP_WEIGHT * jp[-1])
            for s in (self.n - 2, self.n - 1):
                d = pts[s + 1] - pts[s]
                length = float(self.m.lengths[s])
                h = d[:2] / length
                hn = float(np.linalg.norm(h))
                over = hn - self.aim_sin
                r.append(np.array([max(0.0, over) * length]))
                if jac:
                    jd = (jp[s + 1] - jp[s])[:2]
                    row = (h / max(hn, 1e-12)) @ jd if over > 0 else np.zeros(2 * self.n)
                    jr.append(row[None])
        else:
            ks = self.wp
            d = pts[ks] - self.centre
            dist = np.linalg.norm(d, axis=1)
            u = d / np.maximum(dist, 1e-12)[:, None]
            want = self.m.radii[ks] + self.spec.radius_m + self.spec.wrap_gap_m
            r.append(dist - want)
            if jac:
                jr.append(np.einsum("kj,kjd->kd", u, jp[ks]))
            # aimed BUFFER_M below the top: the pull toward the start leaves a hinge a
            # hair short of zero, and the acceptance allows none above the top
            top = self.centre[2] + self.spec.radius_m - BUFFER_M
            above = d[:, 2] + self.centre[2] - top
            r.append(np.maximum(0.0, above))
            if jac:
                jr.append(jp[ks][:, 2] * (above > 0)[:, None])
            # bearings, mirrored for the right: the middle point at -90°, decreasing round
            ox, oy = d[:, 0], self.sign * d[:, 1]
            q2 = np.maximum(ox * ox + oy * oy, 1e-12)
            b = np.arctan2(oy, ox)
            gb = np.stack([-oy / q2, self.sign * ox / q2, np.zeros(3)], 1)  # db/dP (3, 3)
            jb = np.einsum("kj,kjd->kd", gb, jp[ks]) if jac else None
            r.append(np.array([WRAP_MIDDLE_WEIGHT * float(_wrap(b[1:2] + np.pi / 2)[0])]))
            if jac:
                jr.append(WRAP_MIDDLE_WEIGHT * jb[1:2])
            step = math.radians(WRAP_STEP_DEG + 5.0)
            for hi_k, lo_k in ((0, 1), (1, 2)):
                short = step - float(_wrap(b[hi_k] - b[lo_k]))
                r.append(np.array([0.05 * max(0.0, short)]))
                if jac:
                    row = 0.05 * (jb[lo_k] - jb[hi_k]) if short > 0 else np.zeros(2 * self.n)
                    jr.append(row[None])
        if self.load is not None:
            # a grasp the servos hold, among those that meet it (the grasp fixes a few
            # points; the rest of the trunk can carry its weight nearer the root)
            lo, pk = self.load.loads, self.load.payload_kg
            food = self.centre if self.load.held is None else self.load.held
            frac = lo.fractions(self.m, q[None], pk, food)[0].ravel()
            over = np.maximum(frac - lo.aim, 0.0)
            r.append(LOAD_WEIGHT * over)
            if jac:
                j = np.zeros((over.size, 2 * self.n))
                idx = np.flatnonzero(over > 0)
                if idx.size:
                    j[idx] = LOAD_WEIGHT * lo.jacobian(self.m, q, idx, pk, food)
                jr.append(j)
        # The pose nearest its start among those that meet the grasp: without this pull the
        # many joints' free directions (the grasp fixes a few points only) drift wherever the
        # steps take them, and a food moved by millimetres can end in another wrap.
        r.append(anchor_weight * (x - self.anchor))
        if jac:
            jr.append(anchor_weight * np.eye(2 * self.n))
        return np.concatenate(r), (np.vstack(jr) if jac else None)

    def accept(self, q: np.ndarray, tol: float, hold_margin: float) -> bool:
        if float(self.world.worst(q[None])[0]) < -CHECK_TOL_M:
            return False
        pts = self.m.fk(q)
        if self.spec.kind == "pinch":
            if np.linalg.norm(pts[-1] - self.tip_goal) > tol:
                return False
            for s in (self.n - 2, self.n - 1):
                d = pts[s + 1] - pts[s]
                tilt = math.degrees(math.acos(max(-1.0, min(1.0, -d[2] / np.linalg.norm(d)))))
                if tilt > VERTICAL_DEG:
                    return False
        else:
            d = pts[self.wp] - self.centre
            if np.any(d[:, 2] > self.spec.radius_m + 1e-6):
                return False
            b = np.arctan2(self.sign * d[:, 1], d[:, 0])
            if min(_wrap(b[0] - b[1]), _wrap(b[1] - b[2])) < math.radians(WRAP_STEP_DEG):
                return False
        hold = g.hold_check(self.m, q, self.spec.kind, self.centre, self.spec.radius_m,
                            hold_margin)
        return hold.holds

    def solve(self, start: np.ndarray) -> np.ndarray:
        """The grasp pose nearest ``start``, in two stages: pulled firmly toward the start
        (FIRM_ANCHOR_WEIGHT), then, from there, weakly (ANCHOR_WEIGHT, the grasp met more
        exactly). With the weak pull alone, from a start tens of degrees away the solver runs
        out of evaluations wherever its steps have taken it, and two placements 5 mm apart
        can end in wraps 39° apart; firmly pulled it converges to the nearest grasp, which
        moves with the food, and the second stage only refines it."""
        x = self._inside(np.asarray(start, float).ravel())
        self.anchor = x.copy()
        for weight in (FIRM_ANCHOR_WEIGHT, ANCHOR_WEIGHT):
            x = self._inside(self._least_squares(x, weight))
        return x.reshape(self.n, 2)

    def _inside(self, x: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(x, self.lo + 1e-9), self.hi - 1e-9)

    def _least_squares(self, x0: np.ndarray, weight: float) -> np.ndarray:
        # least_squares asks for the residuals and then the Jacobian at the same x: both come
        # from one evaluation (the point Jacobians are needed for either)
        last: list[tuple[bytes, np.ndarray, np.ndarray]] = []

        def both(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = x.tobytes()
            if not last or last[0][0] != key:
                r, j = self.residuals(x, jac=True, anchor_weight=weight)
                assert j is not None
                last[:] = [(key, r, j)]
            return last[0][1], last[0][2]

        def fun(x: np.ndarray) -> np.ndarray:
            return both(x)[0].copy()

        def jac(x: np.ndarray) -> np.ndarray:
            return both(x)[1].copy()

        res = least_squares(fun, x0, jac=jac, bounds=(self.lo, self.hi), method="trf",
                            max_nfev=MAX_EVALS, xtol=1e-10, ftol=1e-10, gtol=1e-10)
        return res.x


def search(world: World, spec: GraspSpec, starts: list[np.ndarray], tol: float,
           hold_margin: float = g.PLAN_HOLD_MARGIN_M, random_starts: int = RANDOM_STARTS,
           load: LoadAim | None = None) -> np.ndarray | None:
    """A grasp pose (N, 2) meeting ``spec`` and clear in ``world``, from the first of
    ``starts`` (then seeded random ones) that gives one; None when none does."""
    return next(candidates(world, spec, starts, tol, hold_margin, random_starts, load), None)


def candidates(world: World, spec: GraspSpec, starts: list[np.ndarray], tol: float,
               hold_margin: float = g.PLAN_HOLD_MARGIN_M, random_starts: int = RANDOM_STARTS,
               load: LoadAim | None = None) -> Iterator[np.ndarray]:
    """Every grasp pose (N, 2) meeting ``spec`` and clear in ``world`` that ``starts`` (then
    seeded random ones) give, in order, lazily: the caller takes the first that also has a
    clear way to it (a grasp at the edge of reach may have none, another pose may). With
    ``load``, each solve also aims for a pose the servos hold (not required: the caller
    ranks)."""
    prob = _Problem(world, spec, load)
    rng = np.random.default_rng(RANDOM_SEED)
    tries = list(starts) + [rng.uniform(0.5 * prob.lo, 0.5 * prob.hi).reshape(-1, 2)
                            for _ in range(random_starts)]
    for x0 in tries:
        q = prob.solve(x0)
        if prob.accept(q, tol, hold_margin):
            yield q


def raise_poses(world_at: Callable[[float], World], spec: GraspSpec, q: np.ndarray,
                heights: list[float], tol: float, partial: bool = False,
                load: LoadAim | None = None) -> list[np.ndarray] | None:
    """The grasp pose ``q`` walked up through ``heights`` (m, increasing): at each, the same
    grasp raised (its hold not required: raised, it holds nothing), solved from the last pose
    and clear in ``world_at(height)``. None when a height has no such pose (``partial``: the
    poses up to it, maybe none). ``load``: each also aims for a pose the servos hold."""
    out = []
    for h in heights:
        prob = _Problem(world_at(h), spec.raised(h), load)
        q = prob.solve(q)
        if not prob.accept(q, tol, hold_margin=-1.0):
            return out if partial else None
        out.append(q)
    return out
