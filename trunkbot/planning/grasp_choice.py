"""The grasp a feed takes: the thesis's goals by IK from rest, the ``ready`` shape and straight,
then the least-squares search (`grasp_search`); the way down onto it; and, where the servos'
load is planned for, the grasp they hold (`servo_fraction`)."""

from __future__ import annotations

import numpy as np

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.planning import grasp_search as gs
from trunkbot.planning import optimise as opt
from trunkbot.planning.collision import CHECK_TOL_M, World
from trunkbot.planning.ik_poses import Solver, plan_wrap
from trunkbot.planning.route import Request
from trunkbot.planning.steps import DESCENT_STEPS, clear_near, line_poses
from trunkbot.planning.worlds import Worlds

WRAP_REACH_M = 0.1  # the wrap's IK this far off its points: not moved clear onto them


TABLE_GAP_M = 0.008  # the wrap's flesh this much beyond the clearance above the table (the
# flesh between the wrapping points sags below them)


def grasp_poses(req: Request, worlds: Worlds, solver: Solver, tried: list[str]):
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
            found = searched(req, worlds, solver, fixed + seeds + others, tried)
            if found is not None and (best is None or not best[-1]
                                      or lighter(req, found, best)):
                return found
            if best is not None and not best[-1]:
                break
        far = ""
        if req.grasp == "pinch":
            above, grip = g.pinch_goals(m, pos, food.radius_m, dist.approach_m)
            high, goals = g.from_above(m, above), g.from_above(m, grip)
            first = solver.solve_clear(high, start)
            q_above, ok_a = clear_near(worlds.approach, first.angles, high, solver.tol,
                                   first.converged)
        else:
            reach, goals, _, _, conv = plan_wrap(m, solver, food, pos, req.side,
                                                 req.scene.table, start, dist,
                                                 worlds.approach.clearance + TABLE_GAP_M)
            high = g.lifted(goals, dist.approach_m)
            off = float(max(ik.goal_errors(m, reach[1], high)))
            if conv or off <= WRAP_REACH_M:
                q_above, ok_a = clear_near(worlds.approach, reach[1], high, solver.tol, conv)
            else:  # IK left the wrap's points far off: out of reach from this start (the
                # constrained fit never closed such gaps, at 0.6-1.5 s each); the search follows
                q_above, ok_a = reach[1], False
                far = f"IK left the wrap's points {off * 1000:.0f} mm off"
        descent, ok_d = (line_poses(worlds.touch, solver, q_above, high, goals, stop_early=True)
                         if ok_a else ([q_above], False))
        q_grasp = descent[-1]
        err = float(max(ik.goal_errors(m, q_grasp, goals)))
        hold = g.hold_check(m, q_grasp, req.grasp, pos, food.radius_m, g.PLAN_HOLD_MARGIN_M)
        got = (q_above, descent, q_grasp, goals, err, ok_a and ok_d)
        if ok_a and ok_d and hold.holds:
            heavy = grasp_load(req, got)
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


def servo_fraction(req: Request, poses: list[np.ndarray], food: bool) -> float:
    """The largest load fraction of any servo over ``poses``, the food (``food``) held at
    its place on the table (the grasp) or none (the way down)."""
    lo = req.loads
    held = np.asarray(req.position, float) if food else None
    return float(lo.fractions(req.model, np.stack(poses), req.food.mass_kg, held).max())


def grasp_load(req: Request, got: tuple) -> float | None:
    """The worst servo's load fraction at a grasp's poses (``grasp_poses``' tuple) when it
    is above ``mass.max_load_fraction``, else None (held, or no load planned for). The
    thesis's own grasp is kept up to the limit itself: a grasp by the search instead, aimed
    lower, is another pose, whose way may be blocked."""
    if req.loads is None:
        return None
    q_above, descent, q_grasp = got[0], got[1], got[2]
    worst = max(servo_fraction(req, [q_grasp], True),
                servo_fraction(req, [q_above, *descent[:-1]], False))
    return worst if worst > req.loads.limit else None


def lighter(req: Request, a: tuple, b: tuple) -> bool:
    """Does grasp ``a`` load the servos less than ``b`` (both reached)?"""
    if req.loads is None:
        return False
    return (grasp_load(req, a) or 0.0) < (grasp_load(req, b) or 0.0)


def grasp_spec(req: Request) -> gs.GraspSpec:
    return gs.GraspSpec(req.grasp, np.asarray(req.position, float), req.food.radius_m,
                        req.distances.wrap_gap_m, req.side)


def searched(req: Request, worlds: Worlds, solver: Solver, seeds: list[np.ndarray],
              tried: list[str]):
    """The least-squares grasp-pose search (`grasp_search`) when the thesis's goals give no
    clear pose: a grasp pose, then the way down as that grasp raised step by step (the pose
    above the food the highest), each clear; the same tuple as `grasp_poses`, or None."""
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
        if down_clear(worlds.touch, q_grasp, ups):
            if req.loads is None or (servo_fraction(req, [q_grasp], True) <= req.loads.pose_limit
                                     and servo_fraction(req, ups, False)
                                     <= req.loads.pose_limit):
                found = (q_grasp, ups)
                break
            heavy = heavy or (q_grasp, ups)
            why = "found, but the servos would not hold it"
            continue
        why = "found, but the way down between its poses not clear"
    if found is None and heavy is not None:
        found = heavy
    if found is None and lower is not None and down_clear(worlds.touch, *lower):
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


def down_clear(world: World, q_grasp: np.ndarray, ups: list[np.ndarray]) -> bool:
    """Is the way down through the raised poses ``ups`` (lowest first) onto ``q_grasp`` clear
    between its poses too?"""
    return opt.path_margin(world, np.stack([*ups[::-1], q_grasp])) >= 0.0
