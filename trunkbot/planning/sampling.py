"""A sampling planner for the legs the optimiser cannot clear: OMPL's RRT-Connect in joint
space, then OMPL's path simplifier (shortcutting and smoothing).

The state space is the 2N joint angles within their limits; a state is valid when every
margin of the leg's `collision.World` is >= 0 at it, and OMPL checks motions between states
at ``RESOLUTION`` of the space's extent. Bounded by a count of state checks, not by time
(``CHECKS`` for the search, ``SIMPLIFY_CHECKS`` more for the simplifier), and OMPL's random
numbers are seeded afresh (``SEED``) for every leg: a leg's path is a function of the leg
alone — not of what the process planned before, nor of how busy the machine is — and nearby
legs draw the same samples.
"""

from __future__ import annotations

import logging

import numpy as np

from trunkbot.planning.collision import World

log = logging.getLogger(__name__)

CHECKS = 20_000  # validity checks per leg: the budget (a count, not a time: a busy machine
# gets the same answer)
SIMPLIFY_CHECKS = 2_000  # more for shortcutting and smoothing the path found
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
    if not available():
        return "no sampling planner (the ompl package is not installed)"
    return f"OMPL RRT-Connect ({CHECKS} state checks, from either end) found no clear path"


def plan(world: World, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """A clear joint-space path (K, N, 2) from ``a`` to ``b`` (both must be clear), or None."""
    if not available():
        return None
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    # every RNG OMPL makes from here on (the sampler's, the tree's, the simplifier's) draws
    # its seed from this one, restarted for every leg (OMPL logs, silenced, that a reseed
    # after the first random number is not deterministic *within* a run: across legs it is)
    ou.RNG.setSeed(SEED)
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

    def vector(state: object) -> np.ndarray:
        return np.fromiter((state[i] for i in range(d)), float, d)  # type: ignore[index]

    def valid(state: object) -> bool:
        checks[0] += 1
        return bool(world.worst(vector(state).reshape(1, m.n, 2))[0] >= 0.0)

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(RESOLUTION)
    step = RESOLUTION * float(np.linalg.norm(hi - lo))  # rad between checked states

    class Motions(ob.MotionValidator):  # type: ignore[misc,name-defined]
        """A motion checked at every ``step`` in one batch (OMPL's own validator calls
        back once per state: there the call, not the check, is the cost)."""

        def checkMotion(self, s1: object, s2: object, *_: object) -> bool:
            x, y = vector(s1), vector(s2)
            k = max(1, int(np.ceil(float(np.linalg.norm(y - x)) / step)))
            f = np.arange(1, k + 1)[:, None] / k
            checks[0] += k
            poses = (x[None] + f * (y - x)[None]).reshape(k, m.n, 2)
            return bool(world.worst(poses).min() >= 0.0)

    motions = Motions(si)
    si.setMotionValidator(motions)
    start, goal = space.allocState(), space.allocState()
    for i, (x, y) in enumerate(zip(a.ravel(), b.ravel(), strict=True)):
        start[i], goal[i] = float(x), float(y)
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(og.RRTConnect(si))
    solved = ss.solve(ob.PlannerTerminationCondition(lambda: checks[0] > CHECKS))
    if not solved or not ss.haveExactSolutionPath():
        log.debug("sampling: no path in %d state checks", CHECKS)
        return None
    path = ss.getSolutionPath()
    budget = checks[0] + SIMPLIFY_CHECKS
    og.PathSimplifier(si).simplify(path, ob.PlannerTerminationCondition(
        lambda: checks[0] > budget))
    out = np.array([[path.getState(k)[i] for i in range(d)]
                    for k in range(path.getStateCount())])
    return out.reshape(-1, m.n, 2)
