"""The control loop's reports, ease-in, stops and odd buses, fast: the loop over the real SDK on
the emulated chain through an in-process port, in virtual time (no pty, no thread, no wall
clock). Part of the mutation-testing selection (benchmarks/results/mutation.md)."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from test_safety_fast import CFG, JM, N, emulated, move, within_limits_on_the_emulator

import trunkbot.controller as controller_module
from trunkbot.controller import (
    Controller,
    ControllerSettings,
    LoopStats,
    _ignore_the_same_ctrl_c,
)
from trunkbot.errors import BusError
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.ticks import RAD_PER_TICK
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.safety import stage_limits
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.faults import parse_fault_spec
from trunkbot.sim.ports import InProcessPort

SPEED, ACCEL = stage_limits(CFG)


def ctl(bus, clock, accel=True, **kw) -> Controller:
    return Controller(bus, JM, clock, SPEED, ACCEL if accel else None, ControllerSettings(**kw))


def stopped_at(t_stop: float):
    """An ``on_cycle`` that asks the controller ``c`` to stop (no reason) at ``t_stop``."""
    def hook(c: Controller):
        return lambda t, q, ph: c.stop.set() if t >= t_stop else None
    return hook


# -- what a completed run reports -----------------------------------------------------------


def test_a_completed_run_reports_its_loop_health_and_what_the_servos_did():
    progress = []
    with emulated() as (bus, _, clock):
        c = ctl(bus, clock, progress_every_s=0.5)
        c.on_progress = lambda phase, t, end, rate: progress.append((phase, t, end, rate))
        report = c.run(move())
        models = {int(i): bus.read_health()[k].current_a is not None
                  for k, i in enumerate(JM.ids)}
    assert report.completed and report.fault is None
    assert report.interrupted is False and report.gripper_missed is False
    loop = report.loop
    # virtual time: every cycle on its deadline, one Sync Write every 10 ms
    assert loop.missed == 0 and loop.rate_hz == pytest.approx(100.0, rel=0.01)
    assert loop.max_gap_ms == pytest.approx(10.0, abs=1.0)
    assert loop.cycles == report.telemetry.t_s.size > 150
    assert report.telemetry.cycle_ms.shape == report.telemetry.t_s.shape
    assert report.telemetry.cycle_ms.dtype == float and (report.telemetry.cycle_ms >= 0).all()
    # progress once every 0.5 s of the run: when, toward which end, at which rate
    assert [round(p[1], 2) for p in progress] == [0.5, 1.0, 1.5]
    assert all(p[0] == "move" and p[2] == pytest.approx(1.5) for p in progress)
    assert all(p[3] == pytest.approx(100.0, rel=0.02) for p in progress)
    # what the servos did, as a trajectory a recording or a plot can use
    tel = report.telemetry
    done = tel.executed()
    assert np.array_equal(done.times, tel.t_s) and np.array_equal(done.angles, tel.present)
    assert done.phase_at(1.0) == "move"
    # health: one reading every other health step, (H, N, 2), NaN where there is no sensor
    h = tel.health_t_s
    assert h.dtype == float and h.size >= 5 and (np.diff(h) > 0).all()
    assert h[0] >= 0.0 and h[-1] <= tel.t_s[-1]
    for arr, sensed in ((tel.current_a, models), (tel.load_pct, {i: not m for i, m in
                                                               models.items()})):
        assert arr.shape == (h.size, N, 2)
        flat = arr.reshape(h.size, -1)
        for k, sid in enumerate(JM.ids):
            assert np.isfinite(flat[:, k]).all() == sensed[int(sid)]
            assert np.isnan(flat[:, k]).all() == (not sensed[int(sid)])
    assert any(models.values()) and not all(models.values())  # both kinds on prototype8
    assert tel.events == []


def test_the_loop_figures_in_a_report_are_rounded_for_reading():
    stats = LoopStats(cycles=151, missed=2, max_cycle_ms=1.23456, p99_cycle_ms=0.98765,
                      max_gap_ms=10.25049, rate_hz=99.98765)
    assert stats.as_dict() == {"rate_hz": 99.99, "missed": 2, "max_cycle_ms": 1.235,
                               "p99_cycle_ms": 0.988, "max_gap_ms": 10.25, "cycles": 151}


def test_a_trajectory_without_phases_is_recorded_with_no_phase_name():
    t = np.linspace(0.0, 0.5, 51)
    with emulated() as (bus, _, clock):
        report = ctl(bus, clock).run(Trajectory(t, np.zeros((t.size, N, 2))))
    assert report.completed and report.ease_in_s == 0.0
    assert set(report.telemetry.phase) == {""}


# -- the ease-in ----------------------------------------------------------------------------


def test_a_small_offset_is_eased_in_quickly_within_every_limit():
    start = np.zeros((N, 2))
    start[4, 0] = math.radians(1.0)  # the servos sit 1° from where the motion starts
    with emulated(start=start) as (bus, chain, clock):
        report = ctl(bus, clock).run(move())
    assert report.completed and report.telemetry.phase[0] == "ease-in"
    assert 0.0 < report.ease_in_s < 0.5
    # the ease-in itself kept the speed and acceleration limits: the stage changed nothing
    assert report.safety.speed_clamps == report.safety.acceleration_clamps == 0
    within_limits_on_the_emulator(chain)


def test_the_ease_in_ends_on_the_motions_first_pose():
    first = np.full((N, 2), math.radians(5.0))
    last = np.full((N, 2), math.radians(-5.0))
    motion = Trajectory(np.array([0.0, 2.0]), np.stack([first, last]),
                        (Phase("sweep", 0.0, 2.0),))
    with emulated() as (bus, _, clock):
        report = ctl(bus, clock).run(motion)
    tel = report.telemetry
    k = tel.phase.index("sweep")
    assert tel.phase[k - 1] == "ease-in"
    assert np.abs(tel.goal[k - 1] - first).max() < 1.5 * RAD_PER_TICK
    assert report.safety.speed_clamps == 0  # no jump from where the ease-in ended


def test_a_run_that_starts_on_the_first_pose_needs_no_ease_in():
    with emulated() as (bus, _, clock):
        report = ctl(bus, clock).run(move())
    assert report.ease_in_s == 0.0 and report.telemetry.phase[0] == "move"
    assert report.telemetry.t_s[-1] == pytest.approx(1.5)


# -- the stage in the loop ------------------------------------------------------------------


def test_a_jump_in_a_motion_is_ramped_within_every_limit_and_named_at_its_time():
    t = np.linspace(0.0, 1.5, 151)
    q = np.zeros((t.size, N, 2))
    q[t >= 0.8, 3, 0] = math.radians(20.0)  # a 20° jump at 0.8 s
    with emulated() as (bus, chain, clock):
        report = ctl(bus, clock).run(Trajectory(t, q, (Phase("jump", 0.0, 1.5),)))
    assert report.safety.speed_clamps >= 1 and report.safety.acceleration_clamps >= 1
    assert report.safety.first_dynamics_violation.startswith("joint 3 head at t=0.80 s: ")
    within_limits_on_the_emulator(chain)


def test_a_goal_beyond_a_limit_is_named_at_its_time():
    t = np.linspace(0.0, 1.0, 101)
    q = np.zeros((t.size, N, 2))
    q[t >= 0.6, 2, 1] = JM.limits_rad[2, 1, 1] + 0.1  # 0.1 rad beyond the limit at 0.6 s
    with emulated() as (bus, chain, clock):
        report = ctl(bus, clock).run(Trajectory(t, q, (Phase("far", 0.0, 1.0),)))
    assert report.safety.position_clamps >= 1
    assert report.safety.first_violation.startswith("joint 2 pitch at t=0.60 s: goal ")
    within_limits_on_the_emulator(chain)


# -- stops ----------------------------------------------------------------------------------


@pytest.mark.parametrize(("reason", "said"), [(None, "stop requested"), ("", "stop requested"),
                                              ("test stop", "test stop")])
def test_a_stop_brakes_within_every_limit_and_says_why(reason, said):
    with emulated() as (bus, chain, clock):
        c = ctl(bus, clock)
        ask = (lambda: c.stop.set()) if reason is None else (lambda: c.stop.set(reason))
        c.on_cycle = lambda t, q, ph: ask() if t >= 0.7 else None
        report = c.run(move())
    assert report.interrupted is True and report.stopped == said
    kinds = [(kind, text) for _, kind, text in report.telemetry.events]
    assert kinds == [("stop", said)]
    assert report.telemetry.events[0][0] == pytest.approx(0.71)  # the cycle after the ask
    # the brake itself keeps every limit: the stage had nothing to change
    assert report.safety.speed_clamps == report.safety.acceleration_clamps == 0
    within_limits_on_the_emulator(chain)


def stop_cycles(report) -> int:
    return report.telemetry.phase.count("stopping")


def test_the_brake_never_decelerates_harder_than_the_acceleration_limit():
    slow = ACCEL / 4  # 86°/s²: below the brake's own 240°/s²
    with emulated() as (bus, _, clock):
        c = Controller(bus, JM, clock, SPEED, slow)
        c.on_cycle = lambda t, q, ph: c.stop.set("stop") if t >= 0.7 else None
        report = c.run(move())
    assert report.interrupted and report.safety.speed_clamps == 0
    # what the brake asked for is within the limit, but for the plan's own curvature
    asked = report.safety.first_dynamics_violation
    if asked is not None:
        wanted, limit = (float(x.split("°")[0]) for x in asked.split(": ")[1].split(", limit "))
        assert wanted <= 1.05 * limit, asked


def test_a_longer_jerk_time_makes_a_gentler_longer_stop():
    lengths = []
    for jerk in (0.05, 0.4):
        with emulated() as (bus, _, clock):
            c = ctl(bus, clock, stop_jerk_time_s=jerk)
            c.on_cycle = lambda t, q, ph, c=c: c.stop.set("stop") if t >= 0.7 else None
            lengths.append(stop_cycles(c.run(move())))
    assert lengths[1] > lengths[0] + 10


def test_without_an_acceleration_limit_a_stop_still_brakes_to_rest_and_holds():
    with emulated() as (bus, chain, clock):
        c = ctl(bus, clock, accel=False)
        c.on_cycle = lambda t, q, ph: c.stop.set("stop") if t >= 0.7 else None
        report = c.run(move())
        sent = np.array([g[-1][1] for g in (chain.received_goals[int(i)] for i in JM.ids)])
        chain.clock.advance(0.1)
        chain.update()
        goal = np.array([chain.servo(int(i)).get("Goal Position") for i in JM.ids])
    assert report.interrupted and report.telemetry.phase[-1] == "stopping"
    assert 0.05 < stop_cycles(report) * 0.01 < 0.5  # 240°/s² from about 0.35 rad/s
    assert (goal == sent).all()


# -- faults the loop must survive -----------------------------------------------------------


class Wrapped:
    """The real bus, with hooks: ``fail_read`` / ``fail_write`` (call numbers that raise a
    BusError), ``frozen`` (read_present always answers the first pose read), and
    ``dead_writes_from`` (every write from that call on raises a BusError)."""

    def __init__(self, bus, fail_read=(), fail_write=(), frozen=False, dead_writes_from=None):
        self.bus, self.fail_read, self.fail_write = bus, set(fail_read), set(fail_write)
        self.frozen, self.dead_writes_from = frozen, dead_writes_from
        self.reads = self.writes = 0
        self._first = None

    def __getattr__(self, name):
        return getattr(self.bus, name)

    def read_present(self, diagnose: bool = True):
        self.reads += 1
        if self.reads in self.fail_read:
            raise BusError("no reply to the Fast Sync Read")
        got = self.bus.read_present(diagnose)
        if self._first is None:
            self._first = got.copy()
        return self._first.copy() if self.frozen else got

    def write_goals(self, ticks):
        self.writes += 1
        if self.writes in self.fail_write or (
                self.dead_writes_from is not None and self.writes >= self.dead_writes_from):
            raise BusError("the port is gone")
        return self.bus.write_goals(ticks)


def test_a_lost_reply_in_the_first_cycle_is_ridden_out():
    with emulated() as (bus, _, clock):
        w = Wrapped(bus, fail_read={2})  # 1: the start pose; 2: the loop's first read
        report = Controller(w, JM, clock, SPEED, ACCEL).run(move())
    assert report.completed, report.stopped
    assert [k for _, k, _ in report.telemetry.events] == ["bus"]
    assert "no reply to the Fast Sync Read" in report.telemetry.events[0][2]


def test_a_lost_first_goal_is_ridden_out():
    with emulated() as (bus, chain, clock):
        w = Wrapped(bus, fail_write={1})
        report = Controller(w, JM, clock, SPEED, ACCEL,
                            ControllerSettings(watchdog_s=0.2)).run(move())
    assert report.completed, report.stopped
    within_limits_on_the_emulator(chain)


def test_a_stall_on_a_pitch_servo_names_it_with_its_real_error():
    start = np.zeros((N, 2))
    start[1, 1] = math.radians(-10.0)  # it starts off zero, so the error is not its goal
    with emulated(start=start) as (bus, chain, clock):
        chain.servo(4).set("Profile Velocity", 1)  # joint 1 pitch crawls
        end = np.zeros((N, 2))
        end[1, 1] = math.radians(40.0)
        t = np.linspace(0.0, 2.0, 201)
        s = t / 2.0
        s = s * s * (3 - 2 * s)
        report = ctl(bus, clock).run(Trajectory(
            t, start[None] + s[:, None, None] * (end - start)[None], (Phase("m", 0.0, 2.0),)))
    assert report.stopped.startswith("servo 4 (joint 1 pitch): tracking error ")
    err = float(report.stopped.split("tracking error ")[1].split("°")[0])
    assert 20.0 < err < 50.0  # beyond the 20° limit, and no more than it can be


def test_a_stall_while_the_port_dies_still_ends_with_a_report():
    with emulated() as (bus, _, clock):
        # the servos never move (frozen replies: a stall at about 0.9 s), and every write
        # from the 90th (0.89 s) on fails, so the hold after the stall fails too
        w = Wrapped(bus, frozen=True, dead_writes_from=90)
        report = Controller(w, JM, clock, SPEED, ACCEL).run(move(deg=60.0))
    assert report.stopped.startswith("servo 1 (joint 0 head): tracking error ")
    assert w.writes > 90


def test_a_host_pause_shows_as_the_longest_gap_between_goals():
    with emulated() as (bus, _, clock):
        c = ctl(bus, clock)
        c.on_cycle = lambda t, q, ph: clock.advance(0.3) if 0.6 <= t < 0.605 else None
        report = c.run(move())
    assert report.completed  # no Bus Watchdog configured: the pause is only reported
    assert 300.0 <= report.loop.max_gap_ms < 320.0


def test_a_host_pause_beyond_the_watchdog_says_how_to_avoid_it():
    with emulated() as (bus, _, clock):
        c = ctl(bus, clock, watchdog_s=0.2)
        c.on_cycle = lambda t, q, ph: clock.advance(0.3) if 0.6 <= t < 0.605 else None
        report = c.run(move())
    assert report.stopped.endswith("the computer was too busy — close other programs or "
                                   "raise bus.watchdog_ms, then run again")


def test_a_bus_without_a_limp_check_rides_out_a_loss():
    class Plain:  # only what the loop's Bus protocol promises
        def __init__(self, bus):
            self.bus, self.reads = bus, 0

        def read_present(self, diagnose=True):
            self.reads += 1
            if self.reads == 50:
                raise BusError("no reply to the Fast Sync Read")
            return self.bus.read_present(diagnose)

        def write_goals(self, ticks):
            self.bus.write_goals(ticks)

        def read_health(self):
            return self.bus.read_health()

        def read_health_step(self, handle=True, diagnose=True):
            return self.bus.read_health_step(handle, diagnose)

    with emulated() as (bus, _, clock):
        report = Controller(Plain(bus), JM, clock, SPEED, ACCEL).run(move())
    assert report.completed, report.stopped


def test_a_rebooted_servo_is_an_event_of_the_run():
    clock = VirtualClock()
    chain = emulated_chain(CFG, clock)
    bus = DynamixelBus.from_config(CFG, port=InProcessPort(chain), on_hardware_error="reboot")
    bus.open()
    try:
        bus.verify_chain()
        bus.configure()
        bus.torque_on_safely()
        plan = parse_fault_spec(f"overload:4@{clock.now() + 0.6}")
        chain.faults.scheduled.extend(plan.scheduled)
        report = ctl(bus, clock).run(move())
    finally:
        bus.close()
    reboots = [(t, text) for t, kind, text in report.telemetry.events if kind == "reboot"]
    assert reboots and reboots[0][1] == "servo 4 rebooted and resynced"
    assert 0.6 <= reboots[0][0] <= 0.8


# -- the second SIGINT of one Ctrl-C, after the run ----------------------------------------


@pytest.fixture
def sigint_restored():
    before = signal.getsignal(signal.SIGINT)
    yield
    signal.signal(signal.SIGINT, before)


def test_a_late_second_sigint_of_the_same_ctrl_c_is_ignored(sigint_restored, monkeypatch):
    calls, at_exit = [], []
    monkeypatch.setattr(controller_module.atexit, "register", at_exit.append)
    then = lambda signum, frame: calls.append(signum)  # noqa: E731 - the handler before
    # a first Ctrl-C "in the future": the window is still open whatever the machine's load
    _ignore_the_same_ctrl_c(controller_module.time.monotonic() + 1000.0, then)
    signal.raise_signal(signal.SIGINT)
    assert calls == []  # the same key press: ignored
    # and at exit within the window the interpreter's own default must not turn it into a
    # traceback: SIGINT is ignored then
    assert len(at_exit) == 1
    at_exit[0]()
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_after_the_window_a_sigint_goes_to_the_handler_from_before(sigint_restored, monkeypatch):
    calls, at_exit = [], []
    monkeypatch.setattr(controller_module.atexit, "register", at_exit.append)
    then = lambda signum, frame: calls.append((signum, frame is not None))  # noqa: E731
    _ignore_the_same_ctrl_c(controller_module.time.monotonic() - 10.0, then)
    signal.raise_signal(signal.SIGINT)
    assert calls == [(signal.SIGINT, True)]
    assert signal.getsignal(signal.SIGINT) is then  # restored for good
    at_exit[0]()  # outside the window: leaves the handler alone
    assert signal.getsignal(signal.SIGINT) is then


@pytest.mark.parametrize("then", ["default", "ignore"])
def test_after_the_window_a_sigint_does_what_it_did_before(then, sigint_restored, monkeypatch):
    monkeypatch.setattr(controller_module.atexit, "register", lambda f: None)
    before = signal.SIG_DFL if then == "default" else signal.SIG_IGN
    _ignore_the_same_ctrl_c(controller_module.time.monotonic() - 10.0, before)
    if then == "default":
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
    else:
        signal.raise_signal(signal.SIGINT)  # ignored, as before the run
    assert signal.getsignal(signal.SIGINT) == before


def stop_during_a_jump(t_stop: float, accel: bool = True):
    """A 30° jump of joint 3 head at 0.5 s, and a stop at ``t_stop`` while the stage ramps to
    it: (report, the goals sent (T, 2N) ticks, the goals the servos hold 0.1 s later)."""
    t = np.linspace(0.0, 1.5, 151)
    q = np.zeros((t.size, N, 2))
    q[t >= 0.5, 3, 0] = math.radians(30.0)
    with emulated() as (bus, chain, clock):
        c = ctl(bus, clock, accel=accel)
        c.on_cycle = lambda t, q, ph: c.stop.set("stop") if t >= t_stop else None
        report = c.run(Trajectory(t, q, (Phase("jump", 0.0, 1.5),)))
        sent = np.array([[g for _, g in chain.received_goals[int(i)]] for i in JM.ids]).T
        chain.clock.advance(0.1)
        chain.update()
        held = np.array([chain.servo(int(i)).get("Goal Position") for i in JM.ids])
        within_limits_on_the_emulator(chain) if accel else None
    return report, sent, held


@pytest.mark.parametrize("t_stop", [0.55, 0.65, 0.75, 0.8])
def test_a_stop_while_the_stage_ramps_to_a_jump_never_carries_the_joint_past_it(t_stop):
    """Off the plan's path (the stage still ramping to the jump's target) the brake works in
    joint space; it must not carry the joint beyond the target, which no plan asked to pass
    (a gentler brake than the stage's ramp did: 13° past it at 0.75 s). What remains is the
    brake's jerk ramp: at most half the jerk time at the joint's top speed."""
    report, sent, held = stop_during_a_jump(t_stop)
    assert report.interrupted and report.telemetry.phase[-1] == "stopping"
    peak = JM.to_angles(sent.max(axis=0))[3, 0]
    ramp = SPEED[3, 0] * ControllerSettings().stop_jerk_time_s / 2
    assert peak <= math.radians(30.0) + ramp + 2 * RAD_PER_TICK
    assert (held == sent[-1]).all()  # and the chain holds where the brake ended


def test_without_an_acceleration_limit_a_stop_off_the_path_brakes_and_holds():
    report, sent, held = stop_during_a_jump(0.55, accel=False)
    assert report.interrupted and report.telemetry.phase[-1] == "stopping"
    assert (held == sent[-1]).all()


def test_a_port_that_fails_mid_run_ends_the_run_naming_it():
    from trunkbot.errors import PortFailure

    class Failing(Wrapped):
        def write_goals(self, ticks):
            self.writes += 1
            if self.writes >= 80:
                raise PortFailure("emulated-chain: the serial port failed during a Sync Write")
            return self.bus.write_goals(ticks)

    with emulated() as (bus, _, clock):
        report = Controller(Failing(bus), JM, clock, SPEED, ACCEL).run(move())
    assert not report.completed and not report.interrupted
    assert report.stopped == "emulated-chain: the serial port failed during a Sync Write"
    assert isinstance(report.fault, PortFailure)
    assert [k for _, k, _ in report.telemetry.events] == ["fault"]
