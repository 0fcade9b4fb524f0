"""The default planner: every phase of the feed planned in the scene it is given.

rest -> above the food -> grasp -> lift -> (the keyframes, or IK) -> mouth -> rest.

1. **Goal poses** (`_grasp_poses`): the grasp and the pose above it by IK (the thesis's goals,
   `trunkbot.behaviors.grasp`), from rest; a pose that IK leaves within the clearance of
   anything is moved clear with its goals held (`optimise.clear_pose`, SLSQP). When that
   gives no clear grasp, the least-squares search (`grasp_search`: what a grasp must be, not
   the thesis's exact goals) from rest, the raised ``ready`` shape, straight and seeded random
   starts, its way down the same grasp raised step by step; the thesis's goals from the other
   starts only when the first reached the food but would not hold it. No clear grasp pose:
   the food is out of reach (``out_of_reach``), and the refusal lists what was tried.
2. **Key poses**: the thesis's keyframes for the kind of food (its *style*), each moved clear
   the same way (no goals: the nearest clear shape) when it is not.
3. **Paths** between consecutive poses (`_leg`): the quaternion blend of the thesis seeds a
   trajectory optimisation (`optimise.optimise_path`); when that cannot clear it, the way
   through the raised ``ready`` shape is tried, then a sampling planner (`sampling`, OMPL)
   whose path is shortcut and then optimised the same way. No clear path: ``no_path``.
4. **Descent and lift**: straight down onto the food and straight up with it, by IK along the
   line (the joints move one way: no back-and-forth at the food), each pose cleared.
5. **A resting trunk within the clearance** (not touching): the feed moves clear first, on
   the straight way to the nearest clear pose, no obstacle closer than at rest
   (`_move_clear`, `collision.World.relaxed_at`), and settles back the same way last.

What each stretch must keep clear of is a `collision.World`: the food is an obstacle until
it is grasped (only the grasping spheres may touch it), then it is carried (and kept clear of
the table, the items and the head itself); the scene's other items and the head always are.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.motion import keyframes as kf
from trunkbot.planning import grasp_search as gs
from trunkbot.planning import optimise as opt
from trunkbot.planning import timing as ptiming
from trunkbot.planning.collision import CHECK_TOL_M, Ball, Held, World
from trunkbot.planning.ik_poses import (
    Carry,
    Obstacles,
    Solver,
    attach_offset,
    carried_positions,
    holding_frame,
    mouth_by_ik,
    plan_wrap,
)
from trunkbot.planning.route import SCENES, Part, Request, Route
from trunkbot.planning.stops import held_still, swing_less, unturned

log = logging.getLogger(__name__)

WRAP_REACH_M = 0.1  # the wrap's IK this far off its points: not moved clear onto them
DESCENT_STEPS = 4  # IK poses on the straight way down onto the food (and up with it)
SEED_STEP_RAD = 0.05  # a leg's seed has a pose every this much of its largest joint travel
KNOT_STEP_RAD = 0.25  # an optimised leg: a free pose every this much (few: L-BFGS-B's cost
MIN_KNOTS = 5  # grows with the number of variables)
OVER_FOOD = "over the food again"  # the key pose of the way back that reverses the approach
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


MOVED_CLEAR = "moved clear"  # the key pose a resting trunk within the clearance moves to first
BEFORE_REST = "clear, before rest"  # and comes back to before it settles at rest
ESCAPE_STEPS = 8  # the straight way from rest to the pose moved clear is checked at these
# many poses per DENSE_STEP_RAD (it is short: it must not come closer on the way)


def _move_clear(worlds: Worlds, rest: np.ndarray, tried: list[str]) -> Part | None:
    """A resting trunk within the clearance of something but not touching it: the straight
    way (in joint space) to the nearest pose clear of everything, if along it the trunk comes
    no closer to anything than at rest (`World.relaxed_at`); None when it is touching, or no
    such way is found (what was tried goes to ``tried``). Sets ``worlds.start``."""
    world = worlds.approach
    what = world.explain(rest)
    if float(world.with_(clearance=0.0).worst(rest[None])[0]) < -CHECK_TOL_M:
        tried.append(f"at rest {what}: the resting trunk touches it")
        return None
    relaxed = world.relaxed_at(rest)
    res = opt.clear_pose(world, rest, [], buffer=2 * opt.BUFFER_M)
    path = opt.densify(np.stack([rest, res.angles]), opt.DENSE_STEP_RAD / ESCAPE_STEPS)
    if not res.ok(0.0) or float(relaxed.worst(path).min()) < -CHECK_TOL_M \
            or not _timed_clear(relaxed, [rest, res.angles]):
        tried.append(f"at rest {what}: no way clear of it found that does not come closer "
                     f"first (the straight way to the nearest clear pose)")
        return None
    worlds.start, worlds.rest = relaxed, rest
    tried.append(f"at rest {what}: the feed starts by moving clear (no closer than that) "
                 f"and ends by settling back")
    return Part(SCENES[0], [rest, res.angles])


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
        res = opt.clear_pose(world, q, _goals(goals))
        out, ok = res.angles, res.ok(tol)
    if held(out):
        return out, ok
    res = opt.clear_pose(world, q, _goals(goals), load=load)
    if res.ok(tol) and held(res.angles):
        return res.angles, True
    return out, ok


def _line(world: World, solver: Solver, q0: np.ndarray, goals_from: list[ik.Goal],
          goals_to: list[ik.Goal], carry: Carry | None = None, stop_early: bool = False
          ) -> tuple[list[np.ndarray], bool]:
    """Poses along the straight line between two goal sets (IK from the last), each clear;
    with ``stop_early``, none after the first that is not (the search moves on)."""
    poses, q, ok = [], q0, True
    for k in range(1, DESCENT_STEPS + 1):
        goals = _lerp_goals(goals_from, goals_to, k / DESCENT_STEPS)
        res = solver.solve(goals, q)
        q, good = _clear(world, res.angles, goals, solver.tol, res.converged)
        ok = ok and good
        poses.append(q)
        if stop_early and not ok:
            return poses, False
    return poses, ok and opt.path_margin(world, np.stack([q0, *poses])) >= 0.0


def _blend(poses: list[np.ndarray], step: float, least: int = 2) -> np.ndarray:
    """The thesis's blend through ``poses``, a pose every ``step`` rad (K, N, 2)."""
    travel = sum(float(np.abs(b - a).max()) for a, b in itertools.pairwise(poses))
    k = max(least, int(np.ceil(travel / step)) + 1)
    path = kf.BlendedPath(np.stack(poses))(np.linspace(0.0, 1.0, k))
    return held_still(path) if len(poses) == 2 else path  # a waiting servo stays put


