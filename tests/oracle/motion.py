"""A timed plan checked the way the controller plays it: at the control rate.

`check` samples the trajectory at every control cycle (``spec.rate_hz``, from its start; the
controller interpolates linearly between the plan's samples) and at the plan's own samples,
and measures every limit and clearance the issue asks for. It reports numbers; `Check.faults`
turns them into the list of broken rules (empty: the plan is acceptable).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from . import collision as co
from . import pads as pd
from .kinematics import frames_points
from .spec import TrunkSpec

VEL_TOL = 1.01  # finite differences of a correctly timed motion stay within the limit
ACC_TOL = 1.05  # second differences average the acceleration over two cycles
LIMIT_TOL_RAD = 1e-6


@dataclass
class Check:
    """Worst values over a plan (m, rad, fractions of a limit)."""

    samples: int
    limit_excess_rad: float  # how far past a joint limit (<= 0: within)
    velocity_fraction: float  # max |Δq/Δt| / limit over servos and cycles
    acceleration_fraction: float
    max_step_rad: float  # the largest change of one servo between two control cycles
    clearance_m: dict[str, float]  # table, items, head, self, food (non-grasping flesh),
    # pads (the gripper's, to all but the food), pads_on_food (a pinch's to the table while
    # its tip is within clearance_m of the food: only contact is a fault there)
    where: dict[str, str]  # the time and phase of each worst clearance
    contact_press_m: float  # how far the grasping flesh presses into the food (< 0: into)
    clearance_needed_m: float
    faults: list[str] = field(default_factory=list)
    rest_gap_m: float = np.inf  # the smallest gap at the plan's first sample
    relaxed_s: float = 0.0  # how long the relaxed start and end last together (s)


def control_times(times: np.ndarray, rate_hz: float) -> np.ndarray:
    t0, t1 = float(times[0]), float(times[-1])
    n = int(np.floor((t1 - t0) * rate_hz + 1e-9))
    return np.append(t0 + np.arange(n + 1) / rate_hz, t1) if t0 + n / rate_hz < t1 - 1e-9 \
        else t0 + np.arange(n + 1) / rate_hz


def sample(times: np.ndarray, angles: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """Linear interpolation of angles (T, N, 2) at ts (K,), held outside the span."""
    flat = angles.reshape(angles.shape[0], -1)
    out = np.stack([np.interp(ts, times, flat[:, j]) for j in range(flat.shape[1])], -1)
    return out.reshape(ts.size, *angles.shape[1:])


def check(spec: TrunkSpec, times: np.ndarray, angles: np.ndarray, scene: co.Scene, grasp: str,
          grasp_t: float, phases: list[tuple[str, float, float]] | None = None) -> Check:
    times = np.asarray(times, dtype=float)
    angles = np.asarray(angles, dtype=float)
    tc = control_times(times, spec.rate_hz)
    qc = sample(times, angles, tc)
    dt = np.diff(tc)
    v = np.diff(qc, axis=0) / dt[:, None, None]
    vel_frac = float((np.abs(v) / spec.velocity).max()) if v.size else 0.0
    # accelerations only between full cycles (the last, shorter interval ends the motion)
    full = np.abs(dt - 1.0 / spec.rate_hz) < 1e-9
    a = np.diff(v, axis=0) / (1.0 / spec.rate_hz)
    keep = full[1:] & full[:-1]
    a, ta = a[keep], tc[1:-1][keep]
    acc_frac, acc_at = 0.0, ""
    if a.size:
        acc_ratio = (np.abs(a) / spec.acceleration).reshape(a.shape[0], -1).max(axis=1)
        k_acc = int(np.argmax(acc_ratio))
        acc_frac = float(acc_ratio[k_acc])
        acc_at = f"t={ta[k_acc]:.2f} s ({_phase_at(phases, float(ta[k_acc]))})"
    lo, hi = spec.limits[:, :, 0], spec.limits[:, :, 1]
    excess = float(max((angles - hi).max(), (lo - angles).max()))
    max_step = float(np.abs(np.diff(qc, axis=0)).max()) if qc.shape[0] > 1 else 0.0

    # clearances: at the control cycles and the plan's own samples
    ts = np.union1d(tc, times)
    q = sample(times, angles, ts)
    fl = co.flesh(spec)
    press = np.inf
    c0 = fl.first_sample_of_point(co.contact_from(spec.n, grasp))
    free = np.arange(fl.seg.size) <= c0
    gaps: dict[str, np.ndarray] = {}  # each kind's smallest gap at every sample (T,)

    def note(name: str, values: np.ndarray, at: slice | np.ndarray) -> None:
        gaps.setdefault(name, np.full(ts.size, np.inf))[at] = values

    on_food_gap = np.full(ts.size, np.inf)  # a pinch's pads to the table, the tip on the food
    for s in range(0, ts.size, 200):  # chunks: bounded memory for long plans
        span = slice(s, s + 200)
        tt = ts[span]
        frames, pts = frames_points(spec, q[span])
        c = fl.centres(pts)
        for name, gap in co.env_gap(spec, fl, scene, c).items():
            note(name, gap.min(axis=1), span)
        note("self", co.self_gap(fl, c), span)
        # the gripper's pads: the clearance from everything but the food; a pinch's pads
        # only must not touch the table while its tip rests on the food (the food, not the
        # servos, sets the tip's height there)
        pad_gaps = pd.pad_gaps(spec, fl, scene, frames[:, -1], pts, c)
        on_food = np.zeros(tt.size, dtype=bool)
        if grasp == "pinch":
            on_food = (np.linalg.norm(pts[:, -1] - scene.food, axis=1) - spec.radii[-1]
                       - scene.food_radius) < spec.clearance_m
        if pad_gaps:
            if "table" in pad_gaps:
                on_food_gap[span] = np.where(on_food, pad_gaps["table"], np.inf)
                pad_gaps["table"] = np.where(on_food, np.inf, pad_gaps["table"])
            note("pads", np.min(list(pad_gaps.values()), axis=0), span)
        before = tt < grasp_t - 1e-9
        if before.any():
            fg = co.sphere_gap(c[before], fl.radius, scene.food, scene.food_radius)
            note("food", fg[:, free].min(axis=1), s + np.flatnonzero(before))
            press = min(press, float(fg[:, ~free].min()))
    need = spec.clearance_m
    eaten_t = phases[1][2] if phases and len(phases) > 1 else grasp_t
    relaxed, faults = relaxed_ends(gaps, ts, need, grasp_t, eaten_t)
    worst: dict[str, float] = {}
    where: dict[str, str] = {}
    for name, gap in gaps.items():
        plain = np.where(relaxed, np.inf, gap)  # the clearance outside the relaxed ends
        k = int(np.argmin(plain))
        if np.isfinite(plain[k]):
            worst[name] = float(plain[k])
            where[name] = f"t={ts[k]:.2f} s ({_phase_at(phases, float(ts[k]))})"
    if np.isfinite(on_food_gap).any():
        k = int(np.argmin(on_food_gap))
        worst["pads_on_food"] = float(on_food_gap[k])
        where["pads_on_food"] = f"t={ts[k]:.2f} s ({_phase_at(phases, float(ts[k]))})"
    out = Check(int(tc.size), excess, vel_frac, acc_frac, max_step, worst, where, press, need)
    out.rest_gap_m = float(min(g[0] for g in gaps.values()))
    edges = np.flatnonzero(np.diff(relaxed.astype(int)))  # where a relaxed end stops/starts
    out.relaxed_s = float(sum(ts[k + 1] - ts[0] if relaxed[0] and k == edges[0] else
                              ts[-1] - ts[k] for k in edges))
    out.faults += faults
    if excess > LIMIT_TOL_RAD:
        out.faults.append(f"a joint {np.degrees(excess):.2f}° past its limit")
    if vel_frac > VEL_TOL:
        out.faults.append(f"velocity {vel_frac:.0%} of its limit")
    if acc_frac > ACC_TOL:
        out.faults.append(f"acceleration {acc_frac:.0%} of its limit at {acc_at}")
    for name, gap in worst.items():
        if name == "pads_on_food":
            if gap < 0.0:
                out.faults.append(f"the pads {-gap * 1000:.1f} mm into the table at "
                                  f"{where[name]}")
        elif gap < need - 1e-6:
            out.faults.append(f"{name} clearance {gap * 1000:.1f} mm < {need * 1000:.0f} mm "
                              f"at {where[name]}")
    for name, gap in gaps.items():  # the relaxed ends: no closer than where they start
        lim = np.where(relaxed, np.minimum(need, _end_gap(gap, ts, eaten_t)), -np.inf)
        bad = np.flatnonzero(gap < lim - 1e-6)
        if bad.size:
            k = int(bad[np.argmin(gap[bad] - lim[bad])])
            out.faults.append(f"{name} clearance {gap[k] * 1000:.1f} mm at t={ts[k]:.2f} s "
                              f"({_phase_at(phases, float(ts[k]))}): closer than the "
                              f"{lim[k] * 1000:.1f} mm the resting trunk has")
    return out


def _end_gap(gap: np.ndarray, ts: np.ndarray, eaten_t: float) -> np.ndarray:
    """(T,) the gap the relaxed end each sample belongs to starts from: the plan's first
    sample's before the food is eaten, its last sample's after."""
    return np.where(ts <= eaten_t, gap[0], gap[-1])


def relaxed_ends(gaps: dict[str, np.ndarray], ts: np.ndarray, need: float, grasp_t: float,
                 eaten_t: float) -> tuple[np.ndarray, list[str]]:
    """The relaxed start and end (docs/planning.md): a plan that starts (ends) with the
    trunk closer than ``need`` to something it does not touch — the resting trunk, where
    every feed starts and ends, near a table the user put there — may keep less than
    ``need`` from it until the first sample (after the last sample) at which every gap is
    at least ``need``, but no less than the gap at its first (last) sample. The start must
    be clear before the grasp, the end not before the food is eaten. Returns (T,) which
    samples are in a relaxed end, and the faults: touching at an end, or never clear."""
    tol = 1e-6
    clear = np.all([g >= need - tol for g in gaps.values()], axis=0)
    relaxed = np.zeros(ts.size, dtype=bool)
    faults = []
    for end, window in ((0, ts < grasp_t - 1e-9), (-1, ts > eaten_t + 1e-9)):
        if clear[end]:
            continue
        at = {name: float(g[end]) for name, g in gaps.items() if g[end] < need - tol}
        if min(at.values()) < 0.0:
            continue  # touching: no relaxation (the plain rule reports it)
        ok = np.flatnonzero(clear & window)
        if ok.size == 0:
            faults.append(f"the trunk {'starts' if end == 0 else 'ends'} "
                          f"{min(at.values()) * 1000:.1f} mm from the "
                          f"{min(at, key=at.get)} and never moves clear of it")
            continue
        if end == 0:
            relaxed[: ok[0]] = True
        else:
            relaxed[ok[-1] + 1:] = True
    return relaxed, faults


def _phase_at(phases: list[tuple[str, float, float]] | None, t: float) -> str:
    for name, a, b in phases or []:
        if a - 1e-9 <= t <= b + 1e-9:
            return name
    return "?"


def reversals(times: np.ndarray, angles: np.ndarray, start_s: float, end_s: float,
              min_fraction: float = 0.02) -> int:
    """Sign changes of each servo's velocity between ``start_s`` and ``end_s``, summed over
    servos; samples slower than ``min_fraction`` of that servo's peak there are ignored."""
    v = np.diff(angles, axis=0) / np.diff(times)[:, None, None]
    mid = (times[1:] + times[:-1]) / 2
    w = v[(mid >= start_s) & (mid <= end_s)].reshape(-1, angles.shape[1] * 2)
    if w.shape[0] < 2:
        return 0
    peak = np.abs(w).max(axis=0)
    total = 0
    for j in range(w.shape[1]):
        x = w[:, j]
        s = np.sign(x[np.abs(x) > max(1e-6, min_fraction * peak[j])])
        total += int(np.count_nonzero(s[1:] != s[:-1]))
    return total


