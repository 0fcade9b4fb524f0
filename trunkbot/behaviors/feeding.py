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

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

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
from trunkbot.behaviors.wrap_reach import check_wrap
from trunkbot.behaviors.wrap_squeeze import squeeze_plan
from trunkbot.errors import PlanError, UsageError
from trunkbot.model import TrunkModel
from trunkbot.motion import keyframes as kf
from trunkbot.motion import timing
from trunkbot.motion.trajectory import Trajectory
from trunkbot.planning import checks, keyframe_route, phases
from trunkbot.planning import timing as ptiming
from trunkbot.planning.checks import velocity_reversals
from trunkbot.planning.ik_poses import carried_positions, holding_frame
from trunkbot.planning.route import SCENES, Request, Route

__all__ = ["SCENES", "FeedOptions", "FeedPlan", "holding_frame", "plan_feed",
           "velocity_reversals"]

MOUTH_MODES = ("keyframes", "ik")
LOAD_CHECKS = ("refuse", "warn", "off")
PLANNERS = ("optimise", "keyframes")
TABLE_TOL_M = 0.001  # the resting trunk may come this close to the table (the pre-check)
LOAD_SAMPLE_EVERY = 5  # the load check looks at every 5th sample (slow motions: ample)


@dataclass(frozen=True)
class KeyPose:
    """A pose the plan passes through, with its time (s), name and scene."""

    name: str
    t_s: float
    angles: np.ndarray  # (N, 2) rad
    scene: str = ""


@dataclass(frozen=True)
class PhaseReport:
    """One of the plan's three scenes (rest->food, food->mouth, mouth->rest): when, and whether
    its IK converged. The simulator's own report of a run is sim.world.SceneReport."""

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
    scenes: list[PhaseReport]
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
    planner: str = "optimise"
    squeeze_m: float = 0.0  # how far inside the food the wrap points aim once wrapped
    wrap_arc_deg: float = 0.0  # how far around the food the closed wrap's flesh reaches
    # the resting trunk within planning.clearance_m of something (m; None: clear at rest): the
    # feed moves clear first and settles back last, never closer than this
    rest_clearance_m: float | None = None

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
            "planner": self.planner,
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
            "squeeze_m": self.squeeze_m,
            "wrap_arc_deg": round(self.wrap_arc_deg, 1),
            "warnings": self.warnings,
            "rest_clearance_m": (None if self.rest_clearance_m is None
                                 else round(self.rest_clearance_m, 6)),
        }


# ---------------------------------------------------------------------------------------------
# Checks before planning


def reach_of(model: TrunkModel) -> float:
    return float(model.lengths.sum())


def reachable_range(model: TrunkModel, grasp: str = "pinch") -> str:
    p0 = model.base_position
    reach = reach_of(model) + float(model.radii[-1] if grasp == "pinch" else model.radii.max())
    text = (f"reachable at most: food whose nearest point is within {reach:.2f} m (the "
            f"trunk's length and its flesh) of its root P0 ({p0[0]:.2f}, {p0[1]:.2f}, "
            f"{p0[2]:.2f}); nearer food is refused only when the grasp-pose search finds no "
            f"pose")
    if grasp == "wrap":
        k1 = g.wrap_points(model.n)[0]
        arm = float(model.lengths[:k1].sum())
        text += (f"; a wrap needs P{k1} ({arm:.2f} m along the trunk) beyond the food, so "
                 f"wrapped food within about {arm - 0.06:.2f} m of P0")
    return text


def _check_wrap_reach(model: TrunkModel, food: Food, position: np.ndarray) -> None:
    """Refuse a wrap no pose can make: the first wrapping point P_k1 must come within the hold
    rule's reach of the food's surface (`grasp.WRAP_HOLD_TOL_M`), and no pose puts it farther
    from P0 than the trunk is long up to it. Everything nearer goes to the grasp-pose search."""
    k1 = g.wrap_points(model.n)[0]
    arm = float(model.lengths[:k1].sum())
    limit = arm + float(model.radii[k1]) + food.radius_m + g.WRAP_HOLD_TOL_M
    dist = float(np.linalg.norm(position - model.base_position))
    if dist <= limit:
        return
    raise PlanError(f"the {food.kind} at {np.round(position, 3).tolist()} is out of reach "
                    f"for a wrap: its centre is {dist:.3f} m from the root, and the first "
                    f"wrapping point P{k1} ({arm:.3f} m along the trunk) cannot come within "
                    f"{g.WRAP_HOLD_TOL_M * 1000:.0f} mm of it; {reachable_range(model, 'wrap')}",
                    reason="out_of_reach",
                    tried=[f"the distance from the root ({dist:.3f} m) against P{k1}'s arm "
                           f"plus its flesh, the food's radius and the hold tolerance "
                           f"({limit:.3f} m)"])