def _leg(req: Request, world: World, a: np.ndarray, b: np.ndarray, scene: str,
         tried: list[str], what: str, holds: Callable[[np.ndarray], bool] | None = None,
         load: opt.PathLoad | None = None) -> Part | None:
    """A clear path from ``a`` to ``b`` (a Part of ``scene``, from rest to rest), or None;
    what was tried goes to ``tried``. With ``holds``, a clear path the servos would not hold
    (the static load check on its poses) is optimised again with the gravity-torque cost
    ``load``, then gives way to the next seed's; if no seed's is held, the first clear one is
    returned (the behaviour's load check then says why). A leg asked for again (same world,
    ends and hold test) is the same answer: it is planned once."""
    key = (id(world), a.tobytes(), b.tobytes(), scene, what, id(holds), id(load))
    if key not in req.legs:
        before = len(tried)
        part = _plan_leg(req, world, a, b, scene, tried, what, holds, load)
        req.legs[key] = (part, tried[before:])
        return part
    part, said = req.legs[key]
    tried.extend(said)
    return part


def _plan_leg(req: Request, world: World, a: np.ndarray, b: np.ndarray, scene: str,
              tried: list[str], what: str, holds: Callable[[np.ndarray], bool] | None,
              load: opt.PathLoad | None = None) -> Part | None:
    """`_leg`, planned."""
    seeds = [("the blend", [a, b])]
    if req.keys.ready is not None:
        seeds.append(("the blend through the ready shape",
                      [a, req.keys.pose(req.model, req.keys.ready, req.side), b]))
    unheld: Part | None = None
    near: list[opt.PathResult] = []  # optimised, clear, but by less than the spline's ACCEPT_M
    for name, vias in seeds:
        part, res = _seeded_leg(world, scene, vias, load)
        if part is None:
            assert res is not None
            tried.append(f"{what}: optimised {name} "
                         f"({world.explain_path(opt.spline_samples(res.poses))})")
            if res.curve == "spline" and res.margin_m >= 0.0:
                near.append(res)
            continue
        if holds is None or _part_held(part, holds):
            return part
        tried.append(f"{what}: {name}: clear, but the servos would not hold it")
        unheld = unheld or part
        if load is not None:
            knots = (np.stack(part.poses) if part.curve == "spline"
                     else _blend(vias, KNOT_STEP_RAD, MIN_KNOTS))
            bent = _as_timed(world, scene, opt.optimise_path(world, knots, load=load))
            if bent is not None and _part_held(bent, holds):
                tried.append(f"{what}: {name} bent to a path the servos hold")
                return bent
    if unheld is not None:
        return unheld
    from trunkbot.planning import sampling

    path = sampling.plan(world, a, b)
    if path is None:  # a second, independent try: the same leg grown from its other end
        back = sampling.plan(world, b, a)
        path = None if back is None else back[::-1]
    if path is not None:
        # a control pose every KNOT_STEP_RAD along the (few-vertex) path found: a spline of
        # its vertices alone would cut its corners, where the obstacles are
        knots = opt.densify(path, KNOT_STEP_RAD)
        part = _as_timed(world, scene, opt.optimise_path(world, knots, own_turns=False,
                                                         load=load))
        if part is None and load is not None:
            part = _as_timed(world, scene, opt.optimise_path(world, knots, own_turns=False))
        if part is not None:
            return part
    tried.append(f"{what}: {sampling.describe()}")
    for res in near:  # the last resort: an optimised leg clear by less than ACCEPT_M, if its
        # timed curve is clear (the whole plan's check at the control rate still follows)
        part = _as_timed(world, scene, res, loose=True)
        if part is not None:
            tried.append(f"{what}: the optimised leg clear by {res.margin_m * 1000:.1f} mm "
                         f"(less than the {opt.ACCEPT_M * 1000:.1f} mm it is asked first)")
            return part
    return None


