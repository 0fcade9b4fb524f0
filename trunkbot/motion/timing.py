"""Time scalings: how fast a scene runs along its geometric path.

A scene (THESIS.md §6: rest → food, food → mouth, mouth → rest) is first a geometric path
``q(s)``, s ∈ [0, 1] -> angles (N, 2); then a time scaling ``s(τ)``, τ = t/T ∈ [0, 1], turns it
into motion. The duration T is the shortest that keeps every servo within its velocity and
acceleration limits:

    q̇ = q'(s)·ṡ(τ)/T          q̈ = (q''(s)·ṡ(τ)² + q'(s)·s̈(τ))/T²

Scalings (``ṡ``, ``s̈`` with respect to τ):
- ``min-jerk`` (default): s = 10τ³ − 15τ⁴ + 6τ⁵; speed and acceleration are zero at both ends.
- ``trapezoid``: constant acceleration for the first quarter, cruise, constant deceleration.
- ``thesis``: s = τ², the thesis's "speed changes like acceleration": it starts from rest and
  keeps accelerating to the end of the scene, where the speed is reset to zero (an abrupt stop
  at full speed, kept as the baseline: a real servo cannot follow it; its stop is not counted
  in the acceleration limit).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from trunkbot.config import TrunkConfig
from trunkbot.hardware import control_table
from trunkbot.motion.trajectory import Phase, Trajectory

# A geometric path: s values (K,) in [0, 1] -> angles (K, N, 2) rad.
Path = Callable[[np.ndarray], np.ndarray]

SCALINGS = ("min-jerk", "trapezoid", "thesis")
DEFAULT_SCALING = "min-jerk"
TRAPEZOID_RAMP = 0.25  # fraction of the scene spent accelerating (and as much decelerating)
MIN_SCENE_S = 0.2  # never shorter than this, even for a tiny move
LIMIT_MARGIN = 0.97  # plan to 97 % of each limit: room for the servo's own tracking error


def thesis_scaling(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The thesis: accelerating from rest, s = τ²."""
    return tau**2, 2 * tau, np.full_like(tau, 2.0)


def min_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t2, t3 = tau**2, tau**3
    s = 10 * t3 - 15 * t3 * tau + 6 * t3 * t2
    ds = 30 * t2 - 60 * t3 + 30 * t2 * t2
    dds = 60 * tau - 180 * t2 + 120 * t3
    return s, ds, dds


