"""The last stage before the bus, the brake and the control loop, fast: the stage on its own
(hypothesis), and the loop over the real SDK on the emulated chain through an in-process port
(no pty, no thread, virtual time), so that this file runs in seconds. It is also the test
selection for mutation testing (benchmarks/results/mutation.md).
"""

from __future__ import annotations

import contextlib
import math
import signal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import trunkbot
from trunkbot.brake import JointBrake, PathBrake, brake_for
from trunkbot.controller import (
    Controller,
    ControllerSettings,
    StopRequest,
    ease_in,
    stop_on_signals,
)
from trunkbot.errors import BusError
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.hardware.ticks import RAD_PER_TICK
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.safety import SafetyStage, no_load_speed_rad_s, stage_limits
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.faults import parse_fault_spec
from trunkbot.sim.ports import InProcessPort

CFG = trunkbot.load("trunkbot/data/prototype8.yaml").config
N = CFG.n_joints
JM = JointMap.from_config(CFG)
LIM = JM.limits_rad  # (N, 2, 2)
DT = 0.01
VMAX = np.full((N, 2), 2.0)  # rad/s
AMAX = np.full((N, 2), 8.0)  # rad/s²


def stage(accel: bool = True) -> SafetyStage:
    s = SafetyStage(JM, VMAX, AMAX if accel else None)
    s.reset(np.zeros((N, 2)))
    return s


def play(s: SafetyStage, goals: np.ndarray) -> np.ndarray:
    """The unrounded goals the stage sends for each request (T, N, 2)."""
    out = []
    for k, g in enumerate(goals):
        s.limit(g, DT, k * DT)
        out.append(s.previous)
    return np.array(out)


requests = st.lists(
    st.tuples(st.integers(0, N - 1), st.integers(0, 1),
              st.floats(-3.0, 3.0, allow_nan=False), st.integers(1, 40)),
    min_size=1, max_size=6)


def schedule(steps) -> np.ndarray:
    """Piecewise-constant requests: each step moves one DOF to an angle (rad, may be beyond
    the limits) and holds it for a number of cycles; then 150 cycles of rest."""
    goal = np.zeros((N, 2))
    out = []
    for j, axis, angle, cycles in steps:
        goal = goal.copy()
        goal[j, axis] = angle
        out += [goal] * cycles
    return np.array(out + [goal] * 150)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(requests)
def test_whatever_is_asked_the_sent_goals_keep_every_limit(steps):
    sent = play(stage(), schedule(steps))
    assert (sent >= LIM[None, ..., 0] - 1e-12).all() and (sent <= LIM[None, ..., 1] + 1e-12).all()
    v = np.diff(np.concatenate([np.zeros((1, N, 2)), sent]), axis=0) / DT
    assert (np.abs(v) <= VMAX[None] * (1 + 1e-9) + 1e-9).all()
    a = np.diff(np.concatenate([np.zeros((1, N, 2)), v]), axis=0) / DT
    assert (np.abs(a) <= AMAX[None] * (1 + 1e-6) + 1e-6).all()
    # and it gets there: the last request (clipped to the limits) is reached at rest
    final = np.clip(schedule(steps)[-1], LIM[..., 0], LIM[..., 1])
    assert np.abs(sent[-1] - final).max() < 1e-6
    assert np.abs(v[-1]).max() < 1e-6


def test_a_request_within_the_limits_is_followed_exactly():
    t = np.arange(200) * DT
    goals = np.zeros((200, N, 2))
    goals[:, 2, 0] = 0.3 * (1 - np.cos(2 * np.pi * t / 2.0)) / 2  # gentle: 0.47 rad/s, 1.5 rad/s²
    s = stage()
    sent = play(s, goals)
    assert np.abs(sent - goals).max() < 1e-12
    assert s.counts.speed_clamps == s.counts.acceleration_clamps == 0
    assert s.counts.position_clamps == 0 and s.counts.first_violation is None


def test_the_ticks_sent_are_the_rounded_goal_and_the_safe_angles_match_them():
    s = stage()
    goal = np.zeros((N, 2))
    goal[0, 0] = 0.01
    safe, ticks = s.limit(goal, DT)
    assert (ticks == JM.to_ticks(s.previous)).all()
    assert np.allclose(safe, JM.to_angles(ticks))