def _part_held(part: Part, holds: Callable[[np.ndarray], bool]) -> bool:
    """Do the servos hold ``part`` (its curve sampled densely)?"""
    poses = np.stack(part.poses)
    return holds(opt.spline_samples(poses) if part.curve == "spline" else poses)


def _seeded_leg(world: World, scene: str, vias: list[np.ndarray],
                load: opt.PathLoad | None = None
                ) -> tuple[Part | None, opt.PathResult | None]:
    """A clear, timed path through ``vias`` (the thesis's own blend if it is clear, else the
    blend optimised, with the gravity-torque cost ``load`` if that is clear too; None when
    neither is clear), and the optimiser's result."""
    fine = _blend(vias, SEED_STEP_RAD)
    if opt.path_margin(world, fine) >= 0.0 and _timed_clear(world, fine):
        # the thesis's own blend is clear: keep it
        return Part(scene, list(fine)), None
    seed = _blend(vias, KNOT_STEP_RAD, MIN_KNOTS)
    res = opt.optimise_path(world, seed, load=load)
    if not res.clear and load is not None:
        res = opt.optimise_path(world, seed)
    part = _as_timed(world, scene, res)
    if part is None and res.clear:
        # clear where the planner sampled it, not where timing does: more to spare
        part = _as_timed(world, scene,
                         opt.optimise_path(world, res.poses, buffer=3 * opt.BUFFER_M))
    return part, res


