"""Plan a whole feed: rest → food → mouth → rest, as one trajectory a servo chain can follow.

The thesis's three scenes (THESIS.md §6), each a geometric path through key poses, then timed
so that the speed is zero at every scene change and no servo exceeds its limits:

1. ``rest->food``: from the rest shape to the grasp. Pinch: the tip to a point above the food,
   then straight down onto it. Wrap: the wrap goals raised by the approach height, then down
   around the food (P14/P17/P20 to their goals together).
2. ``food->mouth``: lift (the grasp goals raised by ``lift_m``, solved again), then the kind's
   keyframes to the mouth — or, with ``mouth="ik"``, the food driven to the mouth by IK
   through a point in front of and below it (no keyframes).
3. ``mouth->rest``: the kind's keyframes back to rest (or, with IK, the way in reversed).

Before anything moves the request is checked (unknown kind, food below the table, out of
reach, a table under the resting trunk) and refused with the reason and the reachable range;
after planning, every sample is checked: joint limits, no flesh sphere inside the table or
through the food (the grasping spheres may touch it), servo speeds, and the static load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.behaviors.foods import (
    GRASPS,
    TABLE_EDGE_MARGIN_M,
    Food,
    FoodBook,
    Scene,
    Table,
    check_scene,
    load_foods,
    scene_for_point,
)
from trunkbot.behaviors.load import LoadReport, worst_load
from trunkbot.errors import PlanError, UsageError
from trunkbot.model import TrunkModel
from trunkbot.motion import keyframes as kf
from trunkbot.motion import timing
from trunkbot.motion.trajectory import Phase, Trajectory

SCENES = ("rest->food", "food->mouth", "mouth->rest")
MOUTH_MODES = ("keyframes", "ik")
LOAD_CHECKS = ("refuse", "warn", "off")
CONTACT_TOL_M = 0.003  # a grasping sphere may press this far into its food (soft flesh, IK tol)
TABLE_TOL_M = 0.001
DESCENT_STEPS = 2  # IK waypoints on the straight way down onto the food
REACH_MARGIN = 0.98  # grasp points farther than this fraction of the trunk's reach are refused
MOUTH_APPROACH_M = np.array([0.08, 0.0, -0.10])  # --mouth ik: come up from in front, below
# wrap: widen the gap (times wrap_gap_m) when the goals cannot all be met or a sphere would cut
# into the food; in small steps, so the wrap still closes (`_plan_wrap`)
WRAP_GAP_TRIES = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0)
WAY_MARGIN_M = 0.004  # via poses are chosen to keep this far from the table (sampled paths)
LOAD_SAMPLE_EVERY = 5  # the load check looks at every 5th sample (slow motions: ample)


@dataclass(frozen=True)
class KeyPose:
    """A pose the plan passes through, with its time (s), name and scene."""

    name: str
    t_s: float
    angles: np.ndarray  # (N, 2) rad
    scene: str = ""


@dataclass(frozen=True)
class SceneReport:
    name: str
    start_s: float
    duration_s: float
    converged: bool


@dataclass
class FeedPlan:
    """A planned feed. ``trajectory`` covers all three scenes; ``food_m`` (T, 3) is the food's
    centre at each sample (on the table before the grasp, carried after, None once eaten)."""

    trajectory: Trajectory
    food: Food
    grasp: str
    side: str
    mouth_mode: str
    scenes: list[SceneReport]
    key_poses: list[KeyPose]
    grasp_error_m: float
    mouth_error_m: float
    min_clearance_m: float
    load: LoadReport
    load_ok: bool
    food_start_m: np.ndarray
    mouth_m: np.ndarray
    table: Table
    food_m: np.ndarray
    eaten_s: float
    scaling: str
    warnings: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    @property
    def max_joint_speed_dps(self) -> float:
        return math.degrees(self.trajectory.max_joint_speed())

    @property
    def converged(self) -> bool:
        return all(s.converged for s in self.scenes)

    def to_json(self) -> dict[str, Any]:
        return {
            "ok": True,
            "food": self.food.kind,
            "grasp": self.grasp,
            "side": self.side,
            "mouth": self.mouth_mode,
            "scaling": self.scaling,
            "food_m": [round(float(v), 6) for v in self.food_start_m],
            "phases": [{"name": s.name, "start_s": round(s.start_s, 6),
                        "duration_s": round(s.duration_s, 6), "converged": s.converged}
                       for s in self.scenes],
            "key_poses": [{"name": k.name, "t_s": round(k.t_s, 6), "scene": k.scene}
                          for k in self.key_poses],
            "grasp_error_m": self.grasp_error_m,
            "mouth_error_m": self.mouth_error_m,
            "duration_s": self.duration_s,
            "max_joint_speed_dps": self.max_joint_speed_dps,
            "min_clearance_m": self.min_clearance_m,
            "worst_load_margin": self.load.worst_fraction,
            "worst_load": {"joint": self.load.joint, "servo": self.load.role,
                           "t_s": self.load.t_s, "torque_nm": abs(self.load.torque_nm),
                           "stall_torque_nm": self.load.stall_nm, "ok": self.load_ok},
            "samples": int(self.trajectory.times.size),
            "warnings": self.warnings,
        }


# ---------------------------------------------------------------------------------------------
# Checks before planning


def reach_of(model: TrunkModel) -> float:
    return float(model.lengths.sum())


def reachable_range(model: TrunkModel, grasp: str = "pinch") -> str:
    p0 = model.base_position
    reach = REACH_MARGIN * reach_of(model)
    text = (f"reachable: grasp points within {reach:.2f} m of the trunk's root P0 "
            f"({p0[0]:.2f}, {p0[1]:.2f}, {p0[2]:.2f}), lowest z {p0[2] - reach:.2f} m")
    if grasp == "wrap":
        k1 = g.wrap_points(model.n)[0]
        arm = float(model.lengths[:k1].sum())
        text += (f"; a wrap needs P{k1} ({arm:.2f} m along the trunk) beyond the food, so "
                 f"wrapped food within about {arm - 0.06:.2f} m of P0")
    return text


def check_request(model: TrunkModel, food: Food, position: np.ndarray, scene: Scene,
                  rest: np.ndarray, grasp: str, approach_m: float) -> None:
    """Refuse, before anything moves, what cannot be fed (UsageError: bad input, exit 2;
    PlanError: cannot be planned, exit 3)."""
    if not np.all(np.isfinite(position)):
        raise UsageError(f"food position {position.tolist()} is not three finite numbers")
    table = scene.table
    bottom = float(position[2] - food.radius_m)
    on_table = table.edge_x_m is None or position[0] >= table.edge_x_m
    if on_table and bottom < table.top_z_m - 1e-6:
        raise UsageError(f"the {food.kind} at z={position[2]:.3f} m is below the table: its "
                         f"lowest point {bottom:.3f} m is under the top at "
                         f"{table.top_z_m:.3f} m (put its centre at z >= "
                         f"{table.top_z_m + food.radius_m:.3f})")
    p0 = model.base_position
    # The farthest point the grasp needs: pinch from above needs the approach point too.
    need = position + np.array([0.0, 0.0, food.radius_m + model.radii[-1]])
    if grasp == "pinch":
        need = need + np.array([0.0, 0.0, approach_m])
    dist = float(np.linalg.norm(position - p0))
    far = float(np.linalg.norm(need - p0))
    limit = REACH_MARGIN * reach_of(model)
    if dist > limit or far > limit:
        raise PlanError(f"the {food.kind} at {np.round(position, 3).tolist()} is out of reach: "
                        f"{max(dist, far):.3f} m from the root for a {grasp} grasp; "
                        f"{reachable_range(model, grasp)}")
    if grasp == "wrap":
        goals = g.wrap_goals(model, position, food.radius_m, g.side_of(position), table)
        why = ik.out_of_reach(model, [ik.Goal(q.point, q.position) for q in goals])
        if why:
            raise PlanError(f"the {food.kind} at {np.round(position, 3).tolist()} is out of "
                            f"reach for a wrap ({why}); {reachable_range(model, 'wrap')}")
    pts = model.fk(rest)
    clear = table.clearance(pts, model.radii)
    if clear.min() < -TABLE_TOL_M:
        k = int(np.argmin(clear))
        hint = "move the food (and its table) farther forward"
        if table.edge_x_m is not None:
            low = pts[:, 2] - model.radii < table.top_z_m
            need_edge = float((pts[low, 0] + model.radii[low]).max()) if low.any() else 0.0
            hint = (f"the table's near edge must be beyond x={need_edge:.3f} m (or its top "
                    f"below z={float((pts[:, 2] - model.radii).min()):.3f} m)")
            if scene.source == "--at":  # the table is the food's own: only the food moves
                x = need_edge + food.radius_m + TABLE_EDGE_MARGIN_M
                hint = (f"with --at the food stands on a table whose edge is just in front "
                        f"of it: give a position with x beyond {x:.2f} m")
        raise PlanError(f"the table (top z={table.top_z_m:.3f} m) would be under the resting "
                        f"trunk: P{k} is {-clear[k] * 1000:.0f} mm inside it; {hint}")


# ---------------------------------------------------------------------------------------------
# IK helpers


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


# ---------------------------------------------------------------------------------------------
# The planner


@dataclass(frozen=True)
class FeedOptions:
    grasp: str | None = None  # None: the food's own grasp
    mouth: str = "keyframes"
    scaling: str = timing.DEFAULT_SCALING
    blend: str = "nlerp"
    method: str = ik.DEFAULT_METHOD
    load_check: str = "refuse"
    rate_hz: float | None = None  # None: the bus rate of the config


def plan_feed(model: TrunkModel, kind: str, position: np.ndarray | None = None,
              scene: Scene | None = None, options: FeedOptions | None = None,
              foods: FoodBook | None = None, keys: kf.KeyframeSet | None = None) -> FeedPlan:
    """Plan eating ``kind`` at ``position`` (its centre, m) or the first such item of ``scene``.

    Raises UsageError (bad input) or PlanError (cannot be planned) with the reason.
    """
    opt = options or FeedOptions()
    foods = foods or load_foods()
    keys = keys or kf.load_keyframes()
    food = foods.food(kind)
    if opt.mouth not in MOUTH_MODES:
        raise UsageError(f"--mouth must be one of {', '.join(MOUTH_MODES)}, got {opt.mouth!r}")
    if opt.load_check not in LOAD_CHECKS:
        raise UsageError(f"load check must be one of {', '.join(LOAD_CHECKS)}")
    grasp = opt.grasp or food.grasp
    if grasp not in GRASPS:
        raise UsageError(f"--grasp must be pinch or wrap, got {grasp!r}")
    if scene is None:
        if position is None:
            raise UsageError("give the food's position (--at X Y Z) or a scene (--scene FILE)")
        position = np.asarray(position, dtype=float)
        if not np.all(np.isfinite(position)):
            raise UsageError(f"food position {position.tolist()} is not three finite numbers")
        scene = scene_for_point(food, position)
    else:
        check_scene(scene, foods, model.config)  # kinds known, items on the table, mouth reachable
    if position is None:
        position = scene.item(kind).position_m
    position = np.asarray(position, dtype=float)
    mouth = model.mouth if scene.mouth_m is None else np.asarray(scene.mouth_m)
    side = g.side_of(position)
    sequence = food.sequence if grasp == food.grasp else ("wrap" if grasp == "wrap"
                                                          else "pinch_small")
    seq = keys.sequence(sequence)
    rest = keys.rest_pose(model)
    dist = foods.distances
    check_request(model, food, position, scene, rest, grasp, dist.approach_m)

    # Before the grasp the food is an obstacle too. The pinching tip must touch it; the wrap
    # goals leave a gap, so nothing of a wrapping trunk is exempt on the way there.
    touching = tuple(int(k) for k in g.contact_points(model, grasp)) if grasp == "pinch" else ()
    before = Obstacles(scene.table, position, food.radius_m, touching)
    solver = Solver(model, opt.method, table=before)
    key_poses: list[tuple[str, int, np.ndarray]] = []  # (name, scene index, angles)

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
        reach_poses, grasp_goals, q_grasp, grasp_error, reach_ok = _plan_wrap(
            model, solver, food, position, side, scene.table, rest, dist)
        via = _clear_way(model, keys, rest, reach_poses[1], scene.table)
        key_poses += [("above the food", 0, reach_poses[1]), ("wrapped", 0, q_grasp)]
        approach_poses = repair_way(model, solver, [*via, reach_poses[1]], before)
        descent_poses = repair_way(model, solver, [reach_poses[1], reach_poses[-1]], before)

    if not reach_ok:
        # with another solver than dls, dls is what to try; with dls, where the trunk reaches
        hint = (f"try --method {ik.DEFAULT_METHOD} (this used --method {opt.method})"
                if opt.method != ik.DEFAULT_METHOD else reachable_range(model, grasp))
        raise PlanError(f"cannot grasp the {food.kind} at {np.round(position, 3).tolist()}: "
                        f"IK did not converge (the grasp would be {grasp_error * 1000:.1f} mm "
                        f"off); {hint}")

    # -- scene 2: food -> mouth ----------------------------------------------------------------
    hold = holding_frame(model, grasp)
    offset = attach_offset(model, q_grasp, hold, position)
    carry = Carry(hold, offset, food.radius_m)
    solver.table = scene.table  # from here on the food moves with the trunk
    lift_goals = g.lifted(grasp_goals, dist.lift_m)
    lift_poses, lift_res = solver.along(q_grasp, grasp_goals, lift_goals, 2, carry)
    q_lift = lift_poses[-1]
    key_poses.append(("lift", 1, q_lift))
    mouth_ok = lift_res.converged
    if opt.mouth == "keyframes":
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
        q_near, q_mouth, ok = _mouth_by_ik(model, solver, q_lift, hold, offset, mouth)
        mouth_ok = mouth_ok and ok
        to_mouth = [q_grasp, *repair_way(model, solver, [*lift_poses, q_near, q_mouth],
                                         scene.table, carry)]
        key_poses += [("below the mouth", 1, q_near), ("in the mouth", 1, q_mouth)]
        from_mouth = repair_way(model, solver, [q_mouth, q_near, rest], scene.table)
        key_poses += [("below the mouth", 2, q_near), ("rest", 2, rest)]
    food_in_mouth = carried_positions(model, q_mouth[None], hold, offset)[0]
    mouth_error = float(np.linalg.norm(food_in_mouth - mouth))
    if opt.mouth == "ik" and not mouth_ok:
        raise PlanError(f"cannot bring the {food.kind} to the mouth by IK (error "
                        f"{mouth_error * 1000:.1f} mm); try --mouth keyframes")

    # -- timing --------------------------------------------------------------------------------
    limits = timing.joint_limits(model.config)
    rate = opt.rate_hz or model.config.bus.rate_hz
    parts = []
    # The reach stops above the food, then comes straight down from rest to rest: the last
    # part of the reach is one motion, every joint one way (no back-and-forth at the food).
    scene_paths = [approach_poses, descent_poses, to_mouth, from_mouth]
    for name, poses in zip((SCENES[0], *SCENES), scene_paths, strict=True):
        path = kf.BlendedPath(np.stack([model.clip(p) for p in poses]), method=opt.blend)
        parts.append(timing.time_scene(path, limits, name, rate_hz=rate, scaling=opt.scaling))
    traj = Trajectory.concatenate(parts)
    traj = Trajectory(traj.times, np.clip(traj.angles, model.lower(), model.upper()),
                      merge_phases(traj.phases))
    scene_reports = [SceneReport(p.name, p.start_s, p.duration_s, ok) for p, ok in
                     zip(traj.phases, (reach_ok, mouth_ok, mouth_ok if opt.mouth == "ik"
                                       else True), strict=True)]
    grasp_t = traj.phases[0].end_s
    eaten_t = traj.phases[1].end_s
    _check_hold(model, traj, food, grasp, position, grasp_t)
    times_of = {0: traj.phases[0], 1: traj.phases[1], 2: traj.phases[2]}
    named = [KeyPose("rest", 0.0, rest, SCENES[0])]
    for name, sc, ang in key_poses:
        named.append(KeyPose(name, _time_at_pose(traj, times_of[sc], ang), ang, SCENES[sc]))

    # -- checks on every sample ------------------------------------------------------------------
    food_m = _food_track(model, traj, position, hold, offset, grasp_t, eaten_t)
    try:
        min_clear = _check_clearance(model, traj, food, grasp, position, scene.table, food_m,
                                     grasp_t, eaten_t)
    except PlanError as exc:
        if opt.mouth == "keyframes" and "rest->food" not in str(exc):
            raise PlanError(f"{exc}: the keyframes pass too low for this table; "
                            f"try --mouth ik") from None
        if "rest->food" in str(exc):
            raise PlanError(f"{exc}: no clear way from rest to the food found; try it lower "
                            f"or farther out ('--scene table' places foods where the thesis "
                            f"trunk reaches them)") from None
        raise
    warnings: list[str] = []
    speed = timing.velocity_margin(traj, limits)
    if speed > 1.0 + 1e-6:
        raise PlanError(f"the timed motion exceeds a velocity limit ({speed:.0%} of it)")

    step = max(1, LOAD_SAMPLE_EVERY)
    idx = np.arange(0, traj.times.size, step)
    held = (traj.times[idx] >= grasp_t) & (traj.times[idx] <= eaten_t)
    payload = np.where(held, food.mass_kg, 0.0)
    load = worst_load(model, traj.times[idx], traj.angles[idx], payload,
                      np.nan_to_num(food_m[idx]))
    load_ok = load.worst_fraction <= model.config.mass.max_load_fraction
    if not load_ok:
        msg = (f"static load: {load.describe()} (above mass.max_load_fraction "
               f"{model.config.mass.max_load_fraction:.0%})")
        if opt.load_check == "refuse":
            raise PlanError(f"the servos would not hold this motion: {msg}; lighten the trunk "
                            f"(mass in the config), use stronger servos, or plan anyway with "
                            f"--load-check warn")
        if opt.load_check == "warn":
            warnings.append(msg)

    return FeedPlan(
        trajectory=traj, food=food, grasp=grasp, side=side, mouth_mode=opt.mouth,
        scenes=scene_reports, key_poses=named, grasp_error_m=float(grasp_error),
        mouth_error_m=mouth_error, min_clearance_m=min_clear, load=load, load_ok=load_ok,
        food_start_m=position, mouth_m=mouth, table=scene.table, food_m=food_m,
        eaten_s=eaten_t, scaling=opt.scaling, warnings=warnings,
    )


def merge_phases(phases: tuple[Phase, ...]) -> tuple[Phase, ...]:
    """Neighbouring phases of the same name become one."""
    out: list[Phase] = []
    for p in phases:
        if out and out[-1].name == p.name:
            out[-1] = Phase(p.name, out[-1].start_s, p.end_s)
        else:
            out.append(p)
    return tuple(out)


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


def _plan_wrap(model: TrunkModel, solver: Solver, food: Food, position: np.ndarray, side: str,
               table: Table, rest: np.ndarray, dist: Any
               ) -> tuple[list[np.ndarray], list[ik.Goal], np.ndarray, float, bool]:
    """Rest -> above the food -> down around it.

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
                             dist.wrap_gap_m * factor)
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


