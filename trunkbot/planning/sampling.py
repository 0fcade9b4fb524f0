"""A sampling planner for the legs the optimiser cannot clear: OMPL's RRT-Connect in joint
space, then OMPL's path simplifier (shortcutting and smoothing).

The state space is the 2N joint angles within their limits; a state is valid when every
margin of the leg's `collision.World` is >= 0 at it, and OMPL checks motions between states
at ``RESOLUTION`` of the space's extent. Bounded: ``TIME_S`` of planning per leg, seeded
(`ompl.util.RNG.setSeed`) so that the same request gives the same path.
"""

from __future__ import annotations

import logging

import numpy as np

from trunkbot.planning.collision import World

log = logging.getLogger(__name__)

TIME_S = 0.5
SIMPLIFY_S = 0.2
RESOLUTION = 0.005  # of the state space's extent, between checked states of a motion
SEED = 9


def available() -> bool:
    try:
        import ompl.base
        import ompl.geometric  # noqa: F401
    except ImportError:
        return False
    return True


def describe() -> str:
    return (f"OMPL RRT-Connect ({TIME_S:.1f} s) found no clear path" if available()
            else "no sampling planner (the ompl package is not installed)")


def plan(world: World, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """A clear joint-space path (K, N, 2) from ``a`` to ``b`` (both must be clear), or None."""
    if not available():
        return None
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(SEED) if hasattr(ou, "RNG") and hasattr(ou.RNG, "setSeed") else None
    m = world.model
    lo, hi = m.lower().ravel(), m.upper().ravel()
    d = lo.size
    if world.worst(np.stack([a, b]))[:].min() < 0.0:
        return None
    space = ob.RealVectorStateSpace(d)
    bounds = ob.RealVectorBounds(d)
    for i in range(d):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)

    def valid(state: object) -> bool:
        q = np.fromiter((state[i] for i in range(d)), float, d)  # type: ignore[index]
        return bool(world.worst(q.reshape(1, m.n, 2))[0] >= 0.0)

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(RESOLUTION)
    start, goal = space.allocState(), space.allocState()
    for i, (x, y) in enumerate(zip(a.ravel(), b.ravel(), strict=True)):
        start[i], goal[i] = float(x), float(y)
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(og.RRTConnect(si))
    solved = ss.solve(TIME_S)
    if not solved or not ss.haveExactSolutionPath():
        log.debug("sampling: no path in %.1f s", TIME_S)
        return None
    ss.simplifySolution(SIMPLIFY_S)
    path = ss.getSolutionPath()
    out = np.array([[path.getState(k)[i] for i in range(d)]
                    for k in range(path.getStateCount())])
    return out.reshape(-1, m.n, 2)