def test_a_jump_is_counted_and_becomes_a_ramp_that_stops_on_the_target():
    goals = np.zeros((300, N, 2))
    goals[1:, 0, 0] = 1.0
    s = stage()
    sent = play(s, goals)
    assert s.counts.speed_clamps == 1 and s.counts.acceleration_clamps >= 1
    assert "joint 0 head at t=0.01 s" in s.counts.first_dynamics_violation
    assert "°/s asked, limit 115°/s" in s.counts.first_dynamics_violation
    v = np.diff(sent[:, 0, 0]) / DT
    assert v.max() == pytest.approx(2.0)  # cruises at the speed limit
    assert sent[-1, 0, 0] == pytest.approx(1.0, abs=1e-9)
    assert sent[:, 0, 0].max() <= 1.0 + 1e-9  # never beyond the target
    assert s.counts.position_clamps == 0


def test_an_acceleration_only_violation_is_named():
    goals = np.zeros((50, N, 2))
    goals[:, 1, 1] = np.where(np.arange(50) >= 10, (np.arange(50) - 9) * 0.015, 0.0)  # 1.5 rad/s
    s = stage()
    play(s, goals)
    assert s.counts.speed_clamps == 0 and s.counts.acceleration_clamps == 1
    assert s.counts.first_dynamics_violation == (
        "joint 1 pitch at t=0.10 s: 8594°/s² asked, limit 458°/s²")


def test_without_an_acceleration_limit_only_the_speed_is_held():
    goals = np.zeros((3, N, 2))
    goals[1:, 0, 0] = 1.0
    sent = play(stage(accel=False), goals)
    assert sent[1, 0, 0] == pytest.approx(2.0 * DT) and sent[2, 0, 0] == pytest.approx(4 * DT)


def test_near_a_limit_the_stage_brakes_in_time_instead_of_hitting_it():
    hi = LIM[0, 0, 1]
    goals = np.zeros((400, N, 2))
    goals[:, 0, 0] = 5.0  # far beyond the limit
    sent = play(stage(), goals)
    v = np.diff(sent[:, 0, 0]) / DT
    assert sent[:, 0, 0].max() <= hi + 1e-12
    assert sent[-1, 0, 0] == pytest.approx(hi)
    assert (np.abs(np.diff(v)) / DT <= 8.0 * (1 + 1e-6)).all()  # no slam into the stop


def test_a_position_violation_is_counted_judged_as_asked():
    s = stage()
    goal = np.zeros((N, 2))
    goal[3, 1] = LIM[3, 1, 1] + math.radians(10)
    s.limit(goal, DT, 1.5)
    assert s.counts.position_clamps == 1
    assert math.degrees(s.counts.worst_position_excess_rad) == pytest.approx(10, abs=1e-6)
    assert s.counts.first_violation.startswith("joint 3 pitch at t=1.50 s: goal ")
    assert s.counts.first_violation.endswith("beyond the limit by 10.0°")


def test_a_non_finite_goal_holds_the_previous_request():
    s = stage()
    goal = np.zeros((N, 2))
    goal[0, 0] = 0.5
    for _ in range(400):
        s.limit(goal, DT)
    bad = goal.copy()
    bad[4, 0] = np.nan
    safe, _ = s.limit(bad, DT, 4.0)
    assert np.isfinite(safe).all() and safe[0, 0] == pytest.approx(0.5, abs=RAD_PER_TICK)
    assert s.counts.first_violation == "non-finite goal at t=4.00 s (held the previous goal)"
    assert s.counts.position_clamps == 1


def test_resync_restarts_a_servo_from_where_it_holds_at_rest():
    s = stage()
    goal = np.zeros((N, 2))
    goal[2, 1] = 1.0
    for _ in range(30):
        s.limit(goal, DT)
    sag = s.previous.copy()
    sag[2, 1] = 0.1
    s.resync(sag, [int(JM.ids[5])])  # servo 6 = joint 2 pitch
    assert s.previous[2, 1] == 0.1 and s.velocity[2, 1] == 0.0
    s.limit(goal, DT)
    assert s.previous[2, 1] - 0.1 <= 8.0 * DT * DT + 1e-12  # from rest, not a jump
    fresh = SafetyStage(JM, VMAX, AMAX)
    fresh.resync(sag, [1])  # never started: the pose becomes the start
    assert np.array_equal(fresh.previous, np.clip(sag, LIM[..., 0], LIM[..., 1]))