def _mouth_by_ik(model: TrunkModel, solver: Solver, start: np.ndarray, hold: int,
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


def _time_at_pose(traj: Trajectory, phase: Phase, angles: np.ndarray) -> float:
    """When, within ``phase``, the trajectory comes closest to ``angles``."""
    sl = (traj.times >= phase.start_s - 1e-9) & (traj.times <= phase.end_s + 1e-9)
    idx = np.flatnonzero(sl)
    d = np.abs(traj.angles[idx] - angles[None]).reshape(idx.size, -1).max(axis=1)
    return float(traj.times[idx[int(np.argmin(d))]])


def _food_track(model: TrunkModel, traj: Trajectory, start: np.ndarray, hold: int,
                offset: np.ndarray, grasp_t: float, eaten_t: float) -> np.ndarray:
    """The food's centre (T, 3): resting until the grasp, carried until eaten, then NaN."""
    out = np.full((traj.times.size, 3), np.nan)
    before = traj.times < grasp_t
    out[before] = start
    held = (traj.times >= grasp_t) & (traj.times <= eaten_t)
    out[held] = carried_positions(model, traj.angles[held], hold, offset)
    return out


def _check_hold(model: TrunkModel, traj: Trajectory, food: Food, grasp: str,
                position: np.ndarray, grasp_t: float) -> None:
    """The grasp pose, as the timed motion reaches it, must hold the food by the simulator's
    rule (`grasp.hold_check`), with PLAN_HOLD_MARGIN_M to spare: a grasp that does not hold
    is not a grasp."""
    k = int(np.argmin(np.abs(traj.times - grasp_t)))
    hold = g.hold_check(model, traj.angles[k], grasp, position, food.radius_m,
                        g.PLAN_HOLD_MARGIN_M)
    if hold.holds:
        return
    where = np.round(position, 3).tolist()
    if grasp == "wrap":
        hint = ("the trunk is too thick to close around food this small there; try --grasp "
                "pinch" if food.radius_m < float(model.radii[hold.points].min())
                else "move the food closer to the trunk's root, or try --grasp pinch")
        raise PlanError(f"the wrap would not hold the {food.kind} at {where}: at the wrapped "
                        f"pose {hold.describe()}; {hint}")
    raise PlanError(f"the pinch would not hold the {food.kind} at {where}: at the grasp "
                    f"{hold.describe()}; move the food or try --grasp wrap")


def _check_clearance(model: TrunkModel, traj: Trajectory, food: Food, grasp: str,
                     start: np.ndarray, table: Table, food_m: np.ndarray, grasp_t: float,
                     eaten_t: float) -> float:
    """No flesh sphere inside the table or through the food at any sample; returns the
    smallest clearance of the spheres that are not grasping (m)."""
    radii = model.radii
    contact = np.zeros(model.n + 1, dtype=bool)
    contact[g.contact_points(model, grasp)] = True
    worst = math.inf
    for t, a, fm in zip(traj.times, traj.angles, food_m, strict=True):
        pts = model.fk(a)
        tc = table.clearance(pts, radii)
        k = int(np.argmin(tc))
        if tc[k] < -TABLE_TOL_M:
            raise PlanError(f"P{k}'s flesh would be {-tc[k] * 1000:.0f} mm inside the table at "
                            f"t={t:.2f} s ({traj.phase_at(float(t))})")
        worst = min(worst, float(tc.min()))
        if t <= eaten_t and np.all(np.isfinite(fm)):
            fc = np.linalg.norm(pts - fm, axis=1) - radii - food.radius_m
            free = fc[~contact]
            if t < grasp_t and free.size:
                k = int(np.flatnonzero(~contact)[int(np.argmin(free))])
                if fc[k] < -CONTACT_TOL_M:
                    raise PlanError(f"P{k}'s flesh would pass {-fc[k] * 1000:.0f} mm through "
                                    f"the {food.kind} at t={t:.2f} s "
                                    f"({traj.phase_at(float(t))})")
                worst = min(worst, float(free.min()))
            touch = fc[contact]
            if touch.min() < -CONTACT_TOL_M and t < grasp_t:
                k = int(np.flatnonzero(contact)[int(np.argmin(touch))])
                raise PlanError(f"P{k} would press {-fc[k] * 1000:.0f} mm into the "
                                f"{food.kind} at t={t:.2f} s ({traj.phase_at(float(t))})")
            if t > grasp_t:
                ft = float(table.clearance(fm[None], np.array([food.radius_m]))[0])
                if ft < -TABLE_TOL_M - 1e-3:
                    raise PlanError(f"the held {food.kind} would go {-ft * 1000:.0f} mm into "
                                    f"the table at t={t:.2f} s ({traj.phase_at(float(t))})")
    return worst


# ---------------------------------------------------------------------------------------------
# Measures used by the tests and the benchmark


def velocity_reversals(traj: Trajectory, start_s: float, end_s: float,
                       min_fraction: float = 0.02, min_speed: float = 1e-3) -> np.ndarray:
    """Per servo (N, 2): how often its velocity changes sign between ``start_s`` and ``end_s``.

    Samples slower than ``min_fraction`` of that servo's peak speed in the window (or than
    ``min_speed`` rad/s) are ignored: a joint at rest is not moving back and forth.
    """
    v = traj.velocities()
    mid = (traj.times[1:] + traj.times[:-1]) / 2
    w = v[(mid >= start_s) & (mid <= end_s)]
    if w.shape[0] < 2:
        return np.zeros(v.shape[1:], dtype=int)
    peak = np.abs(w).max(axis=0)
    out = np.zeros(w.shape[1:], dtype=int)
    for j in range(w.shape[1]):
        for r in range(2):
            x = w[:, j, r]
            thr = max(min_speed, min_fraction * peak[j, r])
            s = np.sign(x[np.abs(x) > thr])
            out[j, r] = int(np.count_nonzero(s[1:] != s[:-1])) if s.size > 1 else 0
    return out
