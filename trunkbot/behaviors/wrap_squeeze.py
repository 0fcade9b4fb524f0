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

import numpy as np

from trunkbot import ik
from trunkbot.behaviors import grasp as g
from trunkbot.model import TrunkModel
from trunkbot.motion.trajectory import Phase, Trajectory

CLOSE_S = 0.4  # the dwell at the wrapped pose while the wrap closes (min-jerk)
OPEN_S = 0.3  # the dwell at the mouth while it opens


@dataclass(frozen=True)
class Squeeze:
    """The extra bend (N, 2) rad of a squeezed wrap and where its wrap points then aim."""

    offset: np.ndarray  # (N, 2) rad, zero outside the wrapping end
    goals: list[ik.Goal]  # the wrap points' goals inside the food
    depth_m: float


def squeeze_offset(model: TrunkModel, q_wrapped: np.ndarray, food_at: np.ndarray,
                   radius_m: float, depth_m: float) -> Squeeze:
    """The bend that moves each wrap point ``depth_m`` inside the food's surface (along the
    line from the food's centre through it), the point two before the first held still."""
    q = np.asarray(q_wrapped, dtype=float)
    pts = model.fk(q)
    c = np.asarray(food_at, dtype=float)
    ks = g.wrap_points(model.n)
    goals = []
    for k in ks:
        v = pts[k] - c
        dist = float(np.linalg.norm(v))
        want = max(radius_m + float(model.radii[k]) - depth_m, 0.5 * dist)
        goals.append(ik.Goal(k, c + v * (want / max(dist, 1e-9))))
    anchor = max(0, ks[0] - 2)
    res = ik.solve(model, [ik.Goal(anchor, pts[anchor]), *goals], start=q)
    offset = res.angles - q
    offset[:anchor] = 0.0  # only the wrapping end bends (the anchor's goal kept it still)
    return Squeeze(offset, goals, depth_m)


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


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
    phases = []
    for p in traj.phases:
        start = p.start_s + (seconds if p.start_s > t[k] + 1e-9 else 0.0)
        end = p.end_s + (seconds if p.end_s >= t[k] - 1e-9 else 0.0)
        phases.append(Phase(p.name, start, end))
    return Trajectory(times, angles, tuple(phases), grip), extra


def squeeze(traj: Trajectory, sq: Squeeze, grasp_t: float, release_t: float, rate_hz: float,
            max_speed_rad_s: np.ndarray | None = None) -> tuple[Trajectory, float, float]:
    """``traj`` with the wrap closing by ``sq.offset`` in a dwell at ``grasp_t`` (the wrapped
    pose, at rest), held until ``release_t`` (the food in the mouth), then opening in a
    dwell there. The dwells are long enough that the bend stays within ``max_speed_rad_s``
    (N, 2). Returns the trajectory and the two dwells' lengths (s)."""
    close_s, open_s = CLOSE_S, OPEN_S
    if max_speed_rad_s is not None:
        # a min-jerk move peaks at 1.875 times its mean speed
        need = float(np.max(1.875 * np.abs(sq.offset) / np.asarray(max_speed_rad_s)))
        close_s, open_s = max(close_s, need), max(open_s, need)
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
    return Trajectory(t, angles, out.phases, out.gripper), close_s, open_s