def test_the_stage_caps_the_speed_at_each_servos_no_load_speed():
    import dataclasses

    fast = dataclasses.replace(CFG, motion_limits=dataclasses.replace(
        CFG.motion_limits, velocity_dps=100000.0))
    speed, accel = stage_limits(fast)
    for s in fast.servos:
        col = 0 if s.role == "head" else 1
        assert speed[s.joint, col] == pytest.approx(no_load_speed_rad_s(s.model))
    assert no_load_speed_rad_s("XM430-W350") == pytest.approx(46 * 2 * math.pi / 60)
    slow, _ = stage_limits(CFG)
    assert (slow < speed).all() and (accel > 0).all()


# -- the brake -----------------------------------------------------------------------------


def cruise(duration: float = 4.0) -> Trajectory:
    t = np.linspace(0, duration, int(duration * 100) + 1)
    q = np.zeros((t.size, N, 2))
    q[:, :, 0] = 0.4 * t[:, None] / duration * np.linspace(1.0, 0.3, N)[None]
    return Trajectory(t, q, (Phase("cruise", 0.0, duration),))


def test_the_path_brake_follows_the_plan_and_stops_every_joint_together():
    plan = cruise()
    b = PathBrake(plan, 1.0, np.full((N, 2), 2.0), jerk_time_s=0.05)
    s = np.array([b.path_time(k * DT) for k in range(int(b.duration_s / DT) + 5)])
    assert s[0] == pytest.approx(1.0) and (np.diff(s) >= -1e-12).all()
    assert b.goal(b.duration_s + 1.0)[1] and not b.goal(0.0)[1]
    # the plan's speed is 0.1 rad/s at most: stopping it at 2 rad/s² takes 0.05 s + the
    # jerk ramp, covering less than 0.01 s of plan time; along the path, so every joint
    # stops at the same instant
    assert 0.05 < b.duration_s < 0.2 and s[-1] - 1.0 < 0.1
    goal, _ = b.goal(0.05)
    assert np.allclose(goal, plan.sample(b.path_time(0.05)))
    # jerk-limited: path deceleration builds up, never a step
    sdd = np.diff(s, 2) / DT ** 2
    assert abs(sdd[0]) < abs(sdd).max()


def test_a_plan_at_rest_brakes_at_once():
    still = Trajectory.hold(np.zeros((N, 2)), 2.0)
    b = PathBrake(still, 1.0, np.full((N, 2), 2.0))
    assert b.duration_s < 0.05 and b.path_time(1.0) - 1.0 < 0.01


def test_off_the_path_the_joint_brake_is_used_and_synchronised():
    plan = cruise()
    off = plan.sample(1.0) + math.radians(3)
    v = np.zeros((N, 2))
    v[0, 0], v[5, 1] = 1.0, -0.2
    b = brake_for(plan, 1.0, off, v, np.full((N, 2), 2.0))
    assert isinstance(b, JointBrake)
    # both moving DOF stop at the same time (time-synchronised)
    t = np.arange(0, b.duration_s + DT, DT)
    q = np.array([b.goal(x)[0] for x in t])
    moving = np.abs(np.diff(q, axis=0)) > 1e-9
    assert np.flatnonzero(moving[:, 0, 0]).max() == np.flatnonzero(moving[:, 5, 1]).max()
    assert b.goal(b.duration_s + 1)[1]
    assert isinstance(brake_for(plan, 1.0, plan.sample(1.0), v, np.full((N, 2), 2.0)),
                      PathBrake)
    assert isinstance(brake_for(plan, 9.0, plan.sample(4.0), v, np.full((N, 2), 2.0)),
                      JointBrake)  # after the plan's end there is no path
    resting = JointBrake(off, np.zeros((N, 2)), np.full((N, 2), 2.0))
    goal, rest = resting.goal(0.3)
    assert rest and np.array_equal(goal, off) and resting.duration_s == 0.0


# -- the loop, on the emulated chain through an in-process port ---------------------------


@contextlib.contextmanager
def emulated(faults: str | None = None, start: np.ndarray | None = None):
    clock = VirtualClock()
    chain = emulated_chain(CFG, clock, faults=parse_fault_spec(faults) if faults else None,
                           start_angles=start)
    bus = DynamixelBus.from_config(CFG, port=InProcessPort(chain))
    bus.open()
    bus.verify_chain()
    bus.configure()
    bus.torque_on_safely()
    try:
        yield bus, chain, clock
    finally:
        bus.close()


