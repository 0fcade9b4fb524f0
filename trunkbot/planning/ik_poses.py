"""IK poses for the feed: the solver with the table pushed clear, the held food's frame, the
wrap's goals tried gap by gap, and the food driven to the mouth by IK.

Shared by both planners (`trunkbot.planning.phases` and the thesis baseline,
`trunkbot.planning.keyframe_route`): these give the goal poses; the planners join them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.behaviors.foods import Food, Table
from trunkbot.model import TrunkModel
from trunkbot.planning.collision import CONTACT_TOL_M

DESCENT_STEPS = 2  # IK waypoints on the straight way down onto the food
MOUTH_APPROACH_M = np.array([0.08, 0.0, -0.10])  # --mouth ik: come up from in front, below
# wrap: widen the gap (times wrap_gap_m) when the goals cannot all be met or a sphere would cut
# into the food; in small steps, so the wrap still closes (`plan_wrap`)
WRAP_GAP_TRIES = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0)
WAY_MARGIN_M = 0.004  # via poses are chosen to keep this far from the table (sampled paths)


@dataclass
class Solver:
    model: TrunkModel
    method: str = ik.DEFAULT_METHOD
    tol: float = ik.DEFAULT_TOL_M
    table: Table | Obstacles | None = None  # when set, solved poses are pushed clear of it
    results: list[ik.IKResult] = field(default_factory=list)

    def solve(self, goals: Any, start: np.ndarray) -> ik.IKResult:
        res = ik.solve(self.model, goals, method=self.method, start=start, tol=self.tol)
        self.results.append(res)
        return res

    def solve_clear(self, goals: list[ik.Goal], start: np.ndarray, carry: Carry | None = None
                    ) -> ik.IKResult:
        """Solve, then move whatever is inside the table out of it, keeping the goals."""
        res = self.solve(goals, start)
        if self.table is None:
            return res
        q, _ = push_clear(self.model, self, res.angles, self.table, goals, carry)
        out = ik.finish(self.model, q, goals, self.tol, res.iterations, res.method)
        self.results.append(out)
        return out

    def along(self, start_pose: np.ndarray, goals_from: list[ik.Goal], goals_to: list[ik.Goal],
              steps: int, carry: Carry | None = None) -> tuple[list[np.ndarray], ik.IKResult]:
        """Solve at evenly spaced goals between two goal sets, each from the last pose, so the
        points travel (nearly) straight and the joints move one way."""
        poses = []
        q = start_pose
        res = None
        for k in range(1, steps + 1):
            f = k / steps
            goals = [ik.Goal(a.point, (1 - f) * a.position + f * b.position)
                     for a, b in zip(goals_from, goals_to, strict=True)]
            res = self.solve_clear(goals, q, carry)
            q = res.angles
            poses.append(q)
        assert res is not None
        return poses, res


def holding_frame(model: TrunkModel, grasp: str) -> int:
    """The point whose frame carries the food: the tip (pinch) or the middle wrap point."""
    return model.n if grasp == "pinch" else g.wrap_points(model.n)[1]


def carried_positions(model: TrunkModel, angles: np.ndarray, point: int, offset: np.ndarray
                      ) -> np.ndarray:
    """The food's centre (T, 3) for poses (T, N, 2), rigidly attached to ``point``'s frame."""
    out = np.empty((angles.shape[0], 3))
    for k, a in enumerate(angles):
        pose = model.pose(a)
        frame = pose.frames[point - 1]
        out[k] = pose.points[point] + frame @ offset
    return out


def attach_offset(model: TrunkModel, angles: np.ndarray, point: int, food_at: np.ndarray
                  ) -> np.ndarray:
    pose = model.pose(angles)
    return pose.frames[point - 1].T @ (food_at - pose.points[point])


@dataclass(frozen=True)
class Carry:
    """Food held at ``offset`` in the frame of point ``hold``."""

    hold: int
    offset: np.ndarray
    radius_m: float


@dataclass(frozen=True)
class Obstacles:
    """The table, and (before the grasp) the food as a sphere the trunk must not cut into;
    the grasping points (``contact``) are exempt from the food."""

    table: Table
    food_at: np.ndarray | None = None
    food_radius_m: float = 0.0
    contact: tuple[int, ...] = ()

    def clearance(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        c = self.table.clearance(centres, radii)
        if self.food_at is not None:
            d = np.linalg.norm(centres - self.food_at, axis=1) - radii - self.food_radius_m
            d[list(self.contact)] = np.inf
            c = np.minimum(c, d)
        return c

    def normal(self, k: int, centre: np.ndarray, radius: float) -> np.ndarray:
        t = float(self.table.clearance(centre[None], np.array([radius]))[0])
        if self.food_at is not None and k not in self.contact:
            d = centre - self.food_at
            if np.linalg.norm(d) - radius - self.food_radius_m < t:
                return d / max(float(np.linalg.norm(d)), 1e-9)
        return self.table.normal(centre)


def as_obstacles(where: Table | Obstacles) -> Obstacles:
    return where if isinstance(where, Obstacles) else Obstacles(where)


def pose_clearance(model: TrunkModel, q: np.ndarray, table: Table | Obstacles,
                   carry: Carry | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(clearance (K,), centres (K, 3)): every flesh sphere, then the held food if any."""
    obs = as_obstacles(table)
    pts = model.fk(q)
    centres = pts
    clear = obs.clearance(pts, model.radii)
    if carry is not None:
        food = carried_positions(model, q[None], carry.hold, carry.offset)
        centres = np.vstack([pts, food])
        clear = np.concatenate([clear, obs.table.clearance(food, np.array([carry.radius_m]))])
    return clear, centres


