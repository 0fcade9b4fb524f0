"""The thesis baseline (``--planner keyframes``): key poses joined by quaternion blends, with
the table pushed out locally (THESIS.md §6). Reproducible, and the style the optimising
planner (`trunkbot.planning.phases`) starts from.
"""

from __future__ import annotations

import math

import numpy as np

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.behaviors.foods import Food, Table
from trunkbot.model import TrunkModel
from trunkbot.motion import keyframes as kf
from trunkbot.planning.ik_poses import (
    DESCENT_STEPS,
    WAY_MARGIN_M,
    Carry,
    Obstacles,
    Solver,
    attach_offset,
    carried_positions,
    holding_frame,
    mouth_by_ik,
    plan_wrap,
    pose_clearance,
    push_clear,
)
from trunkbot.planning.route import SCENES, Part, Request, Route


def path_clearance(model: TrunkModel, poses: list[np.ndarray], table: Table,
                   samples: int = 80) -> float:
    """The smallest table clearance (m) along the blended path through ``poses``."""
    path = kf.BlendedPath(np.stack(poses))
    return float(min(table.clearance(model.fk(a), model.radii).min()
                     for a in path(np.linspace(0.0, 1.0, samples))))


def clearest_way(model: TrunkModel, start: np.ndarray, end: np.ndarray,
                 candidates: list[list[np.ndarray]], table: Table) -> list[np.ndarray]:
    """The first list of via poses whose way from ``start`` to ``end`` keeps WAY_MARGIN_M
    from the table (else the one that comes closest to it)."""
    best, best_c = candidates[0], -math.inf
    for via in candidates:
        c = path_clearance(model, [start, *via, end], table)
        if c >= WAY_MARGIN_M:
            return via
        if c > best_c:
            best, best_c = via, c
    return best


def _clear_way(model: TrunkModel, keys: kf.KeyframeSet, rest: np.ndarray, target: np.ndarray,
               table: Table) -> list[np.ndarray]:
    """[rest] when the way from rest to ``target`` keeps clear of the table, else
    [rest, ready]: the trunk is raised first (keyframes' ``ready`` shape)."""
    if keys.ready is None:
        return [rest]
    via = clearest_way(model, rest, target, [[], [keys.pose(model, keys.ready)]], table)
    return [rest, *via]


def way_clearance(model: TrunkModel, a: np.ndarray, b: np.ndarray, table: Table | Obstacles,
                  carry: Carry | None = None, samples: int = 24) -> float:
    path = kf.BlendedPath(np.stack([a, b]))
    return float(min(pose_clearance(model, q, table, carry)[0][1:].min()
                     for q in path(np.linspace(0.0, 1.0, samples))))


def repair_way(model: TrunkModel, solver: Solver, poses: list[np.ndarray],
               table: Table | Obstacles,
               carry: Carry | None = None, depth: int = 4) -> list[np.ndarray]:
    """Insert poses where the blend between neighbours would touch the table: the blend's
    midpoint, pushed clear with its tip held where the blend puts it; recursively."""
    out = [poses[0]]
    for b in poses[1:]:
        out.extend(_repair_leg(model, solver, out[-1], b, table, carry, depth))
    return out


def _repair_leg(model: TrunkModel, solver: Solver, a: np.ndarray, b: np.ndarray,
                table: Table | Obstacles,
                carry: Carry | None, depth: int) -> list[np.ndarray]:
    if depth <= 0 or way_clearance(model, a, b, table, carry) >= WAY_MARGIN_M / 2:
        return [b]
    mid = kf.BlendedPath(np.stack([a, b]))(np.array([0.5]))[0]
    tip = model.fk(mid)[-1]
    mid, _ = push_clear(model, solver, mid, table, [ik.Goal(model.n, tip)], carry)
    return [*_repair_leg(model, solver, a, mid, table, carry, depth - 1),
            *_repair_leg(model, solver, mid, b, table, carry, depth - 1)]


def _carry_clear(model: TrunkModel, solver: Solver, lift_goals: list[ik.Goal],
                 q_lift: np.ndarray, target: np.ndarray, hold: int, offset: np.ndarray,
                 food: Food, table: Table, lift_m: float) -> tuple[list[np.ndarray], bool]:
    """Extra lift poses so that the way from the lift to ``target`` keeps the trunk and the
    held food clear of the table: [] when it already does, else the goals raised by 2, 3, 4
    times the lift (the first that clears)."""

    def clear(poses: list[np.ndarray]) -> bool:
        path = kf.BlendedPath(np.stack(poses))
        angles = path(np.linspace(0.0, 1.0, 60))
        held = carried_positions(model, angles, hold, offset)
        food_c = table.clearance(held, np.full(len(held), food.radius_m)).min()
        trunk_c = min(table.clearance(model.fk(a), model.radii).min() for a in angles)
        return bool(food_c >= 0.0 and trunk_c >= 0.0)

    if clear([q_lift, target]):
        return [], True
    q = q_lift
    extra: list[np.ndarray] = []
    for times in (2, 3, 4):
        res = solver.solve(g.lifted(lift_goals, (times - 1) * lift_m), q)
        q = res.angles
        extra.append(q)
        if clear([q, target]):
            return extra, res.converged
    return extra, False