def trapezoid(tau: np.ndarray, ramp: float = TRAPEZOID_RAMP
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constant acceleration over [0, ramp], cruise, constant deceleration over [1−ramp, 1]."""
    v = 1.0 / (1.0 - ramp)  # cruise speed so that the area under ṡ is 1
    a = v / ramp
    s = np.where(tau < ramp, 0.5 * a * tau**2,
                 np.where(tau <= 1 - ramp, 0.5 * a * ramp**2 + v * (tau - ramp),
                          1.0 - 0.5 * a * (1 - tau) ** 2))
    ds = np.where(tau < ramp, a * tau, np.where(tau <= 1 - ramp, v, a * (1 - tau)))
    dds = np.where(tau < ramp, a, np.where(tau <= 1 - ramp, 0.0, -a))
    return s, ds, dds


_PROFILES = {"min-jerk": min_jerk, "trapezoid": trapezoid, "thesis": thesis_scaling}


def profile(name: str) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    if name not in _PROFILES:
        raise ValueError(f"unknown time scaling '{name}' (choose from {', '.join(SCALINGS)})")
    return _PROFILES[name]


@dataclass(frozen=True)
class JointLimits:
    """Per servo: ``velocity`` (N, 2) rad/s and ``acceleration`` (N, 2) rad/s²."""

    velocity: np.ndarray
    acceleration: np.ndarray


def _no_load_speed_rps(model: str) -> float:
    """The servo model's no-load speed in rad/s (from the control table)."""
    return control_table.model(model).no_load_speed_rpm * 2 * np.pi / 60


def joint_limits(config: TrunkConfig) -> JointLimits:
    """Velocity/acceleration limits from ``motion_limits`` (defaults: the servo models:
    half the no-load speed, reached from rest in 0.4 s). A configured speed is capped at
    the servo model's no-load speed."""
    ml = config.motion_limits
    n = config.n_joints
    vel = np.empty((n, 2))
    for s in config.servos:
        col = 0 if s.role == "head" else 1
        if ml.velocity_dps is not None:
            # never above what the servo can do: a config asking more plans what cannot be
            vel[s.joint, col] = min(np.radians(ml.velocity_dps), _no_load_speed_rps(s.model))
        else:
            vel[s.joint, col] = ml.velocity_fraction * _no_load_speed_rps(s.model)
    if ml.acceleration_dps2 is not None:
        acc = np.full((n, 2), np.radians(ml.acceleration_dps2))
    else:
        acc = vel / ml.ramp_s  # full speed from rest in ramp_s
    return JointLimits(vel, acc)


def path_derivatives(path: Path, samples: int = 801
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(s (S,), q (S,N,2), q' (S,N,2), q'' (S,N,2)) by central differences on a dense grid."""
    s = np.linspace(0.0, 1.0, samples)
    q = path(s)
    d1 = np.gradient(q, s, axis=0, edge_order=2)
    d2 = np.gradient(d1, s, axis=0, edge_order=2)
    return s, q, d1, d2


def scene_duration(path: Path, limits: JointLimits, scaling: str = DEFAULT_SCALING,
                   min_duration_s: float = MIN_SCENE_S) -> float:
    """The shortest T (s) with every servo within ``limits`` along ``path`` under ``scaling``."""
    s_grid, _, d1, d2 = path_derivatives(path)
    tau = np.linspace(0.0, 1.0, 1601)
    s, ds, dds = profile(scaling)(tau)
    flat1 = d1.reshape(d1.shape[0], -1)
    flat2 = d2.reshape(d2.shape[0], -1)
    q1 = np.stack([np.interp(s, s_grid, flat1[:, k]) for k in range(flat1.shape[1])], -1)
    q2 = np.stack([np.interp(s, s_grid, flat2[:, k]) for k in range(flat2.shape[1])], -1)
    vel_1 = np.abs(q1 * ds[:, None]).max(axis=0)  # speed at T = 1 s, per servo
    acc_1 = np.abs(q2 * ds[:, None] ** 2 + q1 * dds[:, None]).max(axis=0)
    vmax = LIMIT_MARGIN * limits.velocity.ravel()
    amax = LIMIT_MARGIN * limits.acceleration.ravel()
    t_vel = float((vel_1 / vmax).max())
    t_acc = float(np.sqrt((acc_1 / amax).max()))
    return max(t_vel, t_acc, min_duration_s)


def time_scene(path: Path, limits: JointLimits, name: str, *, rate_hz: float = 100.0,
               scaling: str = DEFAULT_SCALING, duration_s: float | None = None) -> Trajectory:
    """Sample one scene at ``rate_hz`` along ``path``; it starts and ends at rest (speed 0),
    except under the thesis's scaling, which ends at full speed."""
    T = scene_duration(path, limits, scaling) if duration_s is None else float(duration_s)
    n = max(2, int(np.ceil(T * rate_hz)))
    t = np.linspace(0.0, T, n + 1)
    s, _, _ = profile(scaling)(t / T)
    angles = path(np.clip(s, 0.0, 1.0))
    return Trajectory(t, angles, (Phase(name, 0.0, T),))


def velocity_margin(traj: Trajectory, limits: JointLimits) -> float:
    """The largest |q̇| / limit over the trajectory (finite differences); ≤ 1 is within."""
    v = np.abs(traj.velocities())
    return float((v / limits.velocity[None]).max()) if v.size else 0.0