def phase_distance(a: tuple[np.ndarray, np.ndarray, list], b: tuple[np.ndarray, np.ndarray, list],
                   samples: int = 300) -> float:
    """How far apart two plans' paths are (rad): phase by phase, the Hausdorff distance in
    joint space (the 2-norm over all servos) between the two paths — the farthest any pose of
    one is from every pose of the other, whatever the timing. Plans whose phases differ in
    name are compared over their whole duration."""
    (ta, qa, pa), (tb, qb, pb) = a, b
    names_a, names_b = [p[0] for p in pa], [p[0] for p in pb]
    spans = list(zip(pa, pb, strict=True)) if names_a == names_b and pa else \
        [(("all", ta[0], ta[-1]), ("all", tb[0], tb[-1]))]
    worst = 0.0
    u = np.linspace(0.0, 1.0, samples)
    for (_, a0, a1), (_, b0, b1) in spans:
        xa = sample(ta, qa, a0 + u * (a1 - a0)).reshape(samples, -1)
        xb = sample(tb, qb, b0 + u * (b1 - b0)).reshape(samples, -1)
        d = np.linalg.norm(xa[:, None, :] - xb[None, :, :], axis=2)
        worst = max(worst, float(d.min(axis=1).max()), float(d.min(axis=0).max()))
    return worst


