"""Time scalings and durations within the velocity and acceleration limits."""

import math

import numpy as np
import pytest

from trunkbot.config import load_config
from trunkbot.motion import timing


@pytest.mark.parametrize("name", timing.SCALINGS)
def test_profiles_go_from_0_to_1_and_their_derivatives_are_consistent(name):
    f = timing.profile(name)
    tau = np.linspace(0, 1, 20001)
    s, ds, dds = f(tau)
    assert s[0] == pytest.approx(0) and s[-1] == pytest.approx(1)
    assert np.all(np.diff(s) >= -1e-12)
    assert np.allclose(np.gradient(s, tau)[5:-5], ds[5:-5], atol=2e-3)
    inner = slice(50, -50)
    if name != "trapezoid":  # the trapezoid's acceleration jumps: compare away from jumps
        assert np.allclose(np.gradient(ds, tau)[inner], dds[inner], atol=2e-2)


def test_start_and_end_speeds():
    for name in ("min-jerk", "trapezoid"):
        _, ds, _ = timing.profile(name)(np.array([0.0, 1.0]))
        assert ds.tolist() == [0.0, 0.0]  # at rest at both scene changes
    _, ds, dds = timing.thesis_scaling(np.array([0.0, 1.0]))
    assert ds.tolist() == [0.0, 2.0]  # the thesis: from rest, fastest at the end
    # peak values known in closed form: min-jerk 15/8 and 10/sqrt(3); trapezoid 4/3, 16/3
    tau = np.linspace(0, 1, 100001)
    _, ds, dds = timing.min_jerk(tau)
    assert ds.max() == pytest.approx(15 / 8, abs=1e-6)
    assert np.abs(dds).max() == pytest.approx(10 / math.sqrt(3), abs=1e-4)
    _, ds, dds = timing.trapezoid(tau)
    assert ds.max() == pytest.approx(4 / 3) and np.abs(dds).max() == pytest.approx(16 / 3)


def one_joint_path(delta):
    def path(s):
        a = np.zeros((np.size(s), 1, 2))
        a[:, 0, 0] = delta * np.asarray(s)
        return a
    return path


def test_duration_of_a_straight_move_matches_the_closed_form():
    # one servo moving 1 rad: min-jerk needs T >= 15/8 * 1 / v and T >= sqrt(10/sqrt(3) / a)
    lim = timing.JointLimits(np.full((1, 2), 2.0), np.full((1, 2), 4.0))
    dur = timing.scene_duration(one_joint_path(1.0), lim, "min-jerk")
    by_speed = 15 / 8 / (2.0 * timing.LIMIT_MARGIN)
    by_accel = math.sqrt(10 / math.sqrt(3) / (4.0 * timing.LIMIT_MARGIN))
    assert dur == pytest.approx(max(by_speed, by_accel), rel=1e-3)
    lim_slow = timing.JointLimits(np.full((1, 2), 0.5), np.full((1, 2), 40.0))
    dur2 = timing.scene_duration(one_joint_path(1.0), lim_slow, "min-jerk")
    assert dur2 == pytest.approx(15 / 8 / (0.5 * timing.LIMIT_MARGIN), rel=1e-3)


@pytest.mark.parametrize("name", timing.SCALINGS)
def test_timed_scene_stays_within_the_limits(name):
    lim = timing.JointLimits(np.full((1, 2), 1.5), np.full((1, 2), 3.0))
    tr = timing.time_scene(one_joint_path(1.2), lim, "x", rate_hz=500, scaling=name)
    v = np.abs(tr.velocities())
    assert v.max() <= 1.5
    acc = np.abs(tr.accelerations())
    if name != "thesis":  # the thesis stops dead at the end: its stop is not bounded
        assert acc.max() <= 3.0 * 1.01
        assert v[0].max() < 0.05 and v[-1].max() < 0.05


def test_default_limits_come_from_the_servo_models():
    cfg = load_config()
    lim = timing.joint_limits(cfg)
    # XM540-W270 at the root: 30 rpm no-load at 12 V, XL330-M288 (joint 19 head): 103 rpm at
    # 5 V (e-manual); the shipped trunk plans at motion_limits.velocity_fraction of each
    f = cfg.motion_limits.velocity_fraction
    assert f == 0.3
    assert lim.velocity[0, 0] == pytest.approx(f * 30 * 2 * math.pi / 60)
    assert lim.velocity[-1, 0] == pytest.approx(f * 103 * 2 * math.pi / 60)
    # and that speed is reached from rest in 0.4 s
    assert lim.acceleration[0, 0] == pytest.approx(f * 30 * 2 * math.pi / 60 / 0.4)
    assert lim.acceleration[-1, 0] == pytest.approx(f * 103 * 2 * math.pi / 60 / 0.4)
