"""The default planner: every phase of the feed planned in the scene it is given.

rest -> above the food -> grasp -> lift -> (the keyframes, or IK) -> mouth -> rest.

1. **Goal poses** (`_grasp_poses`): the grasp and the pose above it by IK (the thesis's goals,
   `trunkbot.behaviors.grasp`), from several starts (rest, the raised ``ready`` shape,
   straight); a pose that IK leaves within the clearance of anything is moved clear with its
   goals held (`optimise.clear_pose`, SLSQP). No clear grasp pose from any start: the food
   is out of reach (``out_of_reach``), and the refusal lists what was tried.
2. **Key poses**: the thesis's keyframes for the kind of food (its *style*), each moved clear
   the same way (no goals: the nearest clear shape) when it is not.
3. **Paths** between consecutive poses (`_leg`): the quaternion blend of the thesis seeds a
   trajectory optimisation (`optimise.optimise_path`); when that cannot clear it, the way
   through the raised ``ready`` shape is tried, then a sampling planner (`sampling`, OMPL)
   whose path is shortcut and then optimised the same way. No clear path: ``no_path``.
4. **Descent and lift**: straight down onto the food and straight up with it, by IK along the
   line (the joints move one way: no back-and-forth at the food), each pose cleared.

What each stretch must keep clear of is a `collision.World`: the food is an obstacle until
it is grasped (only the grasping spheres may touch it), then it is carried (and kept clear of
the table, the items and the head itself); the scene's other items and the head always are.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.motion import keyframes as kf
from trunkbot.planning import optimise as opt
from trunkbot.planning.collision import Ball, Held, World
from trunkbot.planning.ik_poses import (
    Carry,
    Obstacles,
    Solver,
    attach_offset,
    holding_frame,
    mouth_by_ik,
    plan_wrap,
)
from trunkbot.planning.route import SCENES, Part, Request, Route

log = logging.getLogger(__name__)

DESCENT_STEPS = 4  # IK poses on the straight way down onto the food (and up with it)
SEED_STEP_RAD = 0.05  # a leg's seed has a pose every this much of its largest joint travel
KNOT_STEP_RAD = 0.25  # an optimised leg: a free pose every this much (few: L-BFGS-B's cost
MIN_KNOTS = 5  # grows with the number of variables)
TABLE_GAP_M = 0.008  # the wrap's flesh this much beyond the clearance above the table (the
# flesh between the wrapping points sags below them)


@dataclass
class Worlds:
    """What each stretch of the feed keeps clear of (see the module docstring)."""

    approach: World  # rest -> above the food: everything, the food included
    touch: World  # above the food -> grasp: the grasping spheres may touch the food
    lift: World | None = None  # grasp -> lift: the food held, still on the table
    carry: World | None = None  # lift -> mouth: the food held
    back: World | None = None  # mouth -> rest: the food eaten

    def holding(self, held: Held, contact: int) -> None:
        base = self.approach
        balls = base.balls[1:]  # the food is held now, no longer an obstacle
        self.lift = base.with_(balls=balls, held=held, contact_from=contact, food=None,
                               held_on_table=True)
        self.carry = base.with_(balls=balls, held=held)
        self.back = base.with_(balls=balls)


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


def _goals(goals: list[ik.Goal]) -> list[tuple[int, np.ndarray]]:
    return [(int(q.point), np.asarray(q.position, float)) for q in goals]


def _lerp_goals(a: list[ik.Goal], b: list[ik.Goal], f: float) -> list[ik.Goal]:
    return [ik.Goal(x.point, (1 - f) * x.position + f * y.position)
            for x, y in zip(a, b, strict=True)]


def _clear(world: World, q: np.ndarray, goals: list[ik.Goal], tol: float,
           converged: bool = True) -> tuple[np.ndarray, bool]:
    """``q`` if it meets its goals and is clear, else the nearest such pose (or a failure)."""
    if converged and world.worst(q[None])[0] >= 0.0:
        return q, True
    res = opt.clear_pose(world, q, _goals(goals))
    return res.angles, res.ok(tol)


def _line(world: World, solver: Solver, q0: np.ndarray, goals_from: list[ik.Goal],
          goals_to: list[ik.Goal], carry: Carry | None = None
          ) -> tuple[list[np.ndarray], bool]:
    """Poses along the straight line between two goal sets (IK from the last), each clear."""
    poses, q, ok = [], q0, True
    for k in range(1, DESCENT_STEPS + 1):
        goals = _lerp_goals(goals_from, goals_to, k / DESCENT_STEPS)
        res = solver.solve(goals, q)
        q, good = _clear(world, res.angles, goals, solver.tol, res.converged)
        ok = ok and good
        poses.append(q)
    return poses, ok and opt.path_margin(world, np.stack([q0, *poses])) >= 0.0


def _blend(poses: list[np.ndarray], step: float, least: int = 2) -> np.ndarray:
    """The thesis's blend through ``poses``, a pose every ``step`` rad (K, N, 2)."""
    travel = sum(float(np.abs(b - a).max()) for a, b in itertools.pairwise(poses))
    k = max(least, int(np.ceil(travel / step)) + 1)
    return kf.BlendedPath(np.stack(poses))(np.linspace(0.0, 1.0, k))


