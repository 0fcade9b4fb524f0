"""Time-optimal parameterisation of a planned path within every servo's limits (toppra).

A scene's geometric path is the shape-preserving cubic (PCHIP) through its poses, over the
arc length in joint space: it passes exactly through every pose and never overshoots between
two (no joint moves back and forth where the poses move it one way). TOPP-RA then finds the
fastest timing along it with every servo within its velocity and acceleration limits
(`trunkbot.motion.timing.joint_limits`, planned to LIMIT_MARGIN of each), starting and ending
at rest: the speed is zero at every scene change.
"""

from __future__ import annotations

import logging

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint
from scipy.interpolate import BSpline, PchipInterpolator

from trunkbot.errors import PlanError
from trunkbot.motion import timing
from trunkbot.motion.timing import JointLimits
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.planning.optimise import bspline_knots

log = logging.getLogger(__name__)
logging.getLogger("toppra").setLevel(logging.WARNING)

LIMIT_MARGIN = 0.9  # of each limit: TOPP-RA holds the limits at its grid points only
MIN_SCENE_S = 0.2
GRID_POINTS = 200


class _Pchip(toppra.interpolator.AbstractGeometricPath):
    """A toppra path: PCHIP through poses over s in [0, 1]."""

    def __init__(self, s: np.ndarray, q: np.ndarray) -> None:
        self._f = PchipInterpolator(s, q, axis=0)
        self._d1 = self._f.derivative(1)
        self._d2 = self._f.derivative(2)
        self._dof = q.shape[1]

    def __call__(self, ss: float | np.ndarray, order: int = 0) -> np.ndarray:
        return (self._f, self._d1, self._d2)[order](ss)

    @property
    def dof(self) -> int:
        return self._dof

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, 1.0])