def push_clear(model: TrunkModel, solver: Solver, q: np.ndarray, table: Table | Obstacles,
               anchors: list[ik.Goal], carry: Carry | None = None, rounds: int = 5
               ) -> tuple[np.ndarray, bool]:
    """Move the parts of pose ``q`` that are inside (or within WAY_MARGIN_M of) the table out
    of it, keeping the ``anchors`` (the goals this pose exists for) where they are.

    Each round the worst sphere gets an IK goal just outside the table, along the table's
    outward normal; goals accumulate, so earlier fixes are kept.
    """
    goals = list(anchors)
    fixed = {g.point for g in anchors}
    for _ in range(rounds):
        clear, centres = pose_clearance(model, q, table, carry)
        bad = [k for k in np.argsort(clear) if clear[k] < WAY_MARGIN_M and k > 0
               and (k > model.n or k not in fixed)]
        if not bad:
            return q, True
        k = int(bad[0])
        point = carry.hold if k > model.n and carry is not None else k
        radius = carry.radius_m if k > model.n and carry is not None else model.radii[k]
        obs = as_obstacles(table)
        normal = obs.table.normal(centres[k]) if k > model.n else obs.normal(k, centres[k],
                                                                              radius)
        push = normal * (2 * WAY_MARGIN_M - clear[k])
        goals = [g for g in goals if g.point != point or g.point in fixed]
        goals.append(ik.Goal(point, model.fk(q)[point] + push))
        q = solver.solve(goals, q).angles
    clear, _ = pose_clearance(model, q, table, carry)
    return q, bool(clear[1:].min() >= 0.0)


def plan_wrap(model: TrunkModel, solver: Solver, food: Food, position: np.ndarray, side: str,
               table: Table, rest: np.ndarray, dist: Any, table_gap_m: float | None = None
               ) -> tuple[list[np.ndarray], list[ik.Goal], np.ndarray, float, bool]:
    """Rest -> above the food -> down around it (the wrapping flesh ``table_gap_m`` above the
    table top; default: the wrap's gap).

    The gap at the goals starts at ``wrap_gap_m`` and is widened step by step (WRAP_GAP_TRIES)
    while the solution does not converge or a sphere would cut into the food; the first that
    converges, cuts nothing and still holds the food (`grasp.hold_check`) is taken. A wider
    gap is easier to reach but holds less: past about 4 times the default the trunk no longer
    touches the food, and such a wrap is never preferred to one that holds (the plan then
    refuses it: see `plan_feed`).
    """
    best = None
    best_rank: tuple[int, int, float] | None = None
    for factor in WRAP_GAP_TRIES:
        goals = g.wrap_goals(model, position, food.radius_m, side, table,
                             dist.wrap_gap_m * factor, table_gap_m)
        high = g.lifted(goals, dist.approach_m)
        first = solver.solve_clear(high, rest)
        descent, last = solver.along(first.angles, high, goals, DESCENT_STEPS)
        pts = model.fk(descent[-1])
        d = np.linalg.norm(pts - position, axis=1) - model.radii - food.radius_m
        converged = first.converged and last.converged
        uncut = float(d.min()) >= -CONTACT_TOL_M
        hold = g.hold_check(model, descent[-1], "wrap", position, food.radius_m,
                            g.PLAN_HOLD_MARGIN_M)
        attempt = ([rest, first.angles, *descent], goals, descent[-1], last.error_m, converged)
        # converged first, then holding and cutting nothing, then the snuggest
        rank = (int(converged), int(hold.holds and uncut), -float(np.min(hold.gaps_m)))
        if best_rank is None or rank > best_rank:
            best, best_rank = attempt, rank
        if converged and uncut and hold.holds:
            break
    assert best is not None
    return best


def mouth_by_ik(model: TrunkModel, solver: Solver, start: np.ndarray, hold: int,
                 offset: np.ndarray, mouth: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Drive the held food to a point below and in front of the mouth, then into it.

    The IK goal is on the holding point; the food sits at a fixed offset in its frame, so the
    goal is corrected by where that offset points in the solved pose (a few passes settle it).
    """
    q = start
    results = []
    for target in (mouth + MOUTH_APPROACH_M, mouth):
        goal = target.copy()
        for _ in range(8):
            res = solver.solve([ik.Goal(hold, goal)], q)
            q = res.angles
            food_at = carried_positions(model, q[None], hold, offset)[0]
            err = target - food_at
            if np.linalg.norm(err) < solver.tol:
                break
            goal = goal + err
        results.append((q, bool(np.linalg.norm(err) < 2 * solver.tol)))
    (q_near, _), (q_mouth, ok) = results  # the point below the mouth is only a way point
    return q_near, q_mouth, ok