def check_request(model: TrunkModel, food: Food, position: np.ndarray, scene: Scene,
                  rest: np.ndarray, grasp: str, approach_m: float,
                  wrap_gap_m: float = 0.004) -> None:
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
    if grasp == "wrap":  # the trunk's own rule, wherever the food is (behaviors/wrap_reach)
        check_wrap(model, food)
    p0 = model.base_position
    # A conservative bound only (hopeless cases stay fast): no point of the trunk is farther
    # from P0 than its length L, and the grasping flesh (a pinch: the tip's) reaches its
    # radius beyond, so food whose centre is farther than L + flesh + food radius cannot be
    # grasped at all. Everything nearer goes to the planner's grasp-pose search, which decides.
    dist = float(np.linalg.norm(position - p0))
    flesh = float(model.radii[-1] if grasp == "pinch" else model.radii.max())
    limit = reach_of(model) + flesh + food.radius_m
    if dist > limit:
        raise PlanError(f"the {food.kind} at {np.round(position, 3).tolist()} is out of reach: "
                        f"its centre is {dist:.3f} m from the root, beyond the trunk's length "
                        f"{reach_of(model):.3f} m plus its flesh {flesh:.3f} m and "
                        f"the food's radius {food.radius_m:.3f} m; "
                        f"{reachable_range(model, grasp)}",
                        reason="out_of_reach",
                        tried=[f"the distance from the root ({dist:.3f} m) against the trunk's "
                               f"length plus flesh and food radius ({limit:.3f} m)"])
    if grasp == "wrap":
        _check_wrap_reach(model, food, position)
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
                        f"trunk: P{k} is {-clear[k] * 1000:.0f} mm inside it; {hint}",
                        reason="rest_blocked", tried=["the rest pose against the table"])


# ---------------------------------------------------------------------------------------------
# The planner


@dataclass(frozen=True)
class FeedOptions:
    grasp: str | None = None  # None: the food's own grasp
    mouth: str = "keyframes"
    scaling: str | None = None  # None: toppra (optimise), min-jerk (keyframes); or SCALINGS
    blend: str = "nlerp"
    method: str = ik.DEFAULT_METHOD
    load_check: str = "refuse"
    rate_hz: float | None = None  # None: the bus rate of the config
    planner: str = "optimise"  # or "keyframes": the thesis baseline
    others: tuple[tuple[str, np.ndarray], ...] | None = None  # items still on the table (None:
    # the scene's other items)


def _others(scene: Scene, kind: str, position: np.ndarray, foods: FoodBook
            ) -> list[tuple[str, np.ndarray, float]]:
    """The scene's items other than the one eaten (the first of its kind at ``position``)."""
    out, skipped = [], False
    for it in scene.items:
        if not skipped and it.kind == kind and np.allclose(it.position_m, position, atol=1e-9):
            skipped = True
            continue
        out.append((it.kind, np.asarray(it.position_m, float), foods.food(it.kind).radius_m))
    return out


def _time_parts(route: Route, limits: timing.JointLimits, rate: float, opt: FeedOptions,
                model: TrunkModel) -> list[Trajectory]:
    """Each part of the route timed from rest to rest: the baseline's blends by its time
    scaling, the optimised paths by TOPP-RA (`trunkbot.planning.timing`)."""
    out = []
    scaling = scaling_of(route, opt)
    for part in route.parts:
        poses = np.stack([model.clip(p) for p in part.poses])
        if route.blended:
            path = kf.BlendedPath(poses, method=opt.blend)
            if scaling == "toppra":  # the blend, densely sampled, timed by TOPP-RA
                out.append(ptiming.time_poses(path(np.linspace(0.0, 1.0, 121)), limits,
                                              part.scene, rate))
            else:
                out.append(timing.time_scene(path, limits, part.scene, rate_hz=rate,
                                             scaling=scaling))
        elif scaling == "toppra":
            out.append(ptiming.time_poses(poses, limits, part.scene, rate, part.curve))
        else:
            out.append(timing.time_scene(ptiming.curve_of(poses, part.curve), limits,
                                         part.scene, rate_hz=rate, scaling=scaling))
    return out