def move(duration: float = 1.5, deg: float = 30.0) -> Trajectory:
    t = np.linspace(0.0, duration, int(duration * 100) + 1)
    s = t / duration
    s = s * s * s * (10 - 15 * s + 6 * s * s)
    end = np.zeros((N, 2))
    end[:, 0] = math.radians(deg)
    end[2, 1] = math.radians(-deg / 2)
    return Trajectory(t, s[:, None, None] * end[None], (Phase("move", 0.0, duration),))


def ctl(bus, clock, **kw) -> Controller:
    speed, accel = stage_limits(CFG)
    return Controller(bus, JM, clock, speed, accel, ControllerSettings(**kw))


def goals_of(chain) -> np.ndarray:
    """Every goal each servo received, (servos, writes) ticks."""
    return np.array([[g for _, g in chain.received_goals[int(i)]] for i in JM.ids])


def held(chain) -> tuple[np.ndarray, np.ndarray, bool]:
    """Goal, present, torque 0.1 s after the run: within the Bus Watchdog (200 ms), which
    would otherwise make every goal the present position by itself."""
    chain.clock.advance(0.1)
    chain.update()
    servos = [chain.servo(int(i)) for i in JM.ids]
    return (np.array([s.get("Goal Position") for s in servos]),
            np.array([s.get("Present Position") for s in servos]),
            all(s.torque_on for s in servos))


def within_limits_on_the_emulator(chain) -> None:
    speed, accel = stage_limits(CFG)
    g = goals_of(chain).astype(float)
    lo, hi = JM.limits_ticks[:, 0:1], JM.limits_ticks[:, 1:2]
    assert (g >= lo).all() and (g <= hi).all()
    per_tick = 1 / RAD_PER_TICK
    assert (np.abs(np.diff(g)) <= speed.reshape(-1, 1) * DT * per_tick + 1).all()
    assert (np.abs(np.diff(g, 2)) <= accel.reshape(-1, 1) * DT * DT * per_tick + 2).all()


def test_a_run_eases_in_plays_and_ends_where_the_motion_ends():
    start = np.zeros((N, 2))
    start[1, 0] = math.radians(13)  # the trunk does not start where the motion does
    with emulated(start=start) as (bus, chain, clock):
        report = ctl(bus, clock).run(move())
        goal, present, torque = held(chain)
    assert report.completed and report.stopped is None and not report.interrupted
    assert report.ease_in_s > 0.1 and report.telemetry.phase[0] == "ease-in"
    assert report.telemetry.phase[-1] == "move"
    assert report.loop.cycles == len(report.telemetry.t_s) > 150
    assert torque and np.abs(JM.to_angles(goal) - move().angles[-1]).max() < RAD_PER_TICK
    assert np.abs(goal - present).max() <= 2
    within_limits_on_the_emulator(chain)
    assert report.safety.position_clamps == report.safety.speed_clamps == 0