REVERSAL_DPS = 2.0  # a servo moving faster than this (°/s) on both sides of a sign change ...
REVERSAL_DEG = 1.0  # ... and travelling farther than this (°) each way
STOP_FRACTION = 0.05  # every servo slower than this fraction of its limit: at rest (within a
# control cycle of a stop a servo that brakes at its limit has shed all but dt/ramp of it)


@dataclass
class Reversals:
    """Velocity reversals near each scene's goal (the last ``window`` of every scene, played
    at the control rate): a servo's velocity changes sign with more than REVERSAL_DPS on both
    sides. ``moving``: the motion does not come to rest in between and the servo travels
    more than REVERSAL_DEG each way (a back-and-forth: an overshoot or a wiggle on the way
    to the goal); ``small``: the same, travelling less; ``at_stops``: it comes to rest in
    between (the next stretch from a key pose turns that servo back). ``where``: the first
    back-and-forth, in words; ``moving_deg``: the largest travel of any sign change that did
    not come to rest (the smaller of its two sides, °)."""

    moving: int
    small: int
    at_stops: int
    where: str = ""
    moving_deg: float = 0.0


def goal_reversals(times: np.ndarray, angles: np.ndarray, spec: TrunkSpec,
                   phases: list[tuple[str, float, float]], window: float = 0.2,
                   min_dps: float = REVERSAL_DPS, min_deg: float = REVERSAL_DEG) -> Reversals:
    tc = control_times(np.asarray(times, float), spec.rate_hz)
    qc = sample(np.asarray(times, float), np.asarray(angles, float), tc)
    dt = np.diff(tc)
    v = np.degrees(np.diff(qc, axis=0) / dt[:, None, None]).reshape(tc.size - 1, -1)
    mid = (tc[1:] + tc[:-1]) / 2
    slow = STOP_FRACTION * np.degrees(spec.velocity).ravel()
    rest = (np.abs(v) < slow[None]).all(axis=1)  # (C,) cycles at which everything is at rest
    out = Reversals(0, 0, 0)
    for name, a, b in phases:
        sel = np.flatnonzero((mid >= b - window * (b - a)) & (mid <= b))
        for j in range(v.shape[1]):
            x = v[sel, j]
            fast = np.flatnonzero(np.abs(x) > min_dps)
            for p, q in itertools.pairwise(fast):
                if np.sign(x[p]) == np.sign(x[q]):
                    continue
                if rest[sel[p]:sel[q] + 1].any():
                    out.at_stops += 1
                    continue
                amp = min(_travel(x * dt[sel], p, -1), _travel(x * dt[sel], q, 1))
                out.moving_deg = max(out.moving_deg, amp)
                if amp <= min_deg:
                    out.small += 1
                    continue
                out.moving += 1
                if not out.where:
                    out.where = (f"servo {j} ({'head' if j % 2 == 0 else 'pitch'} of joint "
                                 f"{j // 2}) {x[p]:+.1f} then {x[q]:+.1f} °/s, {amp:.1f}° "
                                 f"back at t={mid[sel[p]]:.2f} s ({name})")
    return out


def _travel(x: np.ndarray, k: int, step: int) -> float:
    """Σ |x| over the run of x's sign that holds at index k, going ``step`` (±1) from it."""
    total, sign = 0.0, np.sign(x[k])
    while 0 <= k < x.size and np.sign(x[k]) == sign:
        total += abs(float(x[k]))
        k += step
    return total