def scaling_of(route: Route, opt: FeedOptions) -> str:
    if opt.scaling is not None:
        return opt.scaling
    return timing.DEFAULT_SCALING if route.blended else "toppra"


def _baseline_clearance(model: TrunkModel, traj: Trajectory, food: Food, grasp: str,
                        position: np.ndarray, scene: Scene, food_m: np.ndarray,
                        grasp_t: float, eaten_t: float, opt: FeedOptions) -> float:
    """The keyframes planner's check: no flesh in the table or through the food."""
    try:
        return checks.check_clearance(model, traj, food, grasp, position, scene.table, food_m,
                                      grasp_t, eaten_t)
    except PlanError as exc:
        if opt.mouth == "keyframes" and "rest->food" not in str(exc):
            raise PlanError(f"{exc}: the keyframes pass too low for this table; "
                            f"try --mouth ik", reason="no_path") from None
        if "rest->food" in str(exc):
            raise PlanError(f"{exc}: no clear way from rest to the food found; try it lower "
                            f"or farther out ('--scene table' places foods where the thesis "
                            f"trunk reaches them)", reason="no_path") from None
        raise


def _holds(model: TrunkModel):
    """Whether the servos hold poses (K, N, 2), with ``payload_kg`` of food at ``payload_at``
    (K, 3) m or nothing held: the static load check."""
    limit = model.config.mass.max_load_fraction

    def holds(poses: np.ndarray, payload_kg: float = 0.0,
              payload_at: np.ndarray | None = None) -> bool:
        idx = np.arange(0, len(poses), max(1, LOAD_SAMPLE_EVERY))
        pk = None if payload_at is None else np.full(idx.size, payload_kg)
        pa = None if payload_at is None else np.asarray(payload_at)[idx]
        return worst_load(model, idx.astype(float), poses[idx], pk, pa).worst_fraction <= limit

    return holds