def test_ease_in_respects_speed_and_acceleration():
    e = ease_in(np.zeros((N, 2)), np.full((N, 2), 0.02), 0.35, 100.0, accel_rad_s2=1.0)
    v = np.diff(e.angles, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    assert np.abs(v).max() <= 0.35 and np.abs(a).max() <= 1.0 * 1.02
    assert ease_in(np.zeros((N, 2)), np.full((N, 2), 1e-5), 0.35, 100.0).duration_s == 0.0
    far = ease_in(np.zeros((N, 2)), np.full((N, 2), 1.0), 0.35, 100.0)
    assert far.duration_s == pytest.approx(1.875 / 0.35, rel=1e-9)


def test_a_stop_request_brakes_along_the_path_and_holds():
    with emulated() as (bus, chain, clock):
        c = ctl(bus, clock)
        c.on_cycle = lambda t, q, ph: c.stop.set("test stop") if t >= 0.7 else None
        report = c.run(move())
        goal, present, torque = held(chain)
        sent = goals_of(chain)[:, -1]
    assert report.interrupted and report.stopped == "test stop" and not report.completed
    phases = report.telemetry.phase
    assert "stopping" in phases and phases[-1] == "stopping"
    assert report.telemetry.t_s[-1] < 1.2
    assert torque and (goal == sent).all() and np.abs(goal - present).max() <= 2
    within_limits_on_the_emulator(chain)
    # along the path: the last pose is a pose of the plan (a little beyond t = 0.7 s)
    final = report.telemetry.goal[-1]
    times = np.linspace(0.7, 1.5, 801)
    err = np.abs(move().sample(times) - final[None]).max(axis=(1, 2))
    assert err.min() < 2 * RAD_PER_TICK


def test_a_stop_before_the_first_goal_holds_at_once():
    with emulated() as (bus, _, clock):
        c = ctl(bus, clock)
        c.stop.set("interrupted by Ctrl-C")
        report = c.run(move())
    assert report.interrupted and report.stopped == "interrupted by Ctrl-C"
    assert report.telemetry.t_s.size <= 2


def test_a_stall_holds_at_the_present_pose_and_names_the_servo():
    with emulated() as (bus, chain, clock):
        chain.servo(3).set("Profile Velocity", 1)  # joint 1 head crawls
        report = ctl(bus, clock).run(move(deg=50.0))
        goal, present, torque = held(chain)
    assert report.stopped.startswith("servo 3 (joint 1 head): tracking error ")
    assert "for 0.3 s at t=" in report.stopped and "a stall or a collision" in report.stopped
    assert torque and abs(int(goal[2]) - int(present[2])) <= 2


def test_a_hardware_error_brakes_and_names_the_servo():
    with emulated("overload:4@0.6") as (bus, chain, clock):
        report = ctl(bus, clock).run(move())
        goal, _, _ = held(chain)
        sent = goals_of(chain)[:, -1]
    assert report.stopped.startswith("servo 4 (joint 1 pitch)") and report.fault is not None
    assert report.telemetry.phase[-1] == "stopping" and not report.interrupted
    assert (np.delete(goal, 3) == np.delete(sent, 3)).all()


def test_a_loss_longer_than_the_timeout_brakes_blind_and_says_what_failed():
    with emulated("drop-rate:1.0@0.6") as (bus, chain, clock):
        report = ctl(bus, clock).run(move())
        goal, _, torque = held(chain)
        sent = goals_of(chain)[:, -1]
    assert report.stopped.startswith("communication lost for more than 0.25 s: ")
    assert "no servo answers" in report.stopped
    assert report.telemetry.phase[-1] == "stopping"
    assert torque and (goal == sent).all()
    within_limits_on_the_emulator(chain)


def test_a_short_loss_is_ridden_out_and_a_replugged_servo_holds_again():
    with emulated() as (bus, chain, clock):
        t0 = clock.now()  # after bring-up
        plan = parse_fault_spec(f"unplug:5@{t0 + 0.6}")
        parse_fault_spec(f"replug:5@{t0 + 0.7}", plan)
        chain.faults.scheduled.extend(plan.scheduled)
        report = ctl(bus, clock).run(move())
        _, _, torque = held(chain)
    assert report.completed, report.stopped
    assert torque and any("servo 5" in w and "came back" in w for w in bus.warnings)


class SlowBus:
    """The real bus, with each read made ``delay`` s slower on the virtual clock."""

    def __init__(self, bus, clock, delay: float, fail: bool = False) -> None:
        self.bus, self.clock, self.delay, self.fail = bus, clock, delay, fail
        self.calls = 0

    def __getattr__(self, name):
        return getattr(self.bus, name)

    def read_present(self, diagnose: bool = True):
        self.calls += 1
        if self.calls > 60:
            self.clock.advance(self.delay)
            if self.fail:
                raise BusError("no reply")
        return self.bus.read_present(diagnose)


def test_a_gap_longer_than_the_watchdog_is_blamed_on_what_took_the_time():
    with emulated() as (bus, _, clock):
        report = Controller(SlowBus(bus, clock, 0.3), JM, clock, *stage_limits(CFG),
                            ControllerSettings(watchdog_s=0.2)).run(move())
    assert "Bus Watchdog (0.20 s)" in report.stopped and "the bus was slow" in report.stopped
    assert "too busy" not in report.stopped
    with emulated() as (bus, _, clock):
        c = Controller(bus, JM, clock, *stage_limits(CFG), ControllerSettings(watchdog_s=0.2))
        c.on_cycle = lambda t, q, ph: clock.advance(0.3) if 0.6 <= t < 0.605 else None
        report = c.run(move())
    assert "too busy" in report.stopped and "for 0.3" in report.stopped


def test_a_second_sigint_soon_after_the_first_is_the_same_ctrl_c():
    stop = StopRequest()
    before = signal.getsignal(signal.SIGINT)  # SIG_IGN in a background job
    with stop_on_signals(stop):
        signal.raise_signal(signal.SIGINT)
        assert stop.reason == "interrupted by Ctrl-C" and stop.set_at is not None
        first = stop.set_at
        signal.raise_signal(signal.SIGINT)  # at once: the same
        assert stop.set_at == first
        stop.set_at = first - 0.6
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGTERM)
        assert stop.reason == "terminated (SIGTERM)"
    assert signal.getsignal(signal.SIGINT) is before