def arc_parameter(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s (K',), poses (K', D)): the poses without repeats, s their normalised arc length."""
    step = np.linalg.norm(np.diff(flat, axis=0), axis=1)
    keep = np.concatenate([[True], step > 1e-9])
    flat = flat[keep]
    s = np.concatenate([[0.0], np.cumsum(step[step > 1e-9])])
    return s / s[-1] if s[-1] > 0 else s, flat


class _Spline(_Pchip):
    """A toppra path: the clamped B-spline of control poses q (the curve
    `trunkbot.planning.optimise.optimise_path` optimised and checked)."""

    def __init__(self, q: np.ndarray) -> None:
        t, k = bspline_knots(q.shape[0])
        self._f = BSpline(t, q, k)
        self._d1 = self._f.derivative(1)
        self._d2 = self._f.derivative(2)
        self._dof = q.shape[1]


def curve_of(poses: np.ndarray, curve: str = "linear") -> timing.Path:
    """The geometric path through ``poses`` (K, N, 2) as `time_poses` times it: s (S,) in
    [0, 1] -> (S, N, 2)."""
    flat = poses.reshape(poses.shape[0], -1)
    if curve == "spline":
        path: _Pchip = _Spline(flat)
    else:
        s, flat = arc_parameter(flat)
        if flat.shape[0] < 2:
            return lambda u: np.repeat(poses[:1], np.size(u), axis=0)
        path = _Pchip(s, flat)
    return lambda u: path(np.asarray(u, dtype=float)).reshape(-1, *poses.shape[1:])


_CONSTRAINTS: dict[tuple[bytes, bytes], list[object]] = {}


def _constraints(limits: JointLimits) -> list[object]:
    """TOPP-RA's joint velocity and acceleration constraints (built once per set of limits:
    building them costs more than timing a short path)."""
    key = (limits.velocity.tobytes(), limits.acceleration.tobytes())
    if key not in _CONSTRAINTS:
        if len(_CONSTRAINTS) > 16:
            _CONSTRAINTS.clear()
        v = LIMIT_MARGIN * limits.velocity.ravel()
        a = LIMIT_MARGIN * limits.acceleration.ravel()
        _CONSTRAINTS[key] = [
            toppra.constraint.JointVelocityConstraint(np.stack([-v, v], axis=1)),
            toppra.constraint.JointAccelerationConstraint(
                np.stack([-a, a], axis=1),
                discretization_scheme=toppra.constraint.DiscretizationType.Interpolation)]
    return _CONSTRAINTS[key]


def time_poses(poses: np.ndarray, limits: JointLimits, name: str, rate_hz: float,
               curve: str = "linear") -> Trajectory:
    """The path through ``poses`` (K, N, 2), timed at ``rate_hz``, from rest to rest:
    ``curve`` "linear" (PCHIP over arc length, no overshoot) or "spline" (the B-spline of
    control poses ``poses``)."""
    s, flat = arc_parameter(poses.reshape(poses.shape[0], -1))
    if flat.shape[0] < 2:  # nothing moves: hold the pose for the shortest scene
        k = max(2, int(np.ceil(MIN_SCENE_S * rate_hz)))
        t = np.linspace(0.0, MIN_SCENE_S, k + 1)
        return Trajectory(t, np.repeat(poses[:1], t.size, axis=0), (Phase(name, 0.0, t[-1]),))
    path = _Pchip(s, flat) if curve != "spline" else _Spline(poses.reshape(len(poses), -1))
    cons = _constraints(limits)
    # the grid holds the curve's knots: there its second derivative jumps
    knots = s if curve != "spline" else np.unique(bspline_knots(poses.shape[0])[0])
    grid = np.unique(np.concatenate([np.linspace(0.0, 1.0, GRID_POINTS), knots]))
    algo = toppra.algorithm.TOPPRA(cons, path, gridpoints=grid,
                                   parametrizer="ParametrizeConstAccel")
    traj = algo.compute_trajectory(0.0, 0.0)
    if traj is None:  # TOPP-RA found no feasible profile (numerics): min-jerk along the path
        log.debug("toppra failed on %s; min-jerk timing instead", name)
        return timing.time_scene(lambda u: path(np.asarray(u)).reshape(-1, *poses.shape[1:]),
                                 limits, name, rate_hz=rate_hz)
    natural = float(traj.duration)
    duration = max(natural, MIN_SCENE_S)
    out = _sample(traj, natural, duration, poses, name, rate_hz)
    # The limits hold at the grid; between grid points, and in the samples, a little over is
    # possible: stretch time (uniformly: speeds / f, accelerations / f²) until every
    # finite-difference speed and acceleration is within.
    for _ in range(8):
        worst = _excess(out, limits)
        if worst <= 1.0:
            break
        duration *= float(np.sqrt(worst)) * 1.02
        out = _sample(traj, natural, duration, poses, name, rate_hz)
    return out


def _sample(traj: object, natural: float, duration: float, poses: np.ndarray, name: str,
            rate_hz: float) -> Trajectory:
    """TOPP-RA's timing ``traj`` (``natural`` s long) played over ``duration`` s."""
    k = max(2, int(np.ceil(duration * rate_hz)))
    t = np.linspace(0.0, duration, k + 1)
    q = traj(np.minimum(t * (natural / duration), natural))  # type: ignore[operator]
    q = q.reshape(t.size, *poses.shape[1:])
    q[0], q[-1] = poses[0], poses[-1]
    return Trajectory(t, q, (Phase(name, 0.0, duration),))


def _excess(traj: Trajectory, limits: JointLimits) -> float:
    """max over servos and samples of |v|/v_max and |a|/a_max (finite differences)."""
    v = traj.velocities()
    dt = np.diff(traj.times)
    acc = np.diff(v, axis=0) / ((dt[1:] + dt[:-1]) / 2)[:, None, None]
    ev = float((np.abs(v) / limits.velocity[None]).max()) if v.size else 0.0
    ea = float((np.abs(acc) / limits.acceleration[None]).max()) if acc.size else 0.0
    return max(ev, ea)


# ---------------------------------------------------------------------------------------------
# The whole feed at the control rate