def _through(req: Request, world: World, start: np.ndarray,
             stops: list[tuple[str, np.ndarray]], scene: str, tried: list[str],
             holds: Callable[[np.ndarray], bool] | None = None,
             load: opt.PathLoad | None = None,
             ) -> list[tuple[tuple[str, np.ndarray], Part]] | None:
    """Legs from ``start`` through the key poses ``stops`` (name, pose) to the last: a key
    pose that no clear leg reaches is left out (the leg goes on to the next one); None when
    the last cannot be reached. ``holds``, ``load``: as `_leg`'s, for every leg."""
    out = []
    a = start
    k = 0
    while k < len(stops):
        name, b = stops[k]
        leg = _leg(req, world, a, b, scene, tried, f"to {name}", holds, load)
        if leg is not None:
            out.append(((name, b), leg))
            a = b
        elif k == len(stops) - 1:
            return None
        else:
            tried.append(f"left out the keyframe {name} (no clear way to it)")
        k += 1
    return out


def _in_mouth(req: Request, world: World, solver: Solver, q: np.ndarray, name: str,
              hold: int, offset: np.ndarray, load: opt.PathLoad | None = None
              ) -> tuple[np.ndarray, bool]:
    """The in-mouth keyframe moved the least that puts the food at the mouth: from ``q`` (the
    keyframe as `_keyframes` cleared it), else from the keyframe itself (clearing it without
    the goal can end far from it, over a high table near the root), else from where IK takes
    the food to the mouth from it."""
    goal = [ik.Goal(req.model.n + 1, req.mouth)]
    q_fit, ok = _clear(world, q, goal, solver.tol, converged=False, load=load)
    if ok:
        return q_fit, True
    raw = req.keys.pose(req.model, name, req.side)
    for seed in (raw, lambda: mouth_by_ik(req.model, solver, raw, hold, offset, req.mouth)[1]):
        start = seed() if callable(seed) else seed
        q_try, ok = _clear(world, start, goal, solver.tol, converged=False, load=load)
        if ok:
            return q_try, True
    return q_fit, False


def _back_the_way_it_came(req: Request, world: World, start: np.ndarray,
                          stops: list[tuple[str, np.ndarray]], q_above: np.ndarray,
                          approach: Part, tried: list[str]
                          ) -> list[tuple[tuple[str, np.ndarray], Part]] | None:
    """Back to rest when no leg to it is clear (over a high table near the root the trunk
    must fold down behind the table's edge, a narrow passage): out over where the food was,
    then the way to the food reversed. That way is clear with the food on the table, so with
    it eaten too (the world here is a subset of the approach's); its timed curve is checked."""
    back = Part(approach.scene, approach.poses[::-1], approach.curve)
    if not _timed_clear(world, back.poses, back.curve):
        return None
    legs = _through(req, world, start, [*stops[:-1], (OVER_FOOD, q_above)], SCENES[2], tried)
    if legs is None:
        return None
    tried.append("back to rest the way it came (over the food, then the way there reversed)")
    return [*legs, (stops[-1], Part(SCENES[2], back.poses, back.curve))]


