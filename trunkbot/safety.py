"""The last stage before the bus: no goal outside the position, speed or acceleration limits.

Every goal the controller sends passes through `SafetyStage.limit`, whatever produced it (a
planner, a recording, the ease-in, the brake). The stage keeps the state of what it sent, a
position ``x`` and a velocity ``v`` per DOF, and each cycle chooses the next velocity:

1. the goal's own velocity ``u`` (the step of the requested goals) plus a catch-up term toward
   the request ``e``: ``sign(e)·min(|e|/dt, ~sqrt(2·a·|e|))``, so a goal that is tracked is
   followed exactly and a goal that jumped is reached on a ramp that can still stop there
   (without the overshoot of a plain clamp);
2. within the acceleration limit ``a`` of the previous velocity (``v ± a·dt``);
3. within the speed limit (``max_speed``; see `stage_limits`: never above the servo model's
   no-load speed, whatever the config asks);
4. within the velocity that can still stop before the joint or servo limit at ``a``.

The stricter rule wins, in that order of precedence from the last: the position limits are
never crossed, the speed limit is never exceeded, and the acceleration limit yields only to
the position limits (a goal running at full speed into its limit). The sent goal is then
clipped to the limits and rounded to ticks. A goal that is not finite is replaced by the
previous request (the chain decelerates there and holds).

It counts what it had to change (judged on what was asked for, before the ramp): a planner
whose output needed clamping is a bug worth seeing (``limit_violations`` in the reports).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from trunkbot.hardware.joint_map import JointMap

_SLACK = 1e-9  # float slack: a request exactly at a limit is not a violation


@dataclass
class SafetyCounts:
    position_clamps: int = 0  # goals (per DOF) that lay beyond a joint or servo limit
    speed_clamps: int = 0  # goal steps (per DOF) faster than the speed limit
    acceleration_clamps: int = 0  # goal steps (per DOF) whose change of speed was too fast
    worst_position_excess_rad: float = 0.0
    first_violation: str | None = None  # "joint 3 head at t=1.23 s: 71.2° beyond 60.0°"
    first_dynamics_violation: str | None = None  # the first speed or acceleration clamp


def no_load_speed_rad_s(model_name: str) -> float:
    """The servo model's no-load speed (rad/s) from the control table's servo data."""
    from trunkbot.hardware.control_table import model

    return model(model_name).no_load_speed_rpm * 2.0 * math.pi / 60.0


def stage_limits(cfg) -> tuple[np.ndarray, np.ndarray]:
    """(speed (N, 2) rad/s, acceleration (N, 2) rad/s²) that the stage enforces for ``cfg``:
    the configured motion limits, the speed capped at each servo's no-load speed."""
    from trunkbot.motion.timing import joint_limits

    lim = joint_limits(cfg)
    speed = np.array(lim.velocity, dtype=float)
    for s in cfg.servos:
        col = 0 if s.role == "head" else 1
        speed[s.joint, col] = min(speed[s.joint, col], no_load_speed_rad_s(s.model))
    return speed, np.array(lim.acceleration, dtype=float)


