"""A sampling planner for the legs the optimiser cannot clear: OMPL's RRT-Connect in joint
space, then OMPL's path simplifier (shortcutting and smoothing).

The state space is the 2N joint angles within their limits; a state is valid when every
margin of the leg's `collision.World` is >= 0 at it, and OMPL checks motions between states
at ``RESOLUTION`` of the space's extent. Bounded: ``CHECKS`` state checks per leg (and
``TIME_S`` of CPU time), with OMPL's random numbers seeded once per process.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from trunkbot.planning.collision import World

log = logging.getLogger(__name__)

CHECKS = 20_000  # validity checks per leg: the budget (a count, not a time: a busy machine
TIME_S = 3.0  # gets the same answer); and a cap on the process's CPU time on top (a wall-clock
# cap cut the search short on a loaded machine: a leg planned or not with the load)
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
    return (f"OMPL RRT-Connect ({CHECKS} state checks) found no clear path" if available()
            else "no sampling planner (the ompl package is not installed)")


_seeded = [False]


def _seed_once(ou: object) -> None:
    """OMPL's random numbers from a fixed seed (it takes one seed per process, before its
    first random number): one process plans the same legs the same way."""
    if not _seeded[0]:
        ou.RNG.setSeed(SEED)  # type: ignore[attr-defined]
        _seeded[0] = True


def plan(world: World, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """A clear joint-space path (K, N, 2) from ``a`` to ``b`` (both must be clear), or None."""
    if not available():
        return None
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    _seed_once(ou)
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

    checks = [0]

    def valid(state: object) -> bool:
        checks[0] += 1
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
    deadline = time.process_time() + TIME_S
    solved = ss.solve(ob.PlannerTerminationCondition(
        lambda: checks[0] > CHECKS or time.process_time() > deadline))
    if not solved or not ss.haveExactSolutionPath():
        log.debug("sampling: no path in %.1f s", TIME_S)
        return None
    ss.simplifySolution(SIMPLIFY_S)
    path = ss.getSolutionPath()
    out = np.array([[path.getState(k)[i] for i in range(d)]
                    for k in range(path.getStateCount())])
    return out.reshape(-1, m.n, 2)