def _leg(req: Request, world: World, a: np.ndarray, b: np.ndarray, scene: str,
         tried: list[str], what: str) -> Part | None:
    """A clear path from ``a`` to ``b`` (a Part of ``scene``, from rest to rest), or None;
    what was tried goes to ``tried``."""
    seeds = [("the blend", [a, b])]
    if req.keys.ready is not None:
        seeds.append(("the blend through the ready shape",
                      [a, req.keys.pose(req.model, req.keys.ready, req.side), b]))
    for name, vias in seeds:
        fine = _blend(vias, SEED_STEP_RAD)
        if opt.path_margin(world, fine) >= 0.0:
            return Part(scene, list(fine))  # the thesis's own blend is clear: keep it
        res = opt.optimise_path(world, _blend(vias, KNOT_STEP_RAD, MIN_KNOTS))
        if res.clear:
            return Part(scene, list(res.poses), res.curve)
        tried.append(f"{what}: optimised {name} "
                     f"({world.explain_path(opt.spline_samples(res.poses))})")
    from trunkbot.planning import sampling

    path = sampling.plan(world, a, b)
    if path is not None:
        res = opt.optimise_path(world, path, own_turns=False)
        if res.clear:
            return Part(scene, list(res.poses), res.curve)
    tried.append(f"{what}: {sampling.describe()}")
    return None


def _through(req: Request, world: World, start: np.ndarray,
             stops: list[tuple[str, np.ndarray]], scene: str, tried: list[str]
             ) -> list[tuple[tuple[str, np.ndarray], Part]] | None:
    """Legs from ``start`` through the key poses ``stops`` (name, pose) to the last: a key
    pose that no clear leg reaches is left out (the leg goes on to the next one); None when
    the last cannot be reached."""
    out = []
    a = start
    k = 0
    while k < len(stops):
        name, b = stops[k]
        leg = _leg(req, world, a, b, scene, tried, f"to {name}")
        if leg is not None:
            out.append(((name, b), leg))
            a = b
        elif k == len(stops) - 1:
            return None
        else:
            tried.append(f"left out the keyframe {name} (no clear way to it)")
        k += 1
    return out


def _keyframes(world: World, req: Request, names: list[str], tol: float, tried: list[str],
               keep_last: bool = True) -> tuple[list[str], list[np.ndarray]]:
    """The thesis's keyframes (the style), each moved clear when it is not; one that cannot
    be is left out (the way goes from its neighbour to the next) — except the last with
    ``keep_last`` (in the mouth), which the next step then refuses if it is not clear."""
    out_names, out_poses = [], []
    for k, name in enumerate(names):
        q, ok = _clear(world, req.keys.pose(req.model, name, req.side), [], tol)
        if ok or (keep_last and k == len(names) - 1):
            out_names.append(name)
            out_poses.append(q)
        else:
            tried.append(f"left out the keyframe {name} ({world.explain(q)})")
    return out_names, out_poses


