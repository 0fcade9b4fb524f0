"""Braking to rest after Ctrl-C or a fault: jerk-limited, synchronised, on the planned path.

Two ways, both computed with Ruckig (jerk-limited, time-optimal profiles):

- `PathBrake` (preferred): the remaining plan is *time-scaled* to a stop. The plan time
  ``s`` runs on with ``ṡ`` going from 1 to 0 along a jerk-limited Ruckig profile (one DOF:
  the path parameter), and the goal is ``plan(s)``. Every joint therefore stops at the same
  instant (synchronised by construction) and the trunk never leaves the path the planner
  checked for collisions; it only covers less of it, more slowly. The path acceleration is
  chosen so that no joint decelerates faster than ``decel`` (N, 2) rad/s² along the window
  the brake covers (``q̈ = q'·s̈ + q''·ṡ²``: the first term is the brake's, the second the
  plan's own, already within the limits, and shrinking as ``ṡ`` falls).
- `JointBrake`: where there is no path to follow (the sent goals are not on the plan: a
  goal that was not finite, a stage still catching up), each DOF's velocity goes to zero in
  joint space, time-synchronised across all DOF by Ruckig so that every joint stops together
  and the pose moves along a straight line in joint space.

The deceleration builds up over ``jerk_time_s`` (jerk = decel / jerk_time_s), so a stop does
not jerk the trunk. The `SafetyStage` after the brake still enforces every limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Ruckig, Synchronization
from ruckig import Trajectory as RuckigTrajectory

from trunkbot.motion.trajectory import Trajectory

_MAX_PATH_ACCEL = 1000.0  # ṡ falls from 1 to 0 in 1 ms at most: "at rest already"
_TRACKS_PATH_RAD = math.radians(0.5)  # sent goal this close to the plan: brake along it


@dataclass
class PathBrake:
    """Time-scale ``plan`` from ``t_stop`` to rest. ``goal(k)`` is the k-th cycle's goal."""

    plan: Trajectory
    t_stop: float
    decel: np.ndarray  # (N, 2) rad/s²
    jerk_time_s: float = 0.05

    def __post_init__(self) -> None:
        speed = self._path_speed(self.t_stop, self.t_stop + 1.0)
        accel = self._profile(speed)
        # the window the brake covers: its path length is about half its duration
        reach = 0.5 * accel.duration + 2 * self.jerk_time_s + 0.05
        speed = max(speed, self._path_speed(self.t_stop, self.t_stop + reach))
        self._traj = self._profile(speed)
        self.duration_s = float(self._traj.duration)

    def _path_speed(self, t0: float, t1: float) -> float:
        """max over DOF and [t0, t1] of |q̇| / decel (s): how hard the path is to stop."""
        t1 = min(t1, self.plan.end_s)
        if t1 <= t0:
            return 0.0
        times = np.linspace(t0, t1, max(3, int((t1 - t0) * 200) + 1))
        q = self.plan.sample(times)
        qdot = np.gradient(q, times, axis=0)
        return float((np.abs(qdot) / self.decel[None]).max())

    def _profile(self, path_speed: float) -> RuckigTrajectory:
        a = _MAX_PATH_ACCEL if path_speed <= 1.0 / _MAX_PATH_ACCEL else 1.0 / path_speed
        inp = InputParameter(1)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position = [self.t_stop]
        inp.current_velocity = [1.0]
        inp.current_acceleration = [0.0]
        inp.target_velocity = [0.0]
        inp.target_acceleration = [0.0]
        inp.max_velocity = [1.0]
        inp.max_acceleration = [a]
        inp.max_jerk = [a / self.jerk_time_s]
        traj = RuckigTrajectory(1)
        Ruckig(1).calculate(inp, traj)
        return traj

    def path_time(self, elapsed_s: float) -> float:
        """The plan time ``s`` the brake has reached ``elapsed_s`` after it began."""
        if elapsed_s >= self.duration_s:
            pos, _, _ = self._traj.at_time(self.duration_s)
        else:
            pos, _, _ = self._traj.at_time(max(elapsed_s, 0.0))
        return min(float(pos[0]), self.plan.end_s)

    def goal(self, elapsed_s: float) -> tuple[np.ndarray, bool]:
        """(goal (N, 2) rad, at rest) ``elapsed_s`` after the brake began."""
        return self.plan.sample(self.path_time(elapsed_s)), elapsed_s >= self.duration_s


@dataclass
class JointBrake:
    """Every DOF from ``position``/``velocity`` (N, 2) to rest, synchronised in time."""

    position: np.ndarray
    velocity: np.ndarray
    decel: np.ndarray  # (N, 2) rad/s²
    jerk_time_s: float = 0.05

    def __post_init__(self) -> None:
        shape = np.shape(self.position)
        self._shape = shape
        n = int(np.prod(shape))
        self._moving = bool(np.any(np.abs(self.velocity) > 1e-12))
        self.duration_s = 0.0
        if not self._moving:
            return
        inp = InputParameter(n)
        inp.control_interface = ControlInterface.Velocity
        inp.synchronization = Synchronization.Time
        inp.current_position = list(np.ravel(self.position))
        inp.current_velocity = list(np.ravel(self.velocity))
        inp.current_acceleration = [0.0] * n
        inp.target_velocity = [0.0] * n
        inp.target_acceleration = [0.0] * n
        decel = np.ravel(self.decel)
        inp.max_velocity = list(np.maximum(np.abs(np.ravel(self.velocity)), 1e-6) * 1.001)
        inp.max_acceleration = list(decel)
        inp.max_jerk = list(decel / self.jerk_time_s)
        self._traj = RuckigTrajectory(n)
        Ruckig(n).calculate(inp, self._traj)
        self.duration_s = float(self._traj.duration)

    def goal(self, elapsed_s: float) -> tuple[np.ndarray, bool]:
        if not self._moving:
            return np.array(self.position, dtype=float), True
        pos, _, _ = self._traj.at_time(min(max(elapsed_s, 0.0), self.duration_s))
        return np.reshape(np.array(pos), self._shape), elapsed_s >= self.duration_s


def brake_for(plan: Trajectory, t: float, sent: np.ndarray, velocity: np.ndarray,
              decel: np.ndarray, jerk_time_s: float = 0.05,
              joint_decel: np.ndarray | None = None) -> PathBrake | JointBrake:
    """The brake from cycle time ``t``: along ``plan`` where the sent goal ``sent`` (N, 2) is
    on it, else in joint space from ``sent`` moving at ``velocity`` (N, 2) rad/s, at
    ``joint_decel`` (default ``decel``)."""
    if plan.start_s <= t <= plan.end_s:
        on_path = np.abs(plan.sample(t) - sent).max() <= _TRACKS_PATH_RAD
        if on_path:
            return PathBrake(plan, t, decel, jerk_time_s)
    return JointBrake(sent, velocity, decel if joint_decel is None else joint_decel,
                      jerk_time_s)