def test_write_goals_sends_every_goal_clipped_to_the_limits():
    with emulated() as (bus, chain, _):
        ticks = JM.to_ticks(np.zeros((N, 2)))
        ticks[0] = 99999  # beyond any limit: clipped, counted
        ticks[1] += 7
        before = bus.stats.writes
        bus.write_goals(ticks)
        got = np.array([chain.received_goals[int(i)][-1][1] for i in JM.ids])
        assert got[0] == JM.limits_ticks[0, 1] and got[1] == ticks[1]
        assert (got[2:] == ticks[2:]).all()
        assert bus.stats.clipped_goals == 1 and bus.stats.writes == before + 1
        with pytest.raises(ValueError, match="expected 16 goal ticks"):
            bus.write_goals(ticks[:-1])
        present = bus.read_present()
        assert present.shape == (2 * N,) and present.dtype == np.int64


def test_the_path_brake_takes_the_time_its_deceleration_and_jerk_allow():
    plan = cruise()
    decel = np.full((N, 2), 2.0)
    speed = 0.4 / 4.0  # the fastest joint of the cruise, rad/s
    for jerk_time in (0.01, 0.02, 0.04):
        b = PathBrake(plan, 1.0, decel, jerk_time_s=jerk_time)
        # ṡ from 1 to 0 at 1/r (r = speed / decel = 0.05 s), ramped over jerk_time: r + jerk_time
        assert b.duration_s == pytest.approx(speed / 2.0 + jerk_time, rel=1e-3)
        end = b.path_time(b.duration_s)
        assert end == pytest.approx(b.path_time(b.duration_s + 5.0))
        assert b.path_time(b.duration_s - DT) < end  # still moving one cycle before the end
        assert not b.goal(b.duration_s - 1e-9)[1] and b.goal(b.duration_s)[1]


def test_the_joint_brake_ends_at_rest_in_the_time_its_deceleration_and_jerk_allow():
    v = np.zeros((N, 2))
    v[0, 0], v[3, 1] = 1.2, -0.3
    for jerk_time in (0.02, 0.1):
        b = JointBrake(np.zeros((N, 2)), v, np.full((N, 2), 2.0), jerk_time_s=jerk_time)
        assert b.duration_s == pytest.approx(1.2 / 2.0 + jerk_time, rel=1e-3)
        before, _ = b.goal(b.duration_s - 1e-3)
        at, rest = b.goal(b.duration_s)
        assert rest and np.abs(at - before).max() / 1e-3 < 1e-3  # at rest, not still moving
        assert np.array_equal(at, b.goal(b.duration_s + 2.0)[0])
        # braking the right way: forward for the forward-moving DOF, backward for the other
        assert at[0, 0] == pytest.approx(1.2 * (1.2 / 2.0 + jerk_time) / 2, rel=1e-2)
        assert at[3, 1] < 0
        start, going = b.goal(0.0)
        assert not going and np.abs(start).max() == 0.0


def test_the_no_load_cap_is_per_servo_head_and_pitch_alike():
    import dataclasses

    servos = [dataclasses.replace(s, model="XL430-W250" if s.role == "head" else "XM430-W350")
              for s in CFG.servos]
    cfg = dataclasses.replace(CFG, servos=tuple(servos), motion_limits=dataclasses.replace(
        CFG.motion_limits, velocity_dps=100000.0))
    speed, _ = stage_limits(cfg)
    assert np.allclose(speed[:, 0], no_load_speed_rad_s("XL430-W250"))
    assert np.allclose(speed[:, 1], no_load_speed_rad_s("XM430-W350"))
    assert speed.dtype == float


