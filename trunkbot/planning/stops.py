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
(in the last stretch of the scene) every turn goes. A pose so changed that is not clear stays
as it was.
"""

from __future__ import annotations

import numpy as np

from trunkbot.planning.collision import World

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
        q = np.where(turn & (np.abs(on) <= np.abs(into)), c, b)
        q = np.where(turn & (np.abs(on) > np.abs(into)), a, q)
        if float(world.worst(q[None])[0]) >= 0.0:
            out[k] = q
    return out
