"""Poses a step at a time: a pose moved clear with its goals held, IK poses along a straight
line between goal sets, and whether the curve that timing puts through poses is clear."""

from __future__ import annotations

import numpy as np

from trunkbot import ik
from trunkbot.planning import optimise as opt
from trunkbot.planning import timing as ptiming
from trunkbot.planning.collision import CHECK_TOL_M, World
from trunkbot.planning.ik_poses import Carry, Solver

DESCENT_STEPS = 4  # IK poses on the straight way down onto the food (and up with it)


def goal_pairs(goals: list[ik.Goal]) -> list[tuple[int, np.ndarray]]:
    return [(int(q.point), np.asarray(q.position, float)) for q in goals]


def lerp_goals(a: list[ik.Goal], b: list[ik.Goal], f: float) -> list[ik.Goal]:
    return [ik.Goal(x.point, (1 - f) * x.position + f * y.position)
            for x, y in zip(a, b, strict=True)]


def clear_near(world: World, q: np.ndarray, goals: list[ik.Goal], tol: float,
           converged: bool = True, load: opt.PathLoad | None = None
           ) -> tuple[np.ndarray, bool]:
    """``q`` if it meets its goals and is clear, else the nearest such pose (or a failure).
    With ``load``, the nearest such pose that the servos hold when that one is not held
    and there is one (else as without)."""
    def held(p: np.ndarray) -> bool:
        return load is None or load.worst(world.model, p[None]) <= load.loads.pose_limit

    if converged and world.worst(q[None])[0] >= 0.0:
        out, ok = q, True
    else:
        res = opt.clear_pose(world, q, goal_pairs(goals))
        out, ok = res.angles, res.ok(tol)
    if held(out):
        return out, ok
    res = opt.clear_pose(world, q, goal_pairs(goals), load=load)
    if res.ok(tol) and held(res.angles):
        return res.angles, True
    return out, ok


def line_poses(world: World, solver: Solver, q0: np.ndarray, goals_from: list[ik.Goal],
          goals_to: list[ik.Goal], carry: Carry | None = None, stop_early: bool = False
          ) -> tuple[list[np.ndarray], bool]:
    """Poses along the straight line between two goal sets (IK from the last), each clear;
    with ``stop_early``, none after the first that is not (the search moves on)."""
    poses, q, ok = [], q0, True
    for k in range(1, DESCENT_STEPS + 1):
        goals = lerp_goals(goals_from, goals_to, k / DESCENT_STEPS)
        res = solver.solve(goals, q)
        q, good = clear_near(world, res.angles, goals, solver.tol, res.converged)
        ok = ok and good
        poses.append(q)
        if stop_early and not ok:
            return poses, False
    return poses, ok and opt.path_margin(world, np.stack([q0, *poses])) >= 0.0


def timed_clear(world: World, poses: list[np.ndarray] | np.ndarray, curve: str = "linear"
                 ) -> bool:
    """Is the curve that timing puts through ``poses`` (`planning.timing.curve_of`: PCHIP,
    or the spline) clear, sampled densely? Between its poses it may bulge past the straight
    segments the planner checked."""
    stack = np.stack(list(poses))
    travel = float(np.abs(np.diff(stack, axis=0)).max(axis=(1, 2)).sum())
    u = np.linspace(0.0, 1.0, max(2, int(np.ceil(2.0 * travel / opt.DENSE_STEP_RAD)) + 1))
    m = world.model  # the plan is clipped to the joint limits: check what is executed
    samples = m.clip(ptiming.curve_of(stack, curve)(u))
    return float(world.worst(samples).min()) >= -CHECK_TOL_M  # the final check's slack