def _grasp_poses(req: Request, worlds: Worlds, solver: Solver, tried: list[str]):
    """(q_above, descent poses, q_grasp, grasp goals, grasp error, ok) from the first start that
    gives clear poses meeting their goals and holding the food; else a clear one that does not
    hold (ok: the plan's hold check refuses it, saying why), else the first (not ok)."""
    m, food, pos, dist = req.model, req.food, req.position, req.distances
    starts = [("rest", req.rest)]
    if req.keys.ready is not None:
        starts.append(("ready", req.keys.pose(m, req.keys.ready, req.side)))
    starts.append(("straight", m.straight()))
    best = None
    for name, start in starts:
        if req.grasp == "pinch":
            above, grip = g.pinch_goals(m, pos, food.radius_m, dist.approach_m)
            high, goals = g.from_above(m, above), g.from_above(m, grip)
            first = solver.solve_clear(high, start)
            q_above, ok_a = _clear(worlds.approach, first.angles, high, solver.tol,
                                   first.converged)
        else:
            reach, goals, _, _, conv = plan_wrap(m, solver, food, pos, req.side,
                                                 req.scene.table, start, dist,
                                                 worlds.approach.clearance + TABLE_GAP_M)
            high = g.lifted(goals, dist.approach_m)
            q_above, ok_a = _clear(worlds.approach, reach[1], high, solver.tol, conv)
        descent, ok_d = _line(worlds.touch, solver, q_above, high, goals)
        q_grasp = descent[-1]
        err = float(max(ik.goal_errors(m, q_grasp, goals)))
        hold = g.hold_check(m, q_grasp, req.grasp, pos, food.radius_m, g.PLAN_HOLD_MARGIN_M)
        got = (q_above, descent, q_grasp, goals, err, ok_a and ok_d)
        if ok_a and ok_d and hold.holds:
            return got
        why = (f"the pose above the food not clear ({worlds.approach.explain(q_above)})"
               if not ok_a else
               f"the way down not clear ({worlds.touch.explain_path(np.stack(descent))})"
               if not ok_d else f"would not hold ({hold.describe()})")
        tried.append(f"grasp from {name}: {why}")
        if ok_a and ok_d and (best is None or not best[-1]):
            best = got  # reached, but does not hold: the hold check refuses it (no_hold)
        best = best or got
    return best


def build_route(req: Request) -> Route:
    """The route of `Request` (see the module docstring). One BLAS thread: the planner's
    matrices are small, and on a busy machine BLAS threads cost far more than they give."""
    with threadpool_limits(1):
        return _build_route(req)