def test_a_start_beyond_the_limits_is_taken_from_the_limit():
    s = SafetyStage(JM, VMAX, AMAX)
    beyond = np.zeros((N, 2))
    beyond[0, 0], beyond[1, 1] = 9.0, -9.0
    s.reset(beyond)
    assert s.previous[0, 0] == LIM[0, 0, 1] and s.previous[1, 1] == LIM[1, 1, 0]
    assert not s.velocity.any()


def test_the_named_violation_is_the_worst_against_its_own_limit():
    vmax = VMAX.copy()
    vmax[2, 0] = 0.5  # a slow servo
    s = SafetyStage(JM, vmax, None)
    s.reset(np.zeros((N, 2)))
    goal = np.zeros((N, 2))
    goal[0, 0], goal[2, 0] = 0.05, 0.02  # 5 and 2 rad/s: 2.5x and 4x their limits
    s.limit(goal, DT, 0.0)
    assert s.counts.first_dynamics_violation.startswith("joint 2 head")


def test_write_goals_clips_below_and_counts_every_clip_and_names_a_port_failure():
    from trunkbot.errors import PortFailure

    with emulated() as (bus, chain, _):
        ticks = JM.to_ticks(np.zeros((N, 2)))
        ticks[2] = -500  # below any limit
        bus.write_goals(ticks)
        bus.write_goals(ticks)
        assert chain.received_goals[int(JM.ids[2])][-1][1] == JM.limits_ticks[2, 0]
        assert bus.stats.clipped_goals == 2

        def unplugged(_packet):
            raise OSError(5, "Input/output error")

        bus.link.port.writePort = unplugged
        with pytest.raises(PortFailure, match="during a Sync Write of Goal Position"):
            bus.write_goals(ticks)


def test_the_counts_add_up_over_a_run():
    s = stage()
    goals = np.zeros((400, N, 2))
    goals[1:, 0, 0] = 0.5  # a jump
    goals[200:, 1, 1] = -0.5  # a second one later
    goals[300:, 3, 0] = LIM[3, 0, 1] + 0.1  # and a goal beyond the limit, held 100 cycles
    play(s, goals)
    assert s.counts.speed_clamps == 3 and s.counts.acceleration_clamps >= 3  # three jumps
    assert s.counts.position_clamps == 100


def test_a_stage_never_reset_starts_from_its_first_finite_goal():
    s = SafetyStage(JM, VMAX, AMAX)
    first = np.full((N, 2), 0.2)
    first[5, 1] = np.nan
    safe, _ = s.limit(first, DT)
    assert np.isfinite(safe).all()
    assert s.previous[0, 0] == pytest.approx(0.2) and s.previous[5, 1] == 0.0
    assert not s.velocity.any()


def test_every_non_finite_goal_is_counted():
    s = stage()
    bad = np.full((N, 2), np.nan)
    s.limit(bad, DT)
    s.limit(bad, DT)
    assert s.counts.position_clamps == 2


def test_without_an_acceleration_limit_a_backward_jump_ramps_at_the_speed_limit():
    s = SafetyStage(JM, VMAX, None)
    start = np.full((N, 2), 0.5)
    s.reset(start)
    for _ in range(3):
        s.limit(np.zeros((N, 2)), DT)
    assert np.allclose(s.previous, 0.5 - 3 * 2.0 * DT)


def test_an_acceleration_violation_is_judged_on_the_change_of_the_requests_speed():
    # speeds up gently (6 rad/s²) to 0.06 rad/s, then reverses to -0.06 rad/s at once
    v = np.r_[np.linspace(0.0, 0.06, 11), np.full(20, -0.06)]
    goals = np.zeros((v.size, N, 2))
    goals[:, 4, 0] = np.cumsum(v) * DT
    s = stage()
    play(s, goals)
    assert s.counts.first_dynamics_violation == (
        "joint 4 head at t=0.11 s: 688°/s² asked, limit 458°/s²")


def test_a_goal_below_the_lower_limit_is_measured_from_it():
    s = stage()
    goal = np.zeros((N, 2))
    goal[6, 0] = LIM[6, 0, 0] - math.radians(7)
    s.limit(goal, DT, 0.5)
    assert math.degrees(s.counts.worst_position_excess_rad) == pytest.approx(7, abs=1e-6)
    assert s.counts.first_violation.startswith("joint 6 head at t=0.50 s")
