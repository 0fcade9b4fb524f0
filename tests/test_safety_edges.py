"""The last stage before the bus and the brake at their edges: motions that run into a limit at
a legal speed, a servo that sagged beyond its limit while limp, requests exactly at the
limits, a plan that speeds up just after the stop. Fast and deterministic (no bus); part of
the mutation-testing selection (benchmarks/results/mutation.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trunkbot
from trunkbot.brake import PathBrake, brake_for
from trunkbot.hardware.joint_map import JointMap
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.safety import SafetyStage

CFG = trunkbot.load("trunkbot/data/prototype8.yaml").config
N = CFG.n_joints
JM = JointMap.from_config(CFG)
LIM = JM.limits_rad  # (N, 2, 2)
DT = 0.01
VMAX = np.full((N, 2), 2.0)  # rad/s
AMAX = np.full((N, 2), 8.0)  # rad/s²


def sent_by(s: SafetyStage, goals: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """The unrounded goals (T + 1, N, 2) the stage sends, its state before the first."""
    out = [s.previous.copy() if start is None else start]
    for k, g in enumerate(goals):
        s.limit(g, DT, k * DT)
        out.append(s.previous.copy())
    return np.array(out)


def assert_within_speed_and_acceleration(q: np.ndarray) -> None:
    v = np.diff(q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    assert np.abs(v).max() <= 2.0 * (1 + 1e-9) + 1e-9
    assert np.abs(a).max() <= 8.0 * (1 + 1e-6) + 1e-6


def stage() -> SafetyStage:
    s = SafetyStage(JM, VMAX, AMAX)
    s.reset(np.zeros((N, 2)))
    return s


@pytest.mark.parametrize(("j", "axis", "end"), [(0, 0, 1), (3, 1, 0), (5, 0, 0), (6, 1, 1)])
def test_a_motion_running_through_a_limit_at_a_legal_speed_slows_down_before_it(j, axis, end):
    """A recording that runs on past a joint limit at 1.5 rad/s: the stage must start braking
    before the limit, not run into it at full speed (a stop within one cycle)."""
    limit = LIM[j, axis, end]
    direction = 1.0 if end else -1.0
    t = np.arange(400) * DT
    goals = np.zeros((400, N, 2))
    # from rest at 3 rad/s² to 1.5 rad/s, then on to 5.6 rad: far beyond either limit
    goals[:, j, axis] = direction * np.where(t < 0.5, 1.5 * t * t, 0.375 + 1.5 * (t - 0.5))
    s = stage()
    q = sent_by(s, goals)
    assert (q >= LIM[None, ..., 0] - 1e-12).all() and (q <= LIM[None, ..., 1] + 1e-12).all()
    assert_within_speed_and_acceleration(q)
    assert q[-1, j, axis] == pytest.approx(limit, abs=1e-9)  # and it gets there
    # ahead of the limit the motion was followed exactly (a legal request is not altered)
    before = np.flatnonzero(np.abs(goals[:, j, axis]) < abs(limit) - 0.5)
    assert np.abs(q[1:][before, j, axis] - goals[before, j, axis]).max() < 1e-12
    assert s.counts.position_clamps > 0 and s.counts.speed_clamps == 0


@pytest.mark.parametrize("end", [0, 1])
def test_a_servo_that_sagged_beyond_its_limit_restarts_at_rest_from_the_limit(end):
    """After a reboot the servo holds where it sagged to, which may be past a joint limit:
    the next goals start from the limit at rest, never dash off at full speed."""
    s = stage()
    goal = np.zeros((N, 2))
    goal[2, 1] = 0.5 * LIM[2, 1, end]  # halfway to the limit, and held there
    for _ in range(200):
        s.limit(goal, DT)
    sag = s.previous.copy()
    sag[2, 1] = LIM[2, 1, end] + (0.3 if end else -0.3)
    s.resync(sag, [int(JM.ids[5])])  # servo 6 = joint 2 pitch
    assert s.previous[2, 1] == pytest.approx(LIM[2, 1, end])
    assert s.velocity[2, 1] == 0.0
    q = sent_by(s, np.repeat(goal[None], 300, axis=0))
    assert_within_speed_and_acceleration(np.concatenate([q[:1], q]))  # from rest
    assert (q >= LIM[None, ..., 0] - 1e-12).all() and (q <= LIM[None, ..., 1] + 1e-12).all()
    assert q[-1, 2, 1] == pytest.approx(goal[2, 1], abs=1e-9)


def test_a_violation_without_a_time_is_reported_at_t_0():
    s = stage()
    goal = np.zeros((N, 2))
    goal[1, 0] = LIM[1, 0, 1] + 0.2
    s.limit(goal, DT)
    assert " at t=0.00 s: " in s.counts.first_violation


def trapezoid(t: np.ndarray, a: float, v: float, cruise_s: float) -> np.ndarray:
    """A rest-to-rest move: ``a`` rad/s² up to ``v`` rad/s, ``cruise_s`` at it, ``a`` down."""
    ta = v / a
    up = np.clip(t, 0.0, ta)
    cruise = np.clip(t - ta, 0.0, cruise_s)
    down = np.clip(t - ta - cruise_s, 0.0, ta)
    return 0.5 * a * up ** 2 + v * cruise + v * down - 0.5 * a * down ** 2


def test_a_request_exactly_at_the_speed_and_acceleration_limits_is_no_violation():
    """A planner's output that uses the limits to the full must not be reported as clamped:
    8 rad/s² from rest up to 2 rad/s, 0.1 s at 2 rad/s, 8 rad/s² back to rest."""
    t = np.arange(100) * DT
    goals = np.zeros((100, N, 2))
    goals[:, 1, 0] = trapezoid(t, 8.0, 2.0, 0.1)  # 0 .. 0.7 rad
    s = stage()
    q = sent_by(s, goals)
    assert s.counts.speed_clamps == s.counts.acceleration_clamps == 0
    assert s.counts.position_clamps == 0 and s.counts.first_dynamics_violation is None
    assert np.abs(q[1:, 1, 0] - goals[:, 1, 0]).max() < 1e-12  # followed exactly


@pytest.mark.parametrize("factor", [1.01, 1.5, 1.99])
def test_a_request_faster_than_the_speed_limit_is_counted(factor):
    t = np.arange(100) * DT
    goals = np.zeros((100, N, 2))
    goals[:, 6, 1] = -trapezoid(t, 100.0, 2.0 * factor, 0.1)  # no more than 0.7 rad
    s = SafetyStage(JM, VMAX, np.full((N, 2), 100.0))  # only the speed is too high
    s.reset(np.zeros((N, 2)))
    q = sent_by(s, goals)
    assert s.counts.speed_clamps > 0 and s.counts.acceleration_clamps == 0
    assert s.counts.position_clamps == 0
    assert s.counts.first_dynamics_violation.startswith("joint 6 pitch at t=")
    assert np.abs(np.diff(q[:, 6, 1])).max() / DT <= 2.0 * (1 + 1e-9) + 1e-9


@pytest.mark.parametrize("factor", [1.01, 1.5])
def test_a_request_accelerating_beyond_the_limit_is_counted(factor):
    t = np.arange(60) * DT
    goals = np.zeros((60, N, 2))
    goals[:, 0, 1] = trapezoid(t, 8.0 * factor, 1.0, 0.1)  # 1 rad/s: within the speed limit
    s = stage()
    sent_by(s, goals)
    assert s.counts.acceleration_clamps > 0 and s.counts.speed_clamps == 0
    assert s.counts.position_clamps == 0


# -- the brake's look-ahead ----------------------------------------------------------------


def speeding_up(v0: float = 0.6, v1: float = 3.0, at: float = 1.0, accel: float = 8.0
                ) -> Trajectory:
    """Joint 2 head at ``v0`` rad/s until ``at`` s, then speeding up at ``accel`` to ``v1``."""
    t = np.linspace(0.0, 4.0, 8001)
    v = np.clip(v0 + accel * (t - at), v0, v1)
    q = np.zeros((t.size, N, 2))
    q[:, 2, 0] = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * np.diff(t))])
    return Trajectory(t, q, (Phase("faster", 0.0, 4.0),))


def brake_deceleration(plan: Trajectory, b: PathBrake) -> float:
    """The largest |q'(s) s''| (rad/s²) along the brake: the deceleration it adds to the
    plan's own (finite differences on the brake's plan time s and on the plan)."""
    h = 0.002
    s = np.array([b.path_time(x) for x in np.arange(0.0, b.duration_s + h, h)])
    sdd = np.gradient(np.gradient(s, h), h)
    e = 1e-4
    qp = (plan.sample(np.minimum(s + e, plan.end_s)) - plan.sample(np.maximum(s - e, 0.0))) / (
        2 * e)
    return float(np.abs(qp * sdd[:, None, None]).max())


@pytest.mark.parametrize("t_stop", [0.8, 1.0, 1.1])
def test_a_stop_just_before_the_plan_speeds_up_brakes_within_the_deceleration(t_stop):
    """Ctrl-C while the plan is slow but about to speed up: the brake covers some of the
    faster part, and must be gentle enough for it too."""
    plan = speeding_up()
    decel = np.full((N, 2), 2.0)
    b = brake_for(plan, t_stop, plan.sample(t_stop), np.zeros((N, 2)), decel)
    assert isinstance(b, PathBrake)
    assert brake_deceleration(plan, b) <= 2.0 * 1.01
    assert b.goal(b.duration_s)[1] and not b.goal(0.5 * b.duration_s)[1]


def test_the_brakes_default_jerk_time_is_50_ms():
    plan = speeding_up(v0=0.6, v1=0.6)
    decel = np.full((N, 2), 2.0)
    b = brake_for(plan, 1.0, plan.sample(1.0), np.zeros((N, 2)), decel)
    # from 0.6 rad/s at 2 rad/s² (path: ṡ from 1 at 1/0.3 s⁻²): 0.3 s, plus the 50 ms ramp
    assert b.duration_s == pytest.approx(0.3 + 0.05, abs=0.005)


def test_a_stop_in_the_plans_last_cycle_is_at_rest_at_once():
    plan = speeding_up(v0=0.6, v1=0.6)
    b = brake_for(plan, plan.end_s, plan.sample(plan.end_s), np.zeros((N, 2)),
                  np.full((N, 2), 2.0))
    assert b.duration_s < 0.02  # within two cycles: the path is over, there is nothing to slow
    goal, at_rest = b.goal(0.02)
    assert at_rest and np.array_equal(goal, plan.sample(plan.end_s))


def test_off_the_path_the_brake_takes_the_jerk_time_it_is_given():
    plan = speeding_up(v0=0.6, v1=0.6)
    off = plan.sample(1.0) + math.radians(3.0)  # not on the plan: the joint brake
    v = np.zeros((N, 2))
    v[2, 0] = 0.6
    decel = np.full((N, 2), 2.0)
    quick = brake_for(plan, 1.0, off, v, decel, jerk_time_s=0.05)
    gentle = brake_for(plan, 1.0, off, v, decel, jerk_time_s=0.4)
    # 0.6 rad/s at 2 rad/s²: 0.3 s, plus about the ramp time
    assert quick.duration_s == pytest.approx(0.35, abs=0.01)
    assert gentle.duration_s > quick.duration_s + 0.2
