"""Checks of a timed feed, sample by sample, and the measures the tests and benchmarks use."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from trunkbot.behaviors import grasp as g
from trunkbot.behaviors.foods import Food, Table
from trunkbot.errors import PlanError
from trunkbot.model import TrunkModel
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.planning.collision import CHECK_TOL_M, CONTACT_TOL_M
from trunkbot.planning.ik_poses import carried_positions

TABLE_TOL_M = 0.001


def merge_phases(phases: tuple[Phase, ...]) -> tuple[Phase, ...]:
    """Neighbouring phases of the same name become one."""
    out: list[Phase] = []
    for p in phases:
        if out and out[-1].name == p.name:
            out[-1] = Phase(p.name, out[-1].start_s, p.end_s)
        else:
            out.append(p)
    return tuple(out)


def time_at_pose(traj: Trajectory, phase: Phase, angles: np.ndarray) -> float:
    """When, within ``phase``, the trajectory comes closest to ``angles``."""
    sl = (traj.times >= phase.start_s - 1e-9) & (traj.times <= phase.end_s + 1e-9)
    idx = np.flatnonzero(sl)
    d = np.abs(traj.angles[idx] - angles[None]).reshape(idx.size, -1).max(axis=1)
    return float(traj.times[idx[int(np.argmin(d))]])


def food_track(model: TrunkModel, traj: Trajectory, start: np.ndarray, hold: int,
                offset: np.ndarray, grasp_t: float, eaten_t: float) -> np.ndarray:
    """The food's centre (T, 3): resting until the grasp, carried until eaten, then NaN."""
    out = np.full((traj.times.size, 3), np.nan)
    before = traj.times < grasp_t
    out[before] = start
    held = (traj.times >= grasp_t) & (traj.times <= eaten_t)
    out[held] = carried_positions(model, traj.angles[held], hold, offset)
    return out


def check_hold(model: TrunkModel, traj: Trajectory, food: Food, grasp: str,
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
                        f"pose {hold.describe()}; {hint}", reason="no_hold")
    raise PlanError(f"the pinch would not hold the {food.kind} at {where}: at the grasp "
                    f"{hold.describe()}; move the food or try --grasp wrap", reason="no_hold")


def check_clearance(model: TrunkModel, traj: Trajectory, food: Food, grasp: str,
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


SUBDIVIDE_MAX = 64  # an interval between two samples is checked at up to this many poses


def worst_between(world: Any, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The smallest margin of each sample (K,) and, for each interval between samples (K−1,),
    the smallest margin along the linear joint motion between them (m), as the controller
    plays it: certified by `World.interval_bound` where the samples' margins leave room for
    how far the flesh can travel; elsewhere the interval is checked at up to SUBDIVIDE_MAX
    evenly spaced poses (enough that each piece's travel is half the room the end margins
    leave), whose smallest margin counts."""
    m = world.margins(angles)
    at = m.worst()
    if angles.shape[0] < 2:
        return at, np.empty(0)
    a, b = angles[:-1], angles[1:]
    k = np.arange(angles.shape[0] - 1)
    travel = world.travel_bound(a, b)
    lower = world.interval_bound(world.take(m, k), world.take(m, k + 1), travel)
    between = np.minimum(at[:-1], at[1:])
    tight = np.flatnonzero(lower < 0.0)
    if tight.size == 0:
        return at, between
    gap = np.maximum(at[tight] + at[tight + 1], 1e-4)
    count = np.clip(np.ceil(travel[tight].max(axis=1) * 2 / gap), 2, SUBDIVIDE_MAX).astype(int)
    # every tight interval's inner poses, evaluated in one batch
    frac = np.concatenate([np.arange(1, c) / c for c in count])
    owner = np.repeat(tight, count - 1)
    sub = a[owner] + frac[:, None, None] * (b[owner] - a[owner])
    worst = np.concatenate([world.worst(sub[i:i + 512]) for i in range(0, sub.shape[0], 512)])
    starts = np.concatenate([[0], np.cumsum(count - 1)[:-1]])
    between[tight] = np.minimum(between[tight], np.minimum.reduceat(worst, starts))
    return at, between


def check_worlds(worlds: Any, traj: Trajectory, above_t: float, grasp_t: float,
                 lift_t: float, eaten_t: float, clear_t: float | None = None,
                 settle_t: float | None = None) -> float:
    """Every sample, and the motion between samples (`worst_between`), against what its
    stretch keeps clear of (`phases.Worlds`; the interval that ends a stretch's first sample
    counts to that stretch): raises PlanError (no_path) naming the pair, the time and the
    phase at the first place closer than its requirement; returns the smallest flesh
    clearance outside the grasp's own contact (m). ``clear_t``, ``settle_t``: a resting
    trunk within the clearance moves clear until ``clear_t`` and settles back from
    ``settle_t`` (`worlds.start`, `worlds.end`: no closer than at rest)."""
    t = traj.times
    eps = 1e-9
    first = -np.inf if clear_t is None else clear_t + eps
    last = np.inf if settle_t is None else settle_t - eps
    # the relaxed ends do not count to the smallest clearance: the plan reports the rest
    # pose's own (`FeedPlan.rest_clearance_m`)
    stretches = [(worlds.start, t <= first, False),
                 (worlds.approach, (t > first) & (t < above_t - eps), True),
                 (worlds.touch, (t >= above_t - eps) & (t <= grasp_t + eps), False),
                 (worlds.lift, (t > grasp_t + eps) & (t <= lift_t + eps), False),
                 (worlds.carry, (t > lift_t + eps) & (t <= eaten_t + eps), True),
                 (worlds.back, (t > eaten_t + eps) & (t < last), True),
                 (worlds.end, t >= last, False)]
    smallest = math.inf
    for world, sel, plain in stretches:
        idx = np.flatnonzero(sel)
        if idx.size == 0 or world is None:
            continue
        if idx[0] > 0:  # the motion into this stretch's first sample
            idx = np.insert(idx, 0, idx[0] - 1)
        at, between = worst_between(world, traj.angles[idx])
        k = int(np.argmin(at))
        if at[k] < -CHECK_TOL_M:
            margin, what = world.describe_worst(traj.angles[idx[k]])
            tk = float(t[idx[k]])
            raise PlanError(f"{what} would come {-margin * 1000:.1f} mm closer than "
                            f"{world.clearance * 1000:.0f} mm at t={tk:.2f} s "
                            f"({traj.phase_at(tk)})", reason="no_path")
        if between.size and between.min() < -CHECK_TOL_M:
            j = int(np.argmin(between))
            ta, tb = float(t[idx[j]]), float(t[idx[j + 1]])
            raise PlanError(f"the flesh would come {-between[j] * 1000:.1f} mm closer than "
                            f"{world.clearance * 1000:.0f} mm between t={ta:.2f} and "
                            f"{tb:.2f} s ({traj.phase_at(ta)})", reason="no_path")
        if plain:
            smallest = min(smallest, float(at.min()) + world.clearance,
                           float(between.min(initial=math.inf)) + world.clearance)
    return smallest