@dataclass
class SafetyStage:
    """Limit goals (N, 2) rad to the position limits, ``max_speed_rad_s`` (N, 2) rad/s and
    ``max_accel_rad_s2`` (N, 2) rad/s² (None: speed and position only)."""

    joint_map: JointMap
    max_speed_rad_s: np.ndarray
    max_accel_rad_s2: np.ndarray | None = None
    counts: SafetyCounts = field(default_factory=SafetyCounts)
    _previous: np.ndarray | None = None
    _velocity: np.ndarray | None = None
    _request: np.ndarray | None = None  # the previous (finite, clipped) request
    _request_velocity: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._limits = self.joint_map.limits_rad  # (N, 2, 2), once: limit() runs every cycle
        self.max_speed_rad_s = np.asarray(self.max_speed_rad_s, dtype=float)
        if self.max_accel_rad_s2 is not None:
            self.max_accel_rad_s2 = np.asarray(self.max_accel_rad_s2, dtype=float)

    def reset(self, present: np.ndarray) -> None:
        """Start at rest from the pose the servos are in (the ease-in begins there)."""
        p = np.clip(np.asarray(present, dtype=float), self._limits[..., 0],
                    self._limits[..., 1])
        self._previous = p.copy()
        self._request = p.copy()
        self._velocity = np.zeros_like(p)
        self._request_velocity = np.zeros_like(p)

    def resync(self, present: np.ndarray, servo_ids: list[int]) -> None:
        """The servos ``servo_ids`` now hold ``present`` (N, 2) at rest (a reboot set their
        goal there): their next goals ramp from it, or from the nearer limit when one sagged
        beyond it (no goal may go there; the stage then starts from rest at the limit)."""
        if self._previous is None:
            self.reset(present)
            return
        for sid in servo_ids:
            k = int(np.flatnonzero(self.joint_map.ids == sid)[0])
            j, axis = k // 2, k % 2
            lo, hi = self._limits[j, axis]
            self._previous[j, axis] = min(max(float(present[j, axis]), lo), hi)
            self._velocity[j, axis] = 0.0

    @property
    def previous(self) -> np.ndarray | None:
        """The last goal sent (N, 2) rad, unrounded."""
        return self._previous

    @property
    def velocity(self) -> np.ndarray | None:
        """The velocity (N, 2) rad/s of the last goal step sent."""
        return self._velocity

    def limit(self, goal: np.ndarray, dt: float, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The goal made safe (N, 2) rad and its ticks (2N,) for the bus."""
        g = np.asarray(goal, dtype=float)
        if self._previous is None:
            self.reset(np.where(np.isfinite(g), g, 0.0))
        if not np.all(np.isfinite(g)):
            # A NaN must never reach the bus: hold the previous request instead.
            g = self._request.copy()
            self.counts.position_clamps += 1
            self.counts.first_violation = self.counts.first_violation or (
                f"non-finite goal at t={t:.2f} s (held the previous goal)")
        self._count_limit_violations(g, t)  # judged on what was asked for, before the ramp
        lo, hi = self._limits[..., 0], self._limits[..., 1]
        g = np.clip(g, lo, hi)
        x, v_prev = self._previous, self._velocity
        u = (g - self._request) / dt  # how fast the request itself moves
        vmax = self.max_speed_rad_s
        fast = np.abs(u) > vmax * (1 + 1e-9) + _SLACK
        if fast.any():
            self.counts.speed_clamps += int(fast.sum())
            self._note_dynamics(fast, u, vmax, "°/s", t)
        e = g - x - u * dt  # how far behind the request the sent goal would stay
        a = self.max_accel_rad_s2
        if a is None:
            v = np.clip((g - x) / dt, -vmax, vmax)
        else:
            jerky = np.abs(u - self._request_velocity) > a * dt * (1 + 1e-6) + _SLACK
            if jerky.any():
                self.counts.acceleration_clamps += int(jerky.sum())
                self._note_dynamics(jerky, (u - self._request_velocity) / dt, a, "°/s²", t)
            ad = a * dt
            # the fastest approach that can still stop at the request (discrete: one cycle on)
            approach = -ad + np.sqrt(ad * ad + 2.0 * a * np.abs(e))
            want = u + np.sign(e) * np.minimum(np.abs(e) / dt, approach)
            v = np.clip(want, v_prev - ad, v_prev + ad)
            v = np.clip(v, -vmax, vmax)
            # the speed from which a stop at `a` still ends inside the limit, one cycle on
            up = -ad + np.sqrt(ad * ad + 2.0 * a * np.maximum(hi - x, 0.0))
            down = -ad + np.sqrt(ad * ad + 2.0 * a * np.maximum(x - lo, 0.0))
            v = np.clip(v, -down, up)
        nxt = np.clip(x + v * dt, lo, hi)
        self._velocity = (nxt - x) / dt
        self._previous = nxt
        self._request = g
        self._request_velocity = u
        ticks = self.joint_map.to_ticks(nxt)
        # The state keeps the unrounded goal, so that a speed below one tick per cycle still
        # moves (on average at the limit) instead of rounding to no motion; each sent step is
        # then within the limit to the bus's resolution of one tick.
        return self.joint_map.to_angles(ticks), ticks

    def _note_dynamics(self, where: np.ndarray, asked: np.ndarray, limit: np.ndarray,
                       unit: str, t: float) -> None:
        if self.counts.first_dynamics_violation is not None:
            return
        ratio = np.where(where, np.abs(asked) / np.maximum(limit, 1e-12), 0.0)
        j, axis = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        self.counts.first_dynamics_violation = (
            f"joint {j} {('head', 'pitch')[axis]} at t={t:.2f} s: "
            f"{math.degrees(abs(asked[j, axis])):.0f}{unit} asked, limit "
            f"{math.degrees(limit[j, axis]):.0f}{unit}")

    def _count_limit_violations(self, goal: np.ndarray, t: float) -> None:
        _, clamped = self.joint_map.to_ticks_checked(goal)
        if not clamped.any():
            return
        self.counts.position_clamps += int(clamped.sum())
        lim = self._limits
        excess = np.maximum(lim[:, :, 0] - goal, goal - lim[:, :, 1])
        worst = float(excess.max())
        self.counts.worst_position_excess_rad = max(self.counts.worst_position_excess_rad, worst)
        if self.counts.first_violation is None:
            j, axis = np.unravel_index(int(np.argmax(excess)), excess.shape)
            self.counts.first_violation = (
                f"joint {j} {('head', 'pitch')[axis]} at t={t:.2f} s: goal "
                f"{np.degrees(goal[j, axis]):.1f}° beyond the limit by {np.degrees(worst):.1f}°")
