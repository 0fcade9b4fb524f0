"""What each stretch of a feed keeps clear of: the scene as `collision.World`s, one per
stretch (the food an obstacle until it is grasped, then held; the items and the head always)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.behaviors import grasp as g
from trunkbot.planning.collision import Ball, Held, World
from trunkbot.planning.route import Request


@dataclass
class Worlds:
    """What each stretch of the feed keeps clear of (see the module docstring)."""

    approach: World  # rest -> above the food: everything, the food included
    touch: World  # above the food -> grasp: the grasping spheres may touch the food
    lift: World | None = None  # grasp -> lift: the food held, still on the table
    carry: World | None = None  # lift -> mouth: the food held
    back: World | None = None  # mouth -> rest: the food eaten
    # a resting trunk within the clearance (not touching): the first stretch, rest -> moved
    # clear, and the last, back to rest, keep what the rest pose keeps (`World.relaxed_at`)
    start: World | None = None
    end: World | None = None
    rest: np.ndarray | None = None  # (N, 2) the rest pose the relaxed stretches start from

    def holding(self, held: Held, contact: int) -> None:
        base = self.approach
        balls = base.balls[1:]  # the food is held now, no longer an obstacle
        self.lift = base.with_(balls=balls, held=held, contact_from=contact, food=None,
                               held_on_table=True)
        self.carry = base.with_(balls=balls, held=held)
        self.back = base.with_(balls=balls)
        if self.start is not None:
            self.end = self.back.relaxed_at(self.rest)


def make_worlds(req: Request) -> Worlds:
    m = req.model
    clearance = float(getattr(m.config, "planning", None).clearance_m
                      if getattr(m.config, "planning", None) is not None else 0.010)
    food = Ball(f"the {req.food.kind}", np.asarray(req.position, float), req.food.radius_m)
    items = [Ball(f"the {kind} at {np.round(c, 3).tolist()}", np.asarray(c, float), r)
             for kind, c, r in req.others]
    head = [Ball(f"the head (head.spheres[{i}])", np.asarray(h.center_m, float),
                 float(h.radius_m)) for i, h in enumerate(getattr(m.config, "head", ()))]
    approach = World(m, req.scene.table, [food, *items, *head], clearance)
    return Worlds(approach, approach.with_(contact_from=contact_from(m.n, req.grasp), food=0))


def contact_from(n: int, grasp: str) -> int:
    """The first segment whose flesh grasps: a pinch's last (to the tip), a wrap's from the
    segment that leads to the first wrapping point (P14 of 20) on."""
    return n - 1 if grasp == "pinch" else g.wrap_points(n)[0] - 1
