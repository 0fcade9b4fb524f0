"""The default planner: every phase of the feed planned in the scene it is given.

rest -> above the food -> grasp -> lift -> (the keyframes, or IK) -> mouth -> rest.

1. **Goal poses** (`grasp_choice.grasp_poses`): the grasp and the pose above it by IK (the
   thesis's goals, `trunkbot.behaviors.grasp`), from rest; a pose that IK leaves within the
   clearance of anything is moved clear with its goals held (`optimise.clear_pose`, SLSQP). When
   that gives no clear grasp, the least-squares search (`grasp_search`: what a grasp must be, not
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

import numpy as np
from threadpoolctl import threadpool_limits

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.motion import keyframes as kf
from trunkbot.planning import grasp_search as gs
from trunkbot.planning import optimise as opt
from trunkbot.planning.collision import CHECK_TOL_M, Held, World
from trunkbot.planning.grasp_choice import grasp_poses, grasp_spec
from trunkbot.planning.ik_poses import (
    Carry,
    Obstacles,
    Solver,
    attach_offset,
    carried_positions,
    holding_frame,
    mouth_by_ik,
)
from trunkbot.planning.route import SCENES, Part, Request, Route
from trunkbot.planning.steps import (
    DESCENT_STEPS,
    clear_near,
    line_poses,
    timed_clear,
)
from trunkbot.planning.stops import held_still, swing_less, unturned
from trunkbot.planning.worlds import Worlds, contact_from, make_worlds

log = logging.getLogger(__name__)

SEED_STEP_RAD = 0.05  # a leg's seed has a pose every this much of its largest joint travel
KNOT_STEP_RAD = 0.25  # an optimised leg: a free pose every this much (few: L-BFGS-B's cost
MIN_KNOTS = 5  # grows with the number of variables)
OVER_FOOD = "over the food again"  # the key pose of the way back that reverses the approach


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
            or not timed_clear(relaxed, [rest, res.angles]):
        tried.append(f"at rest {what}: no way clear of it found that does not come closer "
                     f"first (the straight way to the nearest clear pose)")
        return None
    worlds.start, worlds.rest = relaxed, rest
    tried.append(f"at rest {what}: the feed starts by moving clear (no closer than that) "
                 f"and ends by settling back")
    return Part(SCENES[0], [rest, res.angles])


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
    if opt.path_margin(world, fine) >= 0.0 and timed_clear(world, fine):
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
    q_fit, ok = clear_near(world, q, goal, solver.tol, converged=False, load=load)
    if ok:
        return q_fit, True
    raw = req.keys.pose(req.model, name, req.side)
    for seed in (raw, lambda: mouth_by_ik(req.model, solver, raw, hold, offset, req.mouth)[1]):
        start = seed() if callable(seed) else seed
        q_try, ok = clear_near(world, start, goal, solver.tol, converged=False, load=load)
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
    if not timed_clear(world, back.poses, back.curve):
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
        q, ok = clear_near(world, req.keys.pose(req.model, name, req.side), [], tol, load=load)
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


def _as_timed(world: World, scene: str, res: opt.PathResult, loose: bool = False
              ) -> Part | None:
    """An optimised leg as a Part whose timed curve is clear: the spline itself, else (it
    bulges, or overshoots a joint limit between its knots) its dense samples, within the
    limits, through which PCHIP (shape-preserving: no overshoot) runs; None when neither.
    ``loose``: also a leg the optimiser did not accept (`PathResult.clear`)."""
    if not res.clear and not loose:
        return None
    if timed_clear(world, res.poses, res.curve):
        return Part(scene, list(res.poses), res.curve)
    m = world.model
    dense = m.clip(opt.spline_samples(res.poses, 2 * opt.DENSE_STEP_RAD))
    if timed_clear(world, dense):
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

    clear = [c for c in ([*poses], [poses[-1]]) if ok and timed_clear(world, [q_grasp, *c])]
    for c in clear:
        if held(c):
            return c, True
    heights = [req.distances.lift_m * k / DESCENT_STEPS for k in range(1, DESCENT_STEPS + 1)]
    aim = None if load is None else gs.LoadAim(load.loads, load.payload_kg, load.held)
    ups = gs.raise_poses(lambda h: world, grasp_spec(req), q_grasp, heights, solver.tol,
                         load=aim)
    if ups is not None and timed_clear(world, [q_grasp, *ups]) and held(ups):
        return ups, True
    if clear:
        return clear[0], True
    if aim is not None:  # none held: the raised grasp as without a load
        ups = gs.raise_poses(lambda h: world, grasp_spec(req), q_grasp, heights, solver.tol)
    if ups is not None and timed_clear(world, [q_grasp, *ups]):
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
    q_above, descent, q_grasp, goals, err, ok = grasp_poses(req, worlds, solver, tried)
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
    lift_poses, lift_ok = line_poses(worlds.lift, solver, q_grasp, goals,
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
        q_near = clear_near(worlds.carry, q_near, [], solver.tol)[0]
        # IK may curl the tip against the trunk's own root: the food at the mouth, the rest
        # of the trunk clear
        q_mouth, mouth_ok = clear_near(worlds.carry, q_mouth, [ik.Goal(m.n + 1, req.mouth)],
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