def _keyframes(world: World, req: Request, names: list[str], tol: float, tried: list[str],
               keep_last: bool = True, load: opt.PathLoad | None = None
               ) -> tuple[list[str], list[np.ndarray]]:
    """The thesis's keyframes (the style), each moved clear (and, with ``load``, to a pose the
    servos hold) when it is not; one that cannot be cleared is left out (the way goes from its
    neighbour to the next) — except the last with ``keep_last`` (in the mouth), which the next
    step then refuses if it is not clear."""
    out_names, out_poses = [], []
    for k, name in enumerate(names):
        q, ok = _clear(world, req.keys.pose(req.model, name, req.side), [], tol, load=load)
        last = keep_last and k == len(names) - 1
        heavy = 0.0 if load is None else load.worst(req.model, q[None])
        if load is not None and ok and not last and heavy > load.loads.limit:
            # no pose near it that the servos hold: the way goes from its neighbour to the
            # next, bent below the load limit (`_leg`)
            tried.append(f"left out the keyframe {name} (the servos would not hold it: "
                         f"{heavy:.0%} of a stall torque)")
            continue
        if ok or last:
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
    seeds: list[np.ndarray] = []
    for k, (name, start) in enumerate(starts):
        if k == 1:  # the first start failed: the least-squares search, which starts from
            # the others too (and from where the first one's IK got); the thesis goals from
            # the other starts only when the search finds nothing (they rarely do then).
            # A fixed start first (the raised ``ready`` shape): the grasp it leads to moves
            # with the food, where an IK result's start can jump between nearby placements
            fixed = [s for name, s in starts if name == "ready"]
            others = [s for name, s in starts if name != "ready"]
            found = _searched(req, worlds, solver, fixed + seeds + others, tried)
            if found is not None and (best is None or not best[-1]
                                      or _lighter(req, found, best)):
                return found
            if best is not None and not best[-1]:
                break
        far = ""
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
            off = float(max(ik.goal_errors(m, reach[1], high)))
            if conv or off <= WRAP_REACH_M:
                q_above, ok_a = _clear(worlds.approach, reach[1], high, solver.tol, conv)
            else:  # IK left the wrap's points far off: out of reach from this start (the
                # constrained fit never closed such gaps, at 0.6-1.5 s each); the search follows
                q_above, ok_a = reach[1], False
                far = f"IK left the wrap's points {off * 1000:.0f} mm off"
        descent, ok_d = (_line(worlds.touch, solver, q_above, high, goals, stop_early=True)
                         if ok_a else ([q_above], False))
        q_grasp = descent[-1]
        err = float(max(ik.goal_errors(m, q_grasp, goals)))
        hold = g.hold_check(m, q_grasp, req.grasp, pos, food.radius_m, g.PLAN_HOLD_MARGIN_M)
        got = (q_above, descent, q_grasp, goals, err, ok_a and ok_d)
        if ok_a and ok_d and hold.holds:
            heavy = _grasp_load(req, got)
            if heavy is None:
                return got
            # reached and held, but the servos would not hold it: on to the search (which
            # aims for a pose they hold); this one if none is better
            tried.append(f"grasp from {name}: the servos would not hold it ({heavy:.0%} of a "
                         f"stall torque)")
            if best is None or not best[-1]:
                best = got
            seeds.append(q_grasp)
            continue
        why = (far if far else
               f"the pose above the food not clear ({worlds.approach.explain(q_above)})"
               if not ok_a else
               f"the way down not clear ({worlds.touch.explain_path(np.stack(descent))})"
               if not ok_d else f"would not hold ({hold.describe()})")
        tried.append(f"grasp from {name}: {why}")
        if ok_a and ok_d and (best is None or not best[-1]):
            best = got  # reached, but does not hold: the hold check refuses it (no_hold)
        best = best or got
        seeds.append(q_grasp)
    return best


def _servo_fraction(req: Request, poses: list[np.ndarray], food: bool) -> float:
    """The largest load fraction of any servo over ``poses``, the food (``food``) held at
    its place on the table (the grasp) or none (the way down)."""
    lo = req.loads
    held = np.asarray(req.position, float) if food else None
    return float(lo.fractions(req.model, np.stack(poses), req.food.mass_kg, held).max())


def _grasp_load(req: Request, got: tuple) -> float | None:
    """The worst servo's load fraction at a grasp's poses (``_grasp_poses``' tuple) when it
    is above ``mass.max_load_fraction``, else None (held, or no load planned for). The
    thesis's own grasp is kept up to the limit itself: a grasp by the search instead, aimed
    lower, is another pose, whose way may be blocked."""
    if req.loads is None:
        return None
    q_above, descent, q_grasp = got[0], got[1], got[2]
    worst = max(_servo_fraction(req, [q_grasp], True),
                _servo_fraction(req, [q_above, *descent[:-1]], False))
    return worst if worst > req.loads.limit else None


def _lighter(req: Request, a: tuple, b: tuple) -> bool:
    """Does grasp ``a`` load the servos less than ``b`` (both reached)?"""
    if req.loads is None:
        return False
    return (_grasp_load(req, a) or 0.0) < (_grasp_load(req, b) or 0.0)


