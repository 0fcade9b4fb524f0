"""The control loop's rarer paths, fast (the real SDK on the emulated chain through an
in-process port, in virtual time): a health step whose replies are lost, a stop whose brake
ends before the stage has caught up. Part of the mutation-testing selection
(benchmarks/results/mutation.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_loop_fast import ACCEL, JM, SPEED, N, ctl, emulated, move
from test_safety_fast import goals_of, within_limits_on_the_emulator

import trunkbot
from trunkbot.controller import Controller
from trunkbot.errors import BusError
from trunkbot.gripper import GripperDriver, attach, close_ends
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.hardware.ticks import RAD_PER_TICK
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.safety import stage_limits
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.gripper import place_object
from trunkbot.sim.ports import InProcessPort


class HealthHiccup:
    """The real bus; every try of the ``n``-th health step loses its replies."""

    def __init__(self, bus, chain, n: int) -> None:
        self.bus, self.chain, self.n, self.calls = bus, chain, n, 0

    def __getattr__(self, name):
        return getattr(self.bus, name)

    def read_health_step(self, handle: bool = True, diagnose: bool = True):
        self.calls += 1
        if self.calls == self.n:
            self.chain.faults.drop_next = self.bus.retries + 1
        return self.bus.read_health_step(handle, diagnose)


def test_a_health_step_that_loses_its_replies_is_ridden_out_on_the_fast_read():
    """Mid-motion the loop does not ping every servo to find who failed a health read: the
    pings would find them all answering, and the bus would give up the Fast Sync Read (a
    warning, and slower cycles) for the rest of the run. The loss is an event, ridden out."""
    with emulated() as (bus, chain, clock):
        report = Controller(HealthHiccup(bus, chain, 5), JM, clock, SPEED, ACCEL).run(move())
        warnings, fast = list(bus.warnings), bus.fast_sync_read
    assert report.completed, report.stopped
    events = report.telemetry.events
    assert [kind for _, kind, _ in events] == ["bus"]
    assert "no complete reply" in events[0][2]
    assert warnings == [] and fast is True


def test_a_stop_holds_only_once_the_stage_has_caught_up_with_the_brake():
    """A plan that halts abruptly (beyond the acceleration limit) and a stop just before: the
    brake follows the plan into the halt and ends while the stage, which may not stop that
    hard, is still moving. The chain must come to rest before it holds, not be held in
    mid-motion."""
    t = np.linspace(0.0, 1.5, 151)
    q = np.zeros((t.size, N, 2))
    q[:, 3, 0] = np.radians(40.0) * np.minimum(t, 0.8)  # 40°/s, then a halt at 0.8 s
    with emulated() as (bus, chain, clock):
        c = ctl(bus, clock)
        c.on_cycle = lambda t, q, ph: c.stop.set("stop") if t >= 0.75 else None
        report = c.run(Trajectory(t, q, (Phase("halt", 0.0, 1.5),)))
        sent = goals_of(chain)[list(JM.ids).index(7)]
        within_limits_on_the_emulator(chain)
    tel = report.telemetry
    assert report.interrupted and tel.phase[-1] == "stopping"
    # at rest before the hold: the last cycles' goals no longer move, and the hold is there
    assert np.array_equal(tel.goal[-1], tel.goal[-2])
    assert sent[-1] == sent[-2] == JM.to_ticks(tel.goal[-1])[list(JM.ids).index(7)]
    # where the plan halted (the stage overshoots it a little, then comes back)
    assert abs(JM.to_angles(JM.to_ticks(tel.goal[-1]))[3, 0] - math.radians(32.0)) < 0.01


def test_replies_lost_mid_motion_are_ridden_out_on_the_fast_read():
    """Every try of one cycle's Fast Sync Read loses its reply: the loop rides it out as an
    event, without pinging each servo mid-motion (they would all answer, and the bus would
    give up the Fast Sync Read for the rest of the run)."""
    with emulated() as (bus, chain, clock):
        c = ctl(bus, clock)
        lose = bus.retries + 1
        c.on_cycle = lambda t, q, ph: (
            setattr(chain.faults, "drop_next", lose) if abs(t - 0.6) < 1e-9 else None
        )
        report = c.run(move())
        warnings, fast = list(bus.warnings), bus.fast_sync_read
    assert report.completed, report.stopped
    assert [(round(t, 2), kind) for t, kind, _ in report.telemetry.events] == [(0.61, "bus")]
    assert "Present Position" in report.telemetry.events[0][2]
    assert warnings == [] and fast is True


def test_health_is_read_every_other_health_step_from_the_first_cycle():
    """The telemetry's health readings: one every other health step (health_every cycles
    apart), the first at the first cycle, so that a plot of them lines up with the motion."""
    with emulated() as (bus, _, clock):
        report = ctl(bus, clock, health_every=10).run(move())
    h = report.telemetry.health_t_s
    assert h.size == 8 and np.allclose(h, np.arange(h.size) * 2 * 10 * 0.01)


def test_late_replies_beyond_the_watchdog_blame_the_bus_with_the_time_they_took():
    """Replies arriving 20 ms late (within the packet timeout, so no error) stretch the cycle
    past a 30 ms Bus Watchdog: the stop blames the bus, and the time it says the replies took
    is part of the gap it reports, not more."""
    with emulated() as (bus, chain, clock):
        c = ctl(bus, clock, watchdog_s=0.03)
        c.on_cycle = lambda t, q, ph: (
            setattr(chain.faults, "latency_s", 0.02) if abs(t - 0.6) < 1e-9 else None
        )
        report = c.run(move())
    said = report.stopped
    assert not report.completed and said.startswith("no goal reached the servos for ")
    assert "the bus was slow: waiting for the servos' replies took " in said
    gap = float(said.split(" for ")[1].split(" s")[0])
    waited = float(said.split(" took ")[1].split(" s")[0])
    assert 0.03 <= gap < 0.1 and 0.5 * gap <= waited <= gap


def test_lost_replies_beyond_the_watchdog_blame_the_failed_reads():
    """Replies later than the packet timeout: every read fails and the cycles stretch past
    the Bus Watchdog; the stop names the failed read, not a busy computer."""
    with emulated() as (bus, chain, clock):
        c = ctl(bus, clock, watchdog_s=0.1)
        c.on_cycle = lambda t, q, ph: (
            setattr(chain.faults, "latency_s", 0.3) if abs(t - 0.6) < 1e-9 else None
        )
        report = c.run(move())
    assert report.stopped.startswith("no goal reached the servos for ")
    assert report.stopped.endswith(
        "communication failed (emulated-chain: no complete reply to the Fast Sync Read of "
        "Present Position (3 tries))"
    )


@pytest.mark.parametrize("fault", ["hardware error", "line lost"])
def test_a_fault_brakes_from_the_last_goal_sent_like_a_stop_request(fault):
    """A hardware error (overload on servo 4) or a lost line stops the motion with the same
    brake as a Ctrl-C would at that cycle: along the plan, from the last goal sent."""

    def run(stop_at: float | None):
        overload = fault == "hardware error" and stop_at is None
        with emulated("overload:4@0.7" if overload else None) as (bus, chain, clock):
            c = ctl(bus, clock)

            def on_cycle(t, q, ph):
                if stop_at is not None and abs(t - stop_at) < 1e-9:
                    c.stop.set("stop")
                elif stop_at is None and fault == "line lost" and abs(t - 0.7) < 1e-9:
                    chain.faults.drop_next = 10**6

            c.on_cycle = on_cycle
            report = c.run(move())
        tel = report.telemetry
        first = tel.phase.index("stopping")
        return report, tel.t_s[first], tel.goal[first:]

    faulted, began, braked = run(None)
    assert not faulted.interrupted and faulted.stopped is not None
    asked, began_too, braked_too = run(round(began - 0.01, 2))
    assert asked.interrupted and began_too == began
    assert braked.shape == braked_too.shape and np.array_equal(braked, braked_too)


def test_a_pinch_on_the_shipped_trunk_keeps_every_deadline():
    """The shipped 40-servo trunk and its gripper at 100 Hz: a cycle has room for the health
    step or for the gripper's reads, not both, so the loop never does both in one cycle. The
    pinch (the fingers close on the food and the trunk waits for them) misses no deadline
    (virtual time with the wire's timing: the same on any machine)."""
    cfg = trunkbot.load("trunkbot/data/trunk.yaml").config
    grip, n = cfg.gripper, cfg.n_joints
    joints = JointMap.from_config(cfg)
    t = np.round(np.arange(201) * 0.01, 10)
    angles = np.zeros((t.size, n, 2))
    angles[:, :, 0] = np.radians(5.0) * np.clip(t - 1.0, 0.0, 1.0)[:, None]  # lift after
    fingers = np.where((t >= 0.5) & (t < 1.8), grip.closed_rad, grip.open_rad)
    plan = Trajectory(t, angles, (Phase("pinch", 0.0, 2.0),), fingers)
    clock = VirtualClock()
    chain = emulated_chain(cfg, clock)
    bus = DynamixelBus.from_config(cfg, port=InProcessPort(chain))
    bus.open()
    try:
        bus.verify_chain()
        attach(bus, grip)
        bus.configure()
        bus.torque_on_safely()
        place_object(chain.servo(grip.id), grip, 0.024)
        chain.servo(grip.id).set("Profile Velocity", 100)  # a wait over several health steps
        driver = GripperDriver(bus, grip, plan, close_ends(plan, grip), clock)
        speed, accel = stage_limits(cfg)
        report = Controller(bus, joints, clock, speed, accel, gripper=driver).run(plan)
    finally:
        bus.close()
    assert report.completed and [c["result"] for c in driver.checks] == ["holding"]
    assert report.loop.cycles > t.size + 10  # it waited for the fingers
    assert report.loop.missed == 0 and report.loop.max_cycle_ms < 10.0


def test_a_fault_after_the_grippers_wait_brakes_from_where_the_plan_has_got_to():
    """The wait at the close shifts the rest of the plan: a hardware error in the lift brakes
    from the last goal sent, as a stop request at that cycle does."""
    from test_loop_gripper import FOOD_M, GRIP, pinch, rig

    from trunkbot.hardware.faults import HardwareError

    def run(stop_at: float | None):
        plan = pinch()
        with rig(FOOD_M) as (bus, chain, clock):
            driver = GripperDriver(bus, GRIP, plan, close_ends(plan, GRIP), clock)
            c = Controller(bus, JM, clock, SPEED, ACCEL, gripper=driver)

            def on_cycle(t, q, ph):
                if stop_at is not None and abs(t - stop_at) < 1e-9:
                    c.stop.set("stop")
                elif stop_at is None and abs(t - 1.8) < 1e-9:  # in the lift, after the wait
                    chain.raise_hardware_error(4, int(HardwareError.OVERLOAD))

            c.on_cycle = on_cycle
            report = c.run(plan)
        tel = report.telemetry
        first = tel.phase.index("stopping")
        return report, driver, tel.t_s[first], tel.goal[first:]

    faulted, driver, began, braked = run(None)
    assert "servo 4" in faulted.stopped and not faulted.interrupted
    assert [c["result"] for c in driver.checks] == ["holding"]  # it had waited
    asked, _, began_too, braked_too = run(round(began - 0.01, 2))
    assert asked.interrupted and began_too == began
    assert braked.shape == braked_too.shape and np.array_equal(braked, braked_too)


def test_a_host_pause_counts_the_deadlines_it_made_the_loop_miss():
    """A 0.3 s host pause swallows 30 cycles' deadlines: the loop, late from then on until it
    has caught up, counts every cycle that ended after its deadline."""
    with emulated() as (bus, _, clock):
        c = ctl(bus, clock)
        c.on_cycle = lambda t, q, ph: clock.advance(0.3) if abs(t - 0.6) < 1e-9 else None
        report = c.run(move())
    assert report.completed
    assert 30 <= report.loop.missed <= 60


def _held_off_by(ticks: float):
    """A still motion whose pose is ``ticks`` from where joint 2's head servo stands, played:
    (the report, its sample times)."""
    first = np.zeros((N, 2))
    first[2, 0] = ticks * RAD_PER_TICK
    t = np.linspace(0.0, 0.5, 51)
    with emulated() as (bus, _, clock):
        report = ctl(bus, clock).run(
            Trajectory(t, np.repeat(first[None], t.size, 0), (Phase("still", 0.0, 0.5),))
        )
    return report, t


def test_a_start_within_half_a_tick_of_the_motion_needs_no_ease_in():
    """The servos report whole ticks: a motion that starts 0.4 tick from where they stand
    starts at once (the first goal rounds to where they are), with no ease-in."""
    report, t = _held_off_by(0.4)
    assert report.completed and report.ease_in_s == 0.0
    assert report.telemetry.phase[0] == "still" and report.loop.cycles == t.size


def test_the_reported_cycle_times_are_those_of_the_recorded_cycles():
    """The loop's report: the longest cycle and the 99th percentile of the cycle times the
    telemetry recorded (the 99th, so that one slow cycle does not hide the rest)."""
    with emulated() as (bus, _, clock):
        report = ctl(bus, clock).run(move())
    ms = report.telemetry.cycle_ms
    assert math.isclose(report.loop.max_cycle_ms, float(ms.max()))
    assert math.isclose(report.loop.p99_cycle_ms, float(np.percentile(ms, 99)))
    assert report.loop.p99_cycle_ms < report.loop.max_cycle_ms


def test_a_start_further_than_half_a_tick_is_eased_in():
    report, _ = _held_off_by(1.5)
    assert report.completed and report.ease_in_s >= 0.1
    assert report.telemetry.phase[0] == "ease-in"


def test_each_cycle_lasts_its_bus_traffic_and_the_hook_sees_its_present_pose():
    """In virtual time a cycle lasts what its bus traffic takes on the wire: more than one
    Sync Write and one Fast Sync Read (about 1 ms at 1 Mbaud), less than the 10 ms period.
    ``on_cycle`` (the recorder's hook) gets each cycle's present pose, as the telemetry."""
    seen = []
    with emulated() as (bus, _, clock):
        c = ctl(bus, clock)
        c.on_cycle = lambda t, q, ph: seen.append(np.array(q))
        report = c.run(move())
    ms = report.telemetry.cycle_ms
    assert (ms > 1.0).all() and (ms < 10.0).all()
    assert np.array_equal(np.array(seen), report.telemetry.present)


class _NoDiagnosis:
    """The real bus without ``diagnose_silence`` (only the loop's Bus protocol): every read
    from the ``dead_from``-th fails."""

    def __init__(self, bus, dead_from: int) -> None:
        self.bus, self.dead_from, self.reads = bus, dead_from, 0

    def read_present(self, diagnose: bool = True):
        self.reads += 1
        if self.reads >= self.dead_from:
            raise BusError("no reply to the Fast Sync Read")
        return self.bus.read_present(diagnose)

    def write_goals(self, ticks):
        self.bus.write_goals(ticks)

    def read_health(self):
        return self.bus.read_health()

    def read_health_step(self, handle: bool = True, diagnose: bool = True):
        return self.bus.read_health_step(handle, diagnose)


def test_a_lost_line_on_a_bus_that_cannot_diagnose_still_stops_the_run_saying_so():
    with emulated() as (bus, _, clock):
        report = Controller(_NoDiagnosis(bus, 60), JM, clock, SPEED, ACCEL).run(move())
    assert not report.completed and not report.interrupted
    assert report.stopped == (
        "communication lost for more than 0.25 s: no reply to the Fast Sync Read"
    )
    assert report.telemetry.phase[-1] == "stopping"


def test_a_diagnosis_that_fails_too_leaves_the_report_of_the_loss():
    class Undiagnosable(_NoDiagnosis):
        def diagnose_silence(self):
            raise BusError("the port is gone as well")

    with emulated() as (bus, _, clock):
        report = Controller(Undiagnosable(bus, 60), JM, clock, SPEED, ACCEL).run(move())
    assert report.stopped.startswith("communication lost for more than 0.25 s: ")
    assert "port is gone" not in report.stopped


def test_a_port_that_fails_at_the_first_goal_is_a_fault_at_time_zero():
    from trunkbot.errors import PortFailure

    class DeadPort(_NoDiagnosis):
        def write_goals(self, ticks):
            raise PortFailure("emulated-chain: the serial port failed during a Sync Write")

    with emulated() as (bus, _, clock):
        report = Controller(DeadPort(bus, 10**6), JM, clock, SPEED, ACCEL).run(move())
    assert report.telemetry.t_s.size == 0
    assert report.telemetry.events == [(0.0, "fault", report.stopped)]
