"""The wrap's squeeze: the wrapping end's goals a little inside the food, so that the flesh
presses on it and the lift carries it by friction.

A position-controlled servo pushes only as hard as its goal is past where the horn stops: a
wrap whose goals lie on (or, as planned, a few millimetres off) the food's surface touches it
with no force at all, and an apple on a table cannot be scooped from below. So, like a hand
closing on a cup, the wrap closes further than the food lets it: at the wrapped pose the three
wrap points' goals move ``squeeze_m`` inside the food's surface (towards its centre), and the
wrapping joints' extra bend (`squeeze_offset`, from IK) is held from the grasp until the mouth
has the food, then let go. The flesh stops on the food; the position loops' error against it
is the grip force (P · squeeze, plus what the integral adds while it holds).

`squeeze` adds that bend to a timed trajectory in two inserted dwells — the trunk holds still
at the wrapped pose while it closes, and at the mouth while it opens — so nothing of the
planned path changes speed, and the kinematic plan's checks (made on the unsqueezed motion)
still describe everything but the grasp's own contact. The offset moves only the joints of the
wrapping end (from the segment before the first wrap point on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.model import TrunkModel
from trunkbot.motion import timing
from trunkbot.motion.timing import JointLimits
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.planning.collision import CHECK_TOL_M
from trunkbot.planning.timing import control_rate_excess

CLOSE_S = 0.4  # the dwell at the wrapped pose while the wrap closes (min-jerk)
OPEN_S = 0.3  # the dwell at the mouth while it opens
HEIGHT_WEIGHT = 5.0
DAMPING_M = 0.05  # the least-squares damping (m per rad): a few degrees, not an exact fit


@dataclass(frozen=True)
class Squeeze:
    """The extra bend (N, 2) rad of a squeezed wrap and where its wrap points then aim."""

    offset: np.ndarray  # (N, 2) rad, zero outside the wrapping end
    goals: list[ik.Goal]  # the wrap points' goals inside the food
    depth_m: float  # how far inside the food's surface the wrap points aim (mean)


def squeeze_offset(model: TrunkModel, q_wrapped: np.ndarray, food_at: np.ndarray,
                   radius_m: float, depth_m: float, iterations: int = 8) -> Squeeze:
    """A small bend of the wrapping end's joints (from the one before the first wrap point's
    segment on) that closes the wrap horizontally, like a ring tightening: the three wrap
    points aim towards the food's vertical axis until their flesh would be ``depth_m`` inside
    the food's surface, at their own height (a squeeze that also pressed down would push the
    flesh into the table). Damped least squares, a few steps: the damping keeps the bend
    small (a few degrees a joint) rather than meeting the aim exactly; `Squeeze.depth_m` is
    how far inside the food the wrap points do aim."""
    q0 = np.asarray(q_wrapped, dtype=float)
    c = np.asarray(food_at, dtype=float)
    ks = np.array(g.wrap_points(model.n))
    pts = model.fk(q0)
    goals = []
    for k in ks:
        v = pts[k] - c
        gap = float(np.linalg.norm(v)) - radius_m - float(model.radii[k])
        h = np.array([v[0], v[1], 0.0])
        reach = float(np.linalg.norm(h))
        move = min(gap + depth_m, 0.5 * reach)  # never past the food's axis
        goals.append(ik.Goal(int(k), pts[k] - h / max(reach, 1e-9) * move))
    target = np.concatenate([gl.position for gl in goals])
    first = max(0, int(ks[0]) - 2)  # joints first.. move the wrapping end; P_first stays put
    cols = slice(2 * first, 2 * model.n)
    # heights held harder than the closing: the flesh over the table keeps its clearance
    weight = np.tile([1.0, 1.0, HEIGHT_WEIGHT], len(ks))
    q = q0.copy()
    for _ in range(iterations):
        p, jt = model.kinematics(q, ks)
        err = target - p[ks].reshape(-1)
        if float(np.abs(err).max()) < 1e-4:
            break
        j = jt.T[:, cols] * weight[:, None]  # (3G, DOF)
        damp = DAMPING_M ** 2 * np.eye(j.shape[1])
        step = np.linalg.solve(j.T @ j + damp, j.T @ (err * weight))
        q.reshape(-1)[cols] += step
        q = model.clip(q)
    got = model.fk(q)[ks]
    inside = [radius_m + float(model.radii[k]) - float(np.linalg.norm(got[i] - c))
              for i, k in enumerate(ks)]
    return Squeeze(q - q0, goals, float(np.mean(inside)))


def wrap_arc_deg(model: TrunkModel, angles: np.ndarray, food_at: np.ndarray, radius_m: float
                 ) -> float:
    """How far around the food (degrees, about its vertical axis) the wrapping flesh that
    touches it (within the hold rule's tolerance) reaches. Two regions of flesh squeezed
    together at the ends of an arc θ hold a ball by friction only when the chord between them
    lies inside both friction cones, (180° − θ)/2 < atan μ: below that (θ ≤ 90° for μ = 1) a
    squeeze pushes the food away instead of holding it."""
    ks = g.contact_points(model, "wrap")
    pts = model.fk(angles)[ks]
    c = np.asarray(food_at, dtype=float)
    near = np.linalg.norm(pts - c, axis=1) - model.radii[ks] - radius_m <= g.WRAP_HOLD_TOL_M
    if np.count_nonzero(near) < 2:
        return 0.0
    bearings = np.sort(np.arctan2(pts[near, 1] - c[1], pts[near, 0] - c[0]))
    gaps = np.diff(np.concatenate([bearings, bearings[:1] + 2 * math.pi]))
    return float(np.degrees(2 * math.pi - gaps.max()))  # the circle less its widest gap


def _min_jerk(s: np.ndarray) -> np.ndarray:
    """The min-jerk position profile at ``s``, held at its ends outside [0, 1]."""
    return timing.min_jerk(np.clip(s, 0.0, 1.0))[0]


def _dwell_at(traj: Trajectory, t_at: float, seconds: float, rate_hz: float
              ) -> tuple[Trajectory, np.ndarray]:
    """``traj`` with a still dwell of ``seconds`` inserted at ``t_at`` (a sample time): the
    later samples shift by it. Returns it and the inserted samples' times."""
    t = traj.times
    k = int(np.argmin(np.abs(t - t_at)))
    n = max(2, math.ceil(seconds * rate_hz))
    extra = t[k] + np.arange(1, n + 1) * (seconds / n)
    times = np.concatenate([t[:k + 1], extra, t[k + 1:] + seconds])
    angles = np.concatenate([traj.angles[:k + 1], np.repeat(traj.angles[k:k + 1], n, axis=0),
                             traj.angles[k + 1:]])
    grip = None
    if traj.gripper is not None:
        grip = np.concatenate([traj.gripper[:k + 1], np.repeat(traj.gripper[k:k + 1], n),
                               traj.gripper[k + 1:]])
    # the dwell opens the phase that starts at t_at (the one ending there keeps its end)
    phases = []
    for p in traj.phases:
        start = p.start_s + (seconds if p.start_s > t[k] + 1e-9 else 0.0)
        end = p.end_s + (seconds if p.end_s > t[k] + 1e-9 else 0.0)
        phases.append(Phase(p.name, start, end))
    return Trajectory(times, angles, tuple(phases), grip), extra


def _dwell_lengths(offset: np.ndarray, limits: JointLimits | None) -> tuple[float, float]:
    """(close, open) dwell lengths (s) that keep the min-jerk bend within the limits: its
    peak speed is 1.875 and its peak acceleration 5.774 times those of a constant move."""
    close_s, open_s = CLOSE_S, OPEN_S
    if limits is not None:
        d = np.abs(offset)
        need = max(float(np.max(1.875 * d / limits.velocity)),
                   float(np.sqrt(np.max(5.774 * d / limits.acceleration))))
        close_s, open_s = max(close_s, need), max(open_s, need)
    return close_s, open_s


def squeeze(model: TrunkModel, traj: Trajectory, sq: Squeeze, grasp_t: float,
            release_t: float, rate_hz: float, limits: JointLimits | None = None
            ) -> tuple[Trajectory, float, float]:
    """``traj`` with the wrap closing by ``sq.offset`` in a dwell at ``grasp_t`` (the wrapped
    pose, at rest), held until ``release_t`` (the food in the mouth), then opening in a
    dwell there. The dwells are long enough that the bend stays within ``limits``; every
    sample stays within the joint limits. Returns the trajectory and the two dwells' lengths
    (s)."""
    close_s, open_s = _dwell_lengths(sq.offset, limits)
    out, closing = _dwell_at(traj, grasp_t, close_s, rate_hz)
    t_closed = float(closing[-1])
    release_t = release_t + close_s
    out, opening = _dwell_at(out, release_t, open_s, rate_hz)
    t_open = float(opening[-1])
    t = out.times
    s = np.where(t <= t_closed, _min_jerk((t - (t_closed - close_s)) / close_s),
                 1.0 - _min_jerk((t - (t_open - open_s)) / open_s))
    s = np.where(t < t_closed - close_s, 0.0, s)
    angles = out.angles + s[:, None, None] * sq.offset[None]
    return (Trajectory(t, np.clip(angles, model.lower(), model.upper()), out.phases,
                       out.gripper), close_s, open_s)


def _as_fast(squeezed: Trajectory, plain: Trajectory, limits: JointLimits, rate_hz: float
             ) -> bool:
    """The squeeze asks no joint for more speed or acceleration than the limits, or than the
    plan it was added to already asked (its corners are the timing's matter, not ours),
    measured the way the controller plays it: every control cycle."""
    worst, _ = control_rate_excess(squeezed, limits, rate_hz)
    before, _ = control_rate_excess(plain, limits, rate_hz)
    return worst <= max(1.0, before) + 1e-6


@dataclass(frozen=True)
class Squeezed:
    """A wrap plan's trajectory with its squeeze, and what the plan reports of it."""

    trajectory: Trajectory
    depth_m: float  # 0: no squeeze (none asked, or none clear)
    close_s: float
    open_s: float
    warning: str | None = None
    arc_deg: float = 0.0  # `wrap_arc_deg` once closed

    def shift(self, t: float, grasp_t: float, release_t: float) -> float:
        """Where a time ``t`` of the unsqueezed plan lies in the squeezed one."""
        if t > release_t + 1e-9:
            return t + self.close_s + self.open_s
        return t + self.close_s if t > grasp_t + 1e-9 else t

    def key_pose(self, t: float, angles: np.ndarray, grasp_t: float, release_t: float
                 ) -> tuple[float, np.ndarray]:
        """A key pose of the unsqueezed plan (its time, angles (N, 2)) in the squeezed one:
        shifted, and with the squeeze's bend where the wrap is closed."""
        t2 = self.shift(t, grasp_t, release_t)
        if self.depth_m <= 0.0 or not grasp_t + 1e-9 < t <= release_t + 1e-9:
            return t2, angles
        return t2, self.trajectory.sample(t2)


def squeeze_plan(model: TrunkModel, traj: Trajectory, grasp_t: float, release_t: float,
                 food_at: np.ndarray, radius_m: float, depth_m: float, rate_hz: float,
                 limits: JointLimits | None, clear_of: Any = None) -> Squeezed:
    """The wrap's squeeze added to a planned, checked wrap ``traj`` (`squeeze`). ``clear_of``
    (a `trunkbot.planning.collision.World` without the food) must hold every squeezed sample
    clear: the bend must not push other flesh into the table or the trunk into itself. If it
    does, half the depth is tried, then a quarter; then the plan goes unsqueezed, saying so."""
    q = traj.angles[int(np.argmin(np.abs(traj.times - grasp_t)))]
    if depth_m <= 0.0:
        return Squeezed(traj, 0.0, 0.0, 0.0, arc_deg=wrap_arc_deg(model, q, food_at, radius_m))
    for depth in (depth_m, depth_m / 2, depth_m / 4):
        sq = squeeze_offset(model, q, food_at, radius_m, depth)
        out, close_s, open_s = squeeze(model, traj, sq, grasp_t, release_t, rate_hz, limits)
        if limits is not None and not _as_fast(out, traj, limits, rate_hz):
            continue  # a joint's bend ran into its limit and jumps back: less depth
        arc = wrap_arc_deg(model, q + sq.offset, food_at, radius_m)
        if clear_of is None:
            return Squeezed(out, sq.depth_m, close_s, open_s, arc_deg=arc)
        held = (out.times > grasp_t) & (out.times < release_t + close_s + open_s)
        if float(clear_of.worst(out.angles[held]).min()) >= -CHECK_TOL_M:
            return Squeezed(out, sq.depth_m, close_s, open_s, arc_deg=arc)
    return Squeezed(traj, 0.0, 0.0, 0.0,
                    f"the wrap is not squeezed: closing it by even {depth_m / 4 * 1000:.1f} mm "
                    f"would bring its flesh closer than the clearance to the table or to "
                    f"itself; it holds the food only by the kinematic rule",
                    wrap_arc_deg(model, q, food_at, radius_m))
