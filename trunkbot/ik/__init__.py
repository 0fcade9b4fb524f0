"""Inverse kinematics: put one or several trunk points where a behaviour wants them.

Vocabulary:
- `Goal` — one (point index, target position) pair; the tip is point N.
- `IKResult` — what every solver returns (angles within limits, converged, error, reason).
- `solve(model, goals, method=...)` — the one entry point; ``SOLVERS`` maps method names to
  functions ``f(model, goals, start, tol, max_iterations) -> IKResult``.

Targets that no pose can reach (farther from P0 than the trunk is long up to that point) are
decided at once, before any iteration: the result is the straight trunk aimed at the goal.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from trunkbot.model import TrunkModel

DEFAULT_TOL_M = 1e-3


@dataclass(frozen=True)
class Goal:
    """Drive point ``point`` (0 … N; N is the tip) to ``position`` (3,) metres."""

    point: int
    position: np.ndarray


@dataclass
class IKResult:
    """The outcome of one solve.

    - ``angles`` (N, 2) rad, always within the joint limits.
    - ``error_m``: the largest distance between a goal point and its target.
    - ``errors_m`` (G,): that distance per goal, in the order given.
    - ``at_limit`` (N, 2) bool: which DOF sit on a limit.
    - ``reason``: "" when converged, else why not ("out of reach: …", "iteration limit", …).
    """

    angles: np.ndarray
    converged: bool
    error_m: float
    iterations: int
    method: str
    reason: str = ""
    errors_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    at_limit: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=bool))

    @property
    def bending_energy(self) -> float:
        """Σ q² over every DOF (rad²): how much the pose bends; lower is a gentler trunk."""
        return float(np.sum(self.angles**2))


@dataclass(frozen=True)
class Descent:
    """Where one iterative descent ended: ``q`` (2N,) rad, its ``points`` (N+1, 3) m, the
    iterations used, why it stopped, and the largest goal error² (m²)."""

    q: np.ndarray
    points: np.ndarray
    iterations: int
    reason: str
    max_error2: float


def descend_with_retry(descend: Callable[[np.ndarray, int], Descent], q0: np.ndarray,
                       tol: float, max_iterations: int) -> Descent:
    """Run ``descend(q_start, budget)`` from ``q0`` (2N,); a bent start that ends short of the
    goals (the limits can trap it) is retried once from the straight trunk with the iterations
    left, and the better end is kept. A bent start gets half the budget first, so a trapped run
    leaves room for the retry."""
    bent = bool(q0.any())
    run = descend(q0, max_iterations // 2 if bent else max_iterations)
    if run.max_error2 <= tol * tol or not bent or run.iterations >= max_iterations:
        return run
    retry = descend(np.zeros_like(q0), max_iterations - run.iterations)
    best = retry if retry.max_error2 < run.max_error2 else run
    return Descent(best.q, best.points, run.iterations + retry.iterations, best.reason,
                   best.max_error2)


def solve_with_retry(model: TrunkModel, goals: Sequence[Goal], start: np.ndarray, tol: float,
                     max_iterations: int, method: str,
                     descend: Callable[[np.ndarray, np.ndarray, np.ndarray, int], Descent]
                     ) -> IKResult:
    """The frame every descent solver shares: goals as arrays (point indices (G,), targets
    (G, 3) m), ``start`` (N, 2) clipped to the limits, ``descend(ks, targets, q, budget)`` run
    with one retry from the straight trunk (``descend_with_retry``), the result finished."""
    ks = np.array([g.point for g in goals])
    targets = np.array([g.position for g in goals])
    q0 = model.clip(np.asarray(start, dtype=float)).ravel()
    run = descend_with_retry(lambda q, budget: descend(ks, targets, q, budget), q0, tol,
                             max_iterations)
    return finish(model, run.q.reshape(-1, 2), goals, tol, run.iterations, method, run.reason,
                  points=run.points)


SolveFn = Callable[[TrunkModel, Sequence[Goal], np.ndarray, float, int], IKResult]

# method name -> "module:function"; imported on first use so a solver's cost is paid once.
_SOLVER_PATHS: dict[str, str] = {
    "dls": "trunkbot.ik.dls:solve",
    "heuristic": "trunkbot.ik.heuristic:solve",
    "thesis": "trunkbot.ik.thesis:solve",
}
METHODS: tuple[str, ...] = tuple(_SOLVER_PATHS)
DEFAULT_METHOD = "dls"


def solver(method: str) -> SolveFn:
    if method not in _SOLVER_PATHS:
        raise ValueError(f"unknown IK method '{method}' (choose from {', '.join(METHODS)})")
    module_name, func = _SOLVER_PATHS[method].split(":")
    return getattr(importlib.import_module(module_name), func)


def as_goals(model: TrunkModel, target: Sequence[float] | np.ndarray | Sequence[Goal]
             ) -> list[Goal]:
    """Accept a tip position (3,) or a list of Goals / (point, position) pairs."""
    if isinstance(target, np.ndarray) or (
        len(target) == 3 and all(isinstance(v, int | float | np.floating) for v in target)
    ):
        pos = np.asarray(target, dtype=float)
        if pos.shape != (3,):
            raise ValueError(f"a target position needs 3 coordinates, got shape {pos.shape}")
        return [Goal(model.n, pos)]
    goals = []
    for g in target:
        if isinstance(g, Goal):
            goals.append(Goal(int(g.point), np.asarray(g.position, dtype=float)))
        else:
            point, pos = g
            goals.append(Goal(int(point), np.asarray(pos, dtype=float)))
    for g in goals:
        if not 1 <= g.point <= model.n:
            raise ValueError(f"goal point index must be 1..{model.n}, got {g.point}")
        if g.position.shape != (3,) or not np.all(np.isfinite(g.position)):
            raise ValueError(f"goal for P{g.point} must be 3 finite numbers, got {g.position}")
    return goals


def goal_errors(model: TrunkModel, angles: np.ndarray, goals: Sequence[Goal],
                points: np.ndarray | None = None) -> np.ndarray:
    """Distance (G,) m from each goal point to its target; ``points`` (N+1, 3): FK of angles,
    when the caller already has it."""
    pts = model.fk(angles) if points is None else points
    ks = [g.point for g in goals]
    diff = pts[ks] - np.array([g.position for g in goals])
    return np.sqrt((diff * diff).sum(axis=1))


def out_of_reach(model: TrunkModel, goals: Sequence[Goal]) -> str:
    """Why no pose can reach these goals, or "" when each lies within its reach."""
    reach = np.concatenate([[0.0], np.cumsum(model.lengths)])
    for g in goals:
        d = float(np.linalg.norm(g.position - model.base_position))
        if d > reach[g.point] + 1e-12:
            return (f"out of reach: P{g.point} target is {d:.3f} m from P0, the trunk is "
                    f"{reach[g.point]:.3f} m long up to P{g.point}")
    return ""


def finish(model: TrunkModel, angles: np.ndarray, goals: Sequence[Goal], tol: float,
           iterations: int, method: str, reason: str = "",
           points: np.ndarray | None = None) -> IKResult:
    """Build the result every solver returns: clip to the limits, measure, say why not.

    ``points`` (N+1, 3) m: the solver's FK of ``angles``, reused when clipping changes nothing.
    """
    a = model.clip(angles)
    if points is not None and not np.array_equal(a, angles):
        points = None
    errors = goal_errors(model, a, goals, points)
    err = float(errors.max())
    converged = err <= tol and not reason
    if not converged and not reason:
        reason = f"iteration limit: error {err * 1000:.2f} mm after {iterations} iterations"
    eps = 1e-9
    at_limit = (a <= model.lower() + eps) | (a >= model.upper() - eps)
    return IKResult(angles=a, converged=converged, error_m=err, iterations=iterations,
                    method=method, reason="" if converged else reason, errors_m=errors,
                    at_limit=at_limit)


def aim_straight(model: TrunkModel, goal: Goal) -> np.ndarray:
    """Best effort for an unreachable goal: the first joint turns the straight trunk toward it.

    The straight trunk points along R_B·z; the first head and pitch angles are chosen so that it
    points at the goal (then clipped to the limits by `finish`).
    """
    d = model.base_rotation.T @ (goal.position - model.base_position)  # in the base frame
    d = d / max(np.linalg.norm(d), 1e-12)
    # Ry(h) Rx(p) ẑ = (sin h cos p, -sin p, cos h cos p)
    pitch = float(np.arcsin(np.clip(-d[1], -1.0, 1.0)))
    head = float(np.arctan2(d[0], d[2]))
    angles = model.straight()
    angles[0] = (head, pitch)
    return angles


def solve(model: TrunkModel, target: Sequence[float] | np.ndarray | Sequence[Goal], *,
          method: str = DEFAULT_METHOD, start: np.ndarray | None = None,
          tol: float = DEFAULT_TOL_M, max_iterations: int | None = None) -> IKResult:
    """Solve for one tip target or several goals; never returns angles outside the limits."""
    goals = as_goals(model, target)
    fn = solver(method)
    q0 = model.straight() if start is None else model.clip(model.check_angles(start))
    why = out_of_reach(model, goals)
    if why:
        q = aim_straight(model, goals[-1]) if len(goals) == 1 else q0
        return finish(model, q, goals, tol, 0, method, reason=why)
    limit = max_iterations if max_iterations is not None else DEFAULT_MAX_ITERATIONS[method]
    return fn(model, goals, q0, tol, limit)


DEFAULT_MAX_ITERATIONS = {"dls": 200, "heuristic": 2000, "thesis": 5000}