def build_route(req: Request) -> Route:
    """The baseline route (the body of the thesis planner)."""
    model, food, position, scene = req.model, req.food, req.position, req.scene
    keys, seq, rest, side, grasp, dist = (req.keys, req.seq, req.rest, req.side, req.grasp,
                                          req.distances)
    # Before the grasp the food is an obstacle too. The pinching tip must touch it; the wrap
    # goals leave a gap, so nothing of a wrapping trunk is exempt on the way there.
    touching = tuple(int(k) for k in g.contact_points(model, grasp)) if grasp == "pinch" else ()
    before = Obstacles(scene.table, position, food.radius_m, touching)
    solver = Solver(model, req.method, table=before)
    key_poses: list[tuple[str, int, np.ndarray]] = []

    # -- scene 1: rest -> food ---------------------------------------------------------------
    if grasp == "pinch":
        above, grip = g.pinch_goals(model, position, food.radius_m, dist.approach_m)
        high, grasp_goals = g.from_above(model, above), g.from_above(model, grip)
        first = solver.solve_clear(high, rest)
        descent, last = solver.along(first.angles, high, grasp_goals, DESCENT_STEPS)
        approach_poses = repair_way(model, solver, [
            *_clear_way(model, keys, rest, first.angles, scene.table), first.angles], before)
        # the IK waypoints keep the solutions on one branch; the motion itself is one blend
        descent_poses = repair_way(model, solver, [first.angles, descent[-1]], before)
        reach_ok = first.converged and last.converged
        key_poses += [("above the food", 0, first.angles), ("grasp", 0, descent[-1])]
        q_grasp, grasp_error = descent[-1], last.error_m
    else:
        reach_poses, grasp_goals, q_grasp, grasp_error, reach_ok = plan_wrap(
            model, solver, food, position, side, scene.table, rest, dist)
        via = _clear_way(model, keys, rest, reach_poses[1], scene.table)
        key_poses += [("above the food", 0, reach_poses[1]), ("wrapped", 0, q_grasp)]
        approach_poses = repair_way(model, solver, [*via, reach_poses[1]], before)
        descent_poses = repair_way(model, solver, [reach_poses[1], reach_poses[-1]], before)
    hold = holding_frame(model, grasp)
    offset = attach_offset(model, q_grasp, hold, position)
    if not reach_ok:
        return Route([], key_poses, q_grasp, grasp_error, False, False, q_grasp, hold, offset,
                     True, ["IK from rest to the grasp goals"])

    # -- scene 2: food -> mouth ----------------------------------------------------------------
    carry = Carry(hold, offset, food.radius_m)
    solver.table = scene.table  # from here on the food moves with the trunk
    lift_goals = g.lifted(grasp_goals, dist.lift_m)
    lift_poses, lift_res = solver.along(q_grasp, grasp_goals, lift_goals, 2, carry)
    q_lift = lift_poses[-1]
    key_poses.append(("lift", 1, q_lift))
    mouth_ok = lift_res.converged
    if req.mouth_mode == "keyframes":
        names = list(seq.to_mouth)
        kposes = [keys.pose(model, n, side) for n in names]
        extra, extra_ok = _carry_clear(model, solver, lift_goals, q_lift, kposes[0], hold,
                                       offset, food, scene.table, dist.lift_m)
        mouth_ok = mouth_ok and extra_ok
        lift_poses = [*lift_poses, *extra]
        to_mouth = [q_grasp, *repair_way(model, solver, [*lift_poses, *kposes], scene.table,
                                         carry)]
        key_poses += [(n, 1, p) for n, p in zip(names, kposes, strict=True)]
        q_mouth = kposes[-1]
        # The way down must not sweep the table either: the sequence's own poses, else
        # through the raised ready pose.
        named_vias = [list(seq.to_rest[:-1])]
        if keys.ready is not None:
            named_vias += [[keys.ready], [keys.ready, *seq.to_rest[:-1]]]
        vias = [[keys.pose(model, n, side) for n in names] for names in named_vias]
        way = clearest_way(model, q_mouth, rest, vias, scene.table)
        pick = next(i for i, v in enumerate(vias) if v is way)
        back_names = [*named_vias[pick], seq.to_rest[-1]]
        back = [*way, rest]
        key_poses += [(n, 2, p) for n, p in zip(back_names, back, strict=True)]
        from_mouth = repair_way(model, solver, [q_mouth, *back], scene.table)
    else:
        q_near, q_mouth, ok = mouth_by_ik(model, solver, q_lift, hold, offset, req.mouth)
        mouth_ok = mouth_ok and ok
        to_mouth = [q_grasp, *repair_way(model, solver, [*lift_poses, q_near, q_mouth],
                                         scene.table, carry)]
        key_poses += [("below the mouth", 1, q_near), ("in the mouth", 1, q_mouth)]
        from_mouth = repair_way(model, solver, [q_mouth, q_near, rest], scene.table)
        key_poses += [("below the mouth", 2, q_near), ("rest", 2, rest)]
    parts = [Part(SCENES[0], approach_poses), Part(SCENES[0], descent_poses),
             Part(SCENES[1], to_mouth), Part(SCENES[2], from_mouth)]
    return Route(parts, key_poses, q_grasp, grasp_error, reach_ok, mouth_ok, q_mouth, hold,
                 offset, True, ["keyframes joined by quaternion blends, table pushed out"])
