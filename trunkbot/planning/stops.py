"""Key poses at which no servo turns back near a goal.

Every key pose of a plan is a stop (each stretch is timed from rest to rest). Where a servo
reaches a stop moving one way and leaves it the other, it overshoots: near a scene's goal
that is the back-and-forth issue #9 rules out (`benchmarks/motion_quality.py` counts a
servo's direction change in the last 20 % of a scene). The thesis's keyframes are shapes of
the whole trunk fitted figure by figure: at ``entering_mouth`` eight servos of every thesis
pinch turn back by 0.2-1.9°, the fit's, not the style's.

`unturned` takes such turns out of a sequence of key poses: a servo that would turn back at
an interior pose waits at its neighbour's angle instead (the nearer one: it reaches that
neighbour's angle one leg early, or leaves the previous one a leg late), so it moves one way
through the stop. Small turns (``TURN_RAD``) go everywhere; at the last stop before the goal
(in the last stretch of the scene) every turn goes — as many of them, the smallest first, as
leave the pose clear.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from trunkbot.planning import timing
from trunkbot.planning.collision import World
from trunkbot.planning.optimise import DENSE_STEP_RAD
from trunkbot.planning.route import Part

TURN_RAD = np.radians(4.0)  # a keyframe servo's turn at a stop this small is taken out


def unturned(world: World, poses: list[np.ndarray], last_any: bool = True
             ) -> list[np.ndarray]:
    """``poses`` (each (N, 2) rad; the first and the last stay) with the interior ones' turns
    taken out: those of at most TURN_RAD at every stop, every one at the last interior stop
    with ``last_any``."""
    out = list(poses)
    for k in range(1, len(out) - 1):
        a, b, c = out[k - 1], out[k], out[k + 1]
        into, on = b - a, c - b
        small = np.minimum(np.abs(into), np.abs(on))
        turn = (into * on < 0) & ((small <= TURN_RAD) | (last_any and k == len(out) - 2))
        if not turn.any():
            continue
        # the shorter of the two moves is given up: the servo waits at that neighbour's angle
        wait = np.where(np.abs(on) <= np.abs(into), c, a)
        # all the turns if the pose stays clear, else as many as keep it clear, the smallest
        # first
        q = np.where(turn, wait, b)
        if float(world.worst(q[None])[0]) < 0.0:
            q = b.copy()
            for i in np.argsort(np.where(turn, small, np.inf), axis=None)[:int(turn.sum())]:
                j, r = np.unravel_index(i, b.shape)
                trial = q.copy()
                trial[j, r] = wait[j, r]
                if float(world.worst(trial[None])[0]) >= 0.0:
                    q = trial
        out[k] = q
    return out


def held_still(path: np.ndarray) -> np.ndarray:
    """``path`` (K, N, 2) between two poses with every servo that ends exactly where it
    starts (one `unturned` made wait through the stretch) held there throughout: the
    thesis's quaternion blend moves a joint's two servos together, and would swing a waiting
    head servo out and back by a degree or so while its pitch servo moves."""
    still = path[0] == path[-1]
    if not still.any():
        return path
    out = path.copy()
    out[:, still] = path[0][still]
    return out


WIGGLE_RAD = np.radians(1.0)  # a servo turning back after this much travel, and going this
# far back, swings back and forth (the oracle's REVERSAL_DEG)


def swings(parts: list[Part]) -> int:
    """How many of ``parts`` have a servo going back and forth along the curve timing runs
    through it (`planning.timing.curve_of`, densely sampled): a turn with more than
    WIGGLE_RAD of travel on both sides."""
    return sum(_swings(p) for p in parts)


def _swings(part: Part) -> bool:
    stack = np.stack(part.poses)
    travel = float(np.abs(np.diff(stack, axis=0)).max(axis=(1, 2)).sum())
    u = np.linspace(0.0, 1.0, max(2, int(np.ceil(2.0 * travel / DENSE_STEP_RAD)) + 1))
    path = timing.curve_of(stack, part.curve)(u)
    steps = np.diff(path.reshape(path.shape[0], -1), axis=0)  # (S-1, D)
    for x in steps.T:
        moving = x[np.abs(x) > 1e-12]
        if moving.size < 2:
            continue
        # the runs of one sign and their travel
        cut = np.flatnonzero(np.diff(np.sign(moving)) != 0) + 1
        runs = np.array([abs(float(r.sum())) for r in np.split(moving, cut)])
        if np.any((runs[:-1] > WIGGLE_RAD) & (runs[1:] > WIGGLE_RAD)):
            return True
    return False


Legs = list[tuple[tuple[str, np.ndarray], Part]]


def swing_less(legs: Legs, kposes: list[np.ndarray], raw: list[np.ndarray],
               replan: Callable[[], Legs | None]) -> Legs:
    """The legs to the mouth through the `unturned` keyframes ``kposes``, or, when a leg's
    curve swings a servo back and forth (a joint's two servos move together in the blend: one
    made to wait can make its partner swing), the legs through the thesis's own keyframes
    ``raw`` (``replan``) if fewer of those swing."""
    if all(np.array_equal(a, b) for a, b in zip(kposes, raw, strict=True)):
        return legs
    n = swings([leg for _, leg in legs])
    if not n:
        return legs
    other = replan()
    return other if other is not None and swings([leg for _, leg in other]) < n else legs