STRETCH_ROUNDS = 8
MAX_STRETCH = 4.0  # a part slowed more than this in all: the plan is refused (``limits``)


def control_rate_excess(traj: Trajectory, limits: JointLimits, rate_hz: float
                        ) -> tuple[float, float]:
    """(worst, t): the largest |v|/v_max or |a|/a_max over servos (finite differences) of
    ``traj`` as the controller plays it — sampled every 1/rate_hz s from its start, linear
    between the plan's samples — and the time of that worst cycle."""
    n = int(np.floor(traj.duration_s * rate_hz + 1e-9))
    ts = traj.start_s + np.arange(n + 1) / rate_hz
    if ts.size < 3:
        return 0.0, traj.start_s
    q = traj.sample(ts)
    v = np.diff(q, axis=0) * rate_hz
    a = np.diff(v, axis=0) * rate_hz
    ev = (np.abs(v) / limits.velocity[None]).reshape(v.shape[0], -1).max(axis=1)
    ea = (np.abs(a) / limits.acceleration[None]).reshape(a.shape[0], -1).max(axis=1)
    worst_v, worst_a = int(np.argmax(ev)), int(np.argmax(ea))
    if ev[worst_v] >= ea[worst_a]:
        return float(ev[worst_v]), float(ts[worst_v])
    return float(ea[worst_a]), float(ts[worst_a + 1])


def stretched(part: Trajectory, factor: float, rate_hz: float) -> Trajectory:
    """``part`` played ``factor`` (> 1) times slower along the same path: speeds / factor,
    accelerations / factor², resampled at ``rate_hz``; it still starts and ends at rest."""
    duration = part.duration_s * factor
    k = max(2, int(np.ceil(duration * rate_hz)))
    t = np.linspace(0.0, duration, k + 1)
    q = part.sample(part.start_s + t / factor)
    phases = tuple(Phase(p.name, (p.start_s - part.start_s) * factor,
                         (p.end_s - part.start_s) * factor) for p in part.phases)
    return Trajectory(t, q, phases)


def join_within(parts: list[Trajectory], limits: JointLimits, rate_hz: float,
                lower: np.ndarray, upper: np.ndarray, slow: bool = True
                ) -> tuple[Trajectory, float]:
    """The timed parts (each from rest to rest), clipped to the joint limits (N, 2) and played
    one after another, checked as the controller plays the whole (`control_rate_excess`);
    returns it and its worst fraction of a limit. With ``slow``, while a cycle exceeds a
    velocity or acceleration limit the part it falls in is slowed (`stretched`, at most
    MAX_STRETCH times in all) and the whole checked again; PlanError (``limits``) if that does
    not bring it within. Without (a time scaling the user chose), it is left as it is."""
    parts = [Trajectory(p.times, np.clip(p.angles, lower, upper), p.phases) for p in parts]
    total = np.ones(len(parts))
    for _ in range(STRETCH_ROUNDS + 1):
        whole = Trajectory.concatenate(parts)
        worst, at = control_rate_excess(whole, limits, rate_hz)
        if worst <= 1.0 or not slow:
            return whole, worst
        ends = np.cumsum([p.duration_s for p in parts])
        k = min(int(np.searchsorted(ends, at - 1e-9)), len(parts) - 1)
        # speeds fall as 1/f and accelerations as 1/f² (a kink's as 1/f): a little over √
        factor = min(float(np.sqrt(worst)) * 1.05, 2.0)
        if total[k] * factor > MAX_STRETCH:
            break
        log.debug("part %d (%s) at %.0f%% of a limit at t=%.2f s: %.2fx slower", k,
                  parts[k].phases[0].name if parts[k].phases else "?", worst * 100, at, factor)
        parts[k] = stretched(parts[k], factor, rate_hz)
        total[k] *= factor
    raise PlanError(f"the timed motion exceeds a velocity or acceleration limit ({worst:.0%} "
                    f"of it at t={at:.2f} s) even slowed down", reason="limits")