def _build_route(req: Request) -> Route:
    m, food, pos, dist = req.model, req.food, req.position, req.distances
    worlds = make_worlds(req)
    tried: list[str] = []
    rest_margin = float(worlds.approach.worst(req.rest[None])[0])
    if rest_margin < 0.0:
        return Route([], [], req.rest, 0.0, False, False, req.rest, 0, np.zeros(3), False,
                     [f"at rest {worlds.approach.explain(req.rest)}"], "rest_blocked")
    touching = tuple(int(k) for k in g.contact_points(m, req.grasp)) \
        if req.grasp == "pinch" else ()
    # IK seeds are pushed out of the table and the food the old way; the worlds decide.
    solver = Solver(m, req.method, table=Obstacles(req.scene.table, pos, food.radius_m,
                                                   touching))
    q_above, descent, q_grasp, goals, err, ok = _grasp_poses(req, worlds, solver, tried)
    hold = holding_frame(m, req.grasp)
    offset = attach_offset(m, q_grasp, hold, pos)
    gname = "grasp" if req.grasp == "pinch" else "wrapped"
    key_poses = [("above the food", 0, q_above), (gname, 0, q_grasp)]

    def refuse(reason: str) -> Route:
        return Route([], key_poses, q_grasp, err, False, False, q_grasp, hold, offset, False,
                     tried, reason)

    if not ok:
        return refuse("out_of_reach")
    approach = _leg(req, worlds.approach, req.rest, q_above, SCENES[0], tried,
                    "rest -> above the food")
    if approach is None:
        return refuse("no_path")

    # -- scene 2: lift and to the mouth, the food held --------------------------------------
    held = Held(hold, offset, food.radius_m)
    worlds.holding(held, contact_from(m.n, req.grasp))
    assert worlds.lift is not None and worlds.carry is not None and worlds.back is not None
    carry = Carry(hold, offset, food.radius_m)
    solver.table = req.scene.table
    lift_poses, lift_ok = _line(worlds.lift, solver, q_grasp, goals,
                                g.lifted(goals, dist.lift_m), carry)
    q_lift = lift_poses[-1]
    key_poses.append(("lift", 1, q_lift))
    mouth_ok = True
    if req.mouth_mode == "keyframes":
        names, kposes = _keyframes(worlds.carry, req, list(req.seq.to_mouth), solver.tol,
                                   tried)
        # the last keyframe (in the mouth) moved the least that puts the food at the mouth
        q_fit, fit_ok = _clear(worlds.carry, kposes[-1], [ik.Goal(m.n + 1, req.mouth)],
                               solver.tol, converged=False)
        if fit_ok:
            kposes[-1] = q_fit
        else:
            tried.append("the in-mouth keyframe left as it is (no clear pose near it puts the "
                         "food at the mouth)")
        q_mouth = kposes[-1]
        back_names, back_poses = _keyframes(worlds.back, req, list(req.seq.to_rest[:-1]),
                                            solver.tol, tried, keep_last=False)
        back_names.append(req.seq.to_rest[-1])
        back_poses.append(req.rest)
    else:
        q_near, q_mouth, mouth_ok = mouth_by_ik(m, solver, q_lift, hold, offset, req.mouth)
        q_near = _clear(worlds.carry, q_near, [], solver.tol)[0]
        # IK may curl the tip against the trunk's own root: the food at the mouth, the rest
        # of the trunk clear
        q_mouth, mouth_ok = _clear(worlds.carry, q_mouth, [ik.Goal(m.n + 1, req.mouth)],
                                   solver.tol, mouth_ok)
        names, kposes = ["below the mouth", "in the mouth"], [q_near, q_mouth]
        back_names, back_poses = ["below the mouth", "rest"], [q_near, req.rest]
        if not mouth_ok:
            tried.append("the food to the mouth by IK")
    # Straight down in joint space when that is clear (every joint moves one way: no
    # back-and-forth at the food); else through the IK poses along the line.
    if opt.path_margin(worlds.touch, np.stack([q_above, q_grasp])) >= 0.0:
        descent = [q_grasp]
    parts = [approach, Part(SCENES[0], [q_above, *descent]),
             Part(SCENES[1], [q_grasp, *lift_poses])]
    to_mouth = list(zip(names, kposes, strict=True))
    to_rest = list(zip(back_names, back_poses, strict=True))
    for scene, world, start, stops in ((1, worlds.carry, q_lift, to_mouth),
                                       (2, worlds.back, q_mouth, to_rest)):
        legs = _through(req, world, start, stops, SCENES[scene], tried)
        if legs is None:
            return refuse("no_path")
        for (name, pose), leg in legs:
            key_poses.append((name, scene, pose))
            parts.append(leg)
    return Route(parts, key_poses, q_grasp, err, True, lift_ok and mouth_ok, q_mouth, hold,
                 offset, False, tried, worlds=worlds)