def plan_feed(model: TrunkModel, kind: str, position: np.ndarray | None = None,
              scene: Scene | None = None, options: FeedOptions | None = None,
              foods: FoodBook | None = None, keys: kf.KeyframeSet | None = None) -> FeedPlan:
    """Plan eating ``kind`` at ``position`` (its centre, m) or the first such item of ``scene``.

    Raises UsageError (bad input) or PlanError (cannot be planned, with ``.reason``).
    """
    opt = options or FeedOptions()
    foods = foods or load_foods()
    keys = keys or kf.load_keyframes()
    food = foods.food(kind)
    if opt.mouth not in MOUTH_MODES:
        raise UsageError(f"--mouth must be one of {', '.join(MOUTH_MODES)}, got {opt.mouth!r}")
    if opt.load_check not in LOAD_CHECKS:
        raise UsageError(f"load check must be one of {', '.join(LOAD_CHECKS)}")
    if opt.scaling is not None and opt.scaling not in (*timing.SCALINGS, "toppra"):
        raise UsageError(f"--scaling must be one of {', '.join(timing.SCALINGS)}, toppra")
    if opt.planner not in PLANNERS:
        raise UsageError(f"--planner must be one of {', '.join(PLANNERS)}, got {opt.planner!r}")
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
    # The behaviour's choices: the side (THESIS.md §2), the grasp, the keyframe sequence.
    side = g.side_of(position)
    sequence = food.sequence if grasp == food.grasp else ("wrap" if grasp == "wrap"
                                                          else "pinch_small")
    seq = keys.sequence(sequence)
    rest = keys.rest_pose(model)
    dist = foods.distances
    check_request(model, food, position, scene, rest, grasp, dist.approach_m, dist.wrap_gap_m)
    others = (_others(scene, kind, position, foods) if opt.others is None else
              [(k, np.asarray(p, float), foods.food(k).radius_m) for k, p in opt.others])
    req = Request(model, food, position, scene, grasp, side, seq, keys, rest, mouth,
                  opt.mouth, opt.method, dist, others if opt.planner == "optimise" else [],
                  holds=None if opt.load_check == "off" else _holds(model))
    route = (phases.build_route(req) if opt.planner == "optimise"
             else keyframe_route.build_route(req))
    where = np.round(position, 3).tolist()
    if not route.reach_ok:
        if route.reason == "rest_blocked":
            raise PlanError(f"the resting trunk is not clear: {'; '.join(route.tried)}; move "
                            f"the table and the items away from it, or check head.spheres and "
                            f"planning.clearance_m in {model.config.source}",
                            reason="rest_blocked", tried=route.tried)
        if route.reason == "no_path":
            raise PlanError(f"no clear path for the {food.kind} at {where} "
                            f"({model.config.planning.clearance_m * 1000:.0f} mm clearance): "
                            f"{'; '.join(route.tried[-2:])}; try it lower or farther out, "
                            f"or a smaller planning.clearance_m", reason="no_path",
                            tried=route.tried)
        # with another solver than dls, dls is what to try; with dls, where the trunk reaches
        hint = (f"try --method {ik.DEFAULT_METHOD} (this used --method {opt.method})"
                if opt.method != ik.DEFAULT_METHOD else reachable_range(model, grasp))
        # what the grasp-pose search tried: its IK starts, and why the last one failed
        starts = [t.split(":")[0].removeprefix("grasp from ") for t in route.tried
                  if t.startswith("grasp from ")]
        searched = (f"; tried the thesis's {grasp} goals by IK from "
                    f"{', '.join(starts)}" if starts else "")
        if any(t.startswith("grasp by least squares") for t in route.tried):
            searched += " and the least-squares grasp-pose search"
        last = f" (last: {route.tried[-1]})" if route.tried else ""
        raise PlanError(f"cannot grasp the {food.kind} at {where}: no grasp pose clear of "
                        f"everything by {model.config.planning.clearance_m * 1000:.0f} mm "
                        f"found{searched}{last}; {hint}", reason="out_of_reach",
                        tried=route.tried)
    q_mouth = route.q_mouth
    food_in_mouth = carried_positions(model, q_mouth[None], route.hold, route.offset)[0]
    mouth_error = float(np.linalg.norm(food_in_mouth - mouth))
    if opt.mouth == "ik" and not route.mouth_ok:
        raise PlanError(f"cannot bring the {food.kind} to the mouth by IK (error "
                        f"{mouth_error * 1000:.1f} mm); try --mouth keyframes",
                        reason="mouth_unreachable", tried=route.tried)
    tolerance = model.config.planning.mouth_tolerance_m
    if mouth_error > tolerance:
        raise PlanError(f"the {food.kind} would end {mouth_error * 1000:.0f} mm from the mouth "
                        f"at {np.round(mouth, 3).tolist()} (planning.mouth_tolerance_m is "
                        f"{tolerance * 1000:.0f} mm in {model.config.source}): no clear pose "
                        f"near the in-mouth keyframe puts it there; try --mouth ik, or move "
                        f"the mouth", reason="mouth_unreachable", tried=route.tried)

    # -- timing --------------------------------------------------------------------------------
    limits = timing.joint_limits(model.config)
    rate = opt.rate_hz or model.config.bus.rate_hz
    with threadpool_limits(1):
        parts = _time_parts(route, limits, rate, opt, model)
    # clipped to the joint limits, checked at the control rate, a part slowed where needed
    # (a time scaling the user chose is played as it is: a warning says if it is too hard)
    traj, excess = ptiming.join_within(parts, limits, rate, model.lower(), model.upper(),
                                       slow=scaling_of(route, opt) == "toppra")
    traj = Trajectory(traj.times, traj.angles, checks.merge_phases(traj.phases))
    scene_reports = [PhaseReport(p.name, p.start_s, p.duration_s, ok) for p, ok in
                     zip(traj.phases, (route.reach_ok, route.mouth_ok,
                                       route.mouth_ok if opt.mouth == "ik" else True),
                         strict=True)]
    grasp_t = traj.phases[0].end_s
    eaten_t = traj.phases[1].end_s
    checks.check_hold(model, traj, food, grasp, position, grasp_t)
    times_of = {0: traj.phases[0], 1: traj.phases[1], 2: traj.phases[2]}
    named = [KeyPose("rest", 0.0, rest, SCENES[0])]
    for name, sc, ang in route.key_poses:
        named.append(KeyPose(name, checks.time_at_pose(traj, times_of[sc], ang), ang,
                             SCENES[sc]))

    # -- checks on every sample ------------------------------------------------------------------
    food_m = checks.food_track(model, traj, position, route.hold, route.offset, grasp_t,
                               eaten_t)
    if route.worlds is not None:
        # every sample against the table, the food, the items, the head and the trunk itself
        times = {k.name: k.t_s for k in named}
        min_clear = checks.check_worlds(route.worlds, traj, times["above the food"], grasp_t,
                                        times["lift"], eaten_t, times.get(phases.MOVED_CLEAR),
                                        times.get(phases.BEFORE_REST))
    else:
        min_clear = _baseline_clearance(model, traj, food, grasp, position, scene, food_m,
                                        grasp_t, eaten_t, opt)
    warnings: list[str] = [route.rest_note] if route.rest_note else []
    if excess > 1.0:
        warnings.append(f"the {scaling_of(route, opt)} time scaling reaches {excess:.0%} of a "
                        f"velocity or acceleration limit: the last stage before the bus "
                        f"clamps it; the default (toppra) keeps within")
    speed = timing.velocity_margin(traj, limits)
    if speed > 1.0 + 1e-6:
        raise PlanError(f"the timed motion exceeds a velocity limit ({speed:.0%} of it)",
                        reason="limits")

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
            x, y, z = (f"{v:.3f}" for v in position)
            raise PlanError(f"the servos would not hold this motion: {msg}; food nearer the "
                            f"root or lower would help (the trunk held out less far), or "
                            f"stronger servos at joint {load.joint} (`trunkbot size --at "
                            f"{food.kind} {x} {y} {z}` sizes for this placement) or a lighter "
                            f"trunk (mass in the config); or plan anyway with --load-check "
                            f"warn", reason="unsafe_load")
        if opt.load_check == "warn":
            warnings.append(msg)

    if grasp == "wrap":  # the flesh presses on the food (behaviors/wrap_squeeze.py)
        sq = squeeze_plan(model, traj, grasp_t, eaten_t, position, food.radius_m,
                          dist.squeeze_m, rate, limits, route.worlds and route.worlds.approach
                          .with_(balls=route.worlds.approach.balls[1:]))
        named = [dataclasses.replace(k, **dict(zip(("t_s", "angles"), sq.key_pose(
            k.t_s, k.angles, grasp_t, eaten_t), strict=True))) for k in named]
        traj, eaten_t = sq.trajectory, eaten_t + sq.close_s
        food_m = checks.food_track(model, traj, position, route.hold, route.offset, grasp_t,
                                   eaten_t)
        scene_reports = [dataclasses.replace(r, start_s=p.start_s, duration_s=p.duration_s)
                         for r, p in zip(scene_reports, traj.phases, strict=True)]
        warnings += [sq.warning] if sq.warning else []
    return FeedPlan(
        trajectory=traj, food=food, grasp=grasp, side=side, mouth_mode=opt.mouth,
        scenes=scene_reports, key_poses=named, grasp_error_m=float(route.grasp_error_m),
        mouth_error_m=mouth_error, min_clearance_m=min_clear, load=load, load_ok=load_ok,
        food_start_m=position, mouth_m=mouth, table=scene.table, food_m=food_m,
        eaten_s=eaten_t, scaling=scaling_of(route, opt),
        warnings=warnings, planner=opt.planner,
        squeeze_m=sq.depth_m if grasp == "wrap" else 0.0,
        wrap_arc_deg=sq.arc_deg if grasp == "wrap" else 0.0,
        rest_clearance_m=route.rest_clearance_m,
    )


# ---------------------------------------------------------------------------------------------
# Measures used by the tests and the benchmark