def grasp_spec(req: Request) -> gs.GraspSpec:
    return gs.GraspSpec(req.grasp, np.asarray(req.position, float), req.food.radius_m,
                        req.distances.wrap_gap_m, req.side)


def _searched(req: Request, worlds: Worlds, solver: Solver, seeds: list[np.ndarray],
              tried: list[str]):
    """The least-squares grasp-pose search (`grasp_search`) when the thesis's goals give no
    clear pose: a grasp pose, then the way down as that grasp raised step by step (the pose
    above the food the highest), each clear; the same tuple as `_grasp_poses`, or None."""
    m, dist = req.model, req.distances
    spec = grasp_spec(req)
    heights = [dist.approach_m * k / DESCENT_STEPS for k in range(1, DESCENT_STEPS + 1)]
    top = heights[-1] - 1e-9
    found, lower, why = None, None, f"no clear {req.grasp} pose"
    heavy = None  # a clear grasp whose way down is clear too, but the servos would not hold
    load = None if req.loads is None else gs.LoadAim(req.loads, req.food.mass_kg)
    # the first grasp pose whose way down is clear (at the edge of reach one grasp may have
    # none where another, from another start, has) and that the servos hold; else one whose
    # way down starts lower (at the top of reach no pose is the full approach height above
    # the grasp); else the first that they do not hold (the load check says why)
    for q_grasp in gs.candidates(worlds.touch, spec, seeds, solver.tol, load=load):
        ups = gs.raise_poses(lambda h: worlds.approach if h >= top else worlds.touch, spec,
                             q_grasp, heights, solver.tol, partial=True,
                             load=None if load is None else load.without_food())
        assert ups is not None
        if len(ups) < len(heights):
            why = "found, but no clear way down onto it from the approach height"
            # the highest raised pose clear of the food too is where the way down starts
            while ups and worlds.approach.worst(ups[-1][None])[0] < -CHECK_TOL_M:
                ups.pop()
            if ups and (lower is None or len(ups) > len(lower[1])):
                lower = (q_grasp, ups)
            continue
        if _down_clear(worlds.touch, q_grasp, ups):
            if req.loads is None or (_servo_fraction(req, [q_grasp], True) <= req.loads.pose_limit
                                     and _servo_fraction(req, ups, False)
                                     <= req.loads.pose_limit):
                found = (q_grasp, ups)
                break
            heavy = heavy or (q_grasp, ups)
            why = "found, but the servos would not hold it"
            continue
        why = "found, but the way down between its poses not clear"
    if found is None and heavy is not None:
        found = heavy
    if found is None and lower is not None and _down_clear(worlds.touch, *lower):
        found = lower
        tried.append(f"grasp by least squares: the way down from "
                     f"{heights[len(lower[1]) - 1] * 1000:.0f} mm above the grasp (not "
                     f"{heights[-1] * 1000:.0f}: no clear pose that high)")
    if found is None:
        tried.append(f"grasp by least squares from {len(seeds)} + {gs.RANDOM_STARTS} starts: "
                     f"{why}")
        return None
    q_grasp, ups = found
    q_above, descent = ups[-1], [*ups[-2::-1], q_grasp]
    if req.grasp == "pinch":
        goals = [ik.Goal(m.n, g.pinch_goals(m, req.position, req.food.radius_m, 0.0)[1])]
    else:
        pts = m.fk(q_grasp)
        goals = [ik.Goal(k, pts[k].copy()) for k in g.wrap_points(m.n)]
    err = float(max(ik.goal_errors(m, q_grasp, goals)))
    return q_above, descent, q_grasp, goals, err, True


def _down_clear(world: World, q_grasp: np.ndarray, ups: list[np.ndarray]) -> bool:
    """Is the way down through the raised poses ``ups`` (lowest first) onto ``q_grasp`` clear
    between its poses too?"""
    return opt.path_margin(world, np.stack([*ups[::-1], q_grasp])) >= 0.0


def _timed_clear(world: World, poses: list[np.ndarray] | np.ndarray, curve: str = "linear"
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


def _as_timed(world: World, scene: str, res: opt.PathResult, loose: bool = False
              ) -> Part | None:
    """An optimised leg as a Part whose timed curve is clear: the spline itself, else (it
    bulges, or overshoots a joint limit between its knots) its dense samples, within the
    limits, through which PCHIP (shape-preserving: no overshoot) runs; None when neither.
    ``loose``: also a leg the optimiser did not accept (`PathResult.clear`)."""
    if not res.clear and not loose:
        return None
    if _timed_clear(world, res.poses, res.curve):
        return Part(scene, list(res.poses), res.curve)
    m = world.model
    dense = m.clip(opt.spline_samples(res.poses, 2 * opt.DENSE_STEP_RAD))
    if _timed_clear(world, dense):
        return Part(scene, list(dense))
    return None


def _lift(req: Request, world: World, solver: Solver, q_grasp: np.ndarray,
          poses: list[np.ndarray], ok: bool, load: opt.PathLoad | None = None
          ) -> tuple[list[np.ndarray], bool]:
    """The lift as it will be timed: the IK poses along the line when their curve is clear,
    else straight up to the last in joint space, else the grasp raised by least squares (the
    hold kept); the IK poses (not ok) when none is. With ``load``, the first of these that
    the servos also hold (the raised grasp then aims for one they hold), else as without."""
    def held(ups: list[np.ndarray]) -> bool:  # the lift is short: up to the limit itself
        return load is None or (load.worst(world.model, opt.densify(np.stack([q_grasp, *ups])))
                                <= load.loads.limit)

    clear = [c for c in ([*poses], [poses[-1]]) if ok and _timed_clear(world, [q_grasp, *c])]
    for c in clear:
        if held(c):
            return c, True
    heights = [req.distances.lift_m * k / DESCENT_STEPS for k in range(1, DESCENT_STEPS + 1)]
    aim = None if load is None else gs.LoadAim(load.loads, load.payload_kg, load.held)
    ups = gs.raise_poses(lambda h: world, grasp_spec(req), q_grasp, heights, solver.tol,
                         load=aim)
    if ups is not None and _timed_clear(world, [q_grasp, *ups]) and held(ups):
        return ups, True
    if clear:
        return clear[0], True
    if aim is not None:  # none held: the raised grasp as without a load
        ups = gs.raise_poses(lambda h: world, grasp_spec(req), q_grasp, heights, solver.tol)
    if ups is not None and _timed_clear(world, [q_grasp, *ups]):
        return ups, True
    return poses, False


def build_route(req: Request) -> Route:
    """The route of `Request` (see the module docstring). One BLAS thread: the planner's
    matrices are small, and on a busy machine BLAS threads cost far more than they give."""
    with threadpool_limits(1):
        return _build_route(req)


def _build_route(req: Request) -> Route:
    m, food, pos, dist = req.model, req.food, req.position, req.distances
    worlds = make_worlds(req)
    tried: list[str] = []
    start, escape = req.rest, None
    if float(worlds.approach.worst(req.rest[None])[0]) < 0.0:
        escape = _move_clear(worlds, req.rest, tried)
        if escape is None:
            return Route([], [], req.rest, 0.0, False, False, req.rest, 0, np.zeros(3),
                         False, tried, "rest_blocked")
        start = escape.poses[-1]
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
    free = None if req.loads is None else opt.PathLoad(req.loads)  # nothing held
    approach = _leg(req, worlds.approach, start, q_above, SCENES[0], tried,
                    "rest -> above the food", req.holds, free)
    if approach is None:
        return refuse("no_path")
    if escape is not None:
        key_poses.insert(0, (MOVED_CLEAR, 0, start))

    # -- scene 2: lift and to the mouth, the food held --------------------------------------
    held = Held(hold, offset, food.radius_m)
    worlds.holding(held, contact_from(m.n, req.grasp))
    assert worlds.lift is not None and worlds.carry is not None and worlds.back is not None
    carry = Carry(hold, offset, food.radius_m)
    solver.table = req.scene.table
    lift_poses, lift_ok = _line(worlds.lift, solver, q_grasp, goals,
                                g.lifted(goals, dist.lift_m), carry)
    fed = None if req.loads is None else opt.PathLoad(req.loads, food.mass_kg, held)
    lift_poses, lift_ok = _lift(req, worlds.lift, solver, q_grasp, lift_poses, lift_ok, fed)
    q_lift = lift_poses[-1]
    key_poses.append(("lift", 1, q_lift))
    mouth_ok = True
    if req.mouth_mode == "keyframes":
        names, kposes = _keyframes(worlds.carry, req, list(req.seq.to_mouth), solver.tol,
                                   tried, load=fed)
        # the last keyframe (in the mouth) moved the least that puts the food at the mouth
        q_fit, fit_ok = _in_mouth(req, worlds.carry, solver, kposes[-1], names[-1], hold,
                                  offset, fed)
        if fit_ok:
            kposes[-1] = q_fit
        else:
            tried.append("the in-mouth keyframe left as it is (no clear pose near it puts the "
                         "food at the mouth)")
        q_mouth = kposes[-1]
        back_names, back_poses = _keyframes(worlds.back, req, list(req.seq.to_rest[:-1]),
                                            solver.tol, tried, keep_last=False, load=free)
        back_names.append(req.seq.to_rest[-1])
        back_poses.append(req.rest)
        # no servo turns back at a keyframe on the way to the mouth (`stops`); the in-mouth
        # pose, the goal, stays, and so do the way back's keyframes (it passes the eaten food
        # at the mouth, which no world holds)
        raw_kposes, kposes = kposes, unturned(worlds.carry, [q_lift, *kposes])[1:]
        if fed is not None:  # a turn is not taken out where the servos then would not hold
            kposes = [r if fed.worst(m, q[None]) > fed.loads.limit >= fed.worst(m, r[None])
                      else q for q, r in zip(kposes, raw_kposes, strict=True)]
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
    parts = [*([escape] if escape else []), approach, Part(SCENES[0], [q_above, *descent]),
             Part(SCENES[1], [q_grasp, *lift_poses])]
    to_mouth = list(zip(names, kposes, strict=True))
    to_rest = list(zip(back_names, back_poses, strict=True))
    if escape is not None:  # back to the pose moved clear, then settle at rest the same way
        to_rest[-1] = (BEFORE_REST, start)
    # the way to the mouth, like the way to the food, prefers a path the servos hold (with
    # the food where the trunk carries it), and so does the way back
    carrying = None if req.holds is None else (
        lambda poses: req.holds(poses, food.mass_kg, carried_positions(m, poses, hold, offset)))
    for scene, world, start, stops, holds, load in (
            (1, worlds.carry, q_lift, to_mouth, carrying, fed),
            (2, worlds.back, q_mouth, to_rest, req.holds, free)):
        legs = _through(req, world, start, stops, SCENES[scene], tried, holds, load)
        if scene == 1 and req.mouth_mode == "keyframes" and legs is not None:
            legs = swing_less(legs, kposes, raw_kposes, lambda: _through(
                req, worlds.carry, q_lift, list(zip(names, raw_kposes, strict=True)),
                SCENES[1], [], carrying, fed))
        if legs is None and scene == 2:
            legs = _back_the_way_it_came(req, world, start, stops, q_above, approach, tried)
        if legs is None:
            return refuse("no_path")
        for (name, pose), leg in legs:
            key_poses.append((name, scene, pose))
            parts.append(leg)
    if escape is not None:
        key_poses.append((back_names[-1], 2, req.rest))
        parts.append(Part(SCENES[2], escape.poses[::-1]))
    note, gap = "", None
    if escape is not None:
        gap = float(worlds.approach.worst(req.rest[None])[0]) + worlds.approach.clearance
        note = (f"the resting trunk is within the clearance: at rest "
                f"{worlds.approach.explain(req.rest)}; the feed moves it clear first and "
                f"settles back at rest last, no closer than that on the way; to give it its "
                f"clearance, move what it is close to")
    return Route(parts, key_poses, q_grasp, err, True, lift_ok and mouth_ok, q_mouth, hold,
                 offset, False, tried, worlds=worlds, rest_clearance_m=gap, rest_note=note)
