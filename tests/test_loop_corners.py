"""The control loop's rarer paths, fast (the real SDK on the emulated chain through an
in-process port, in virtual time): a health step whose replies are lost, a stop whose brake
ends before the stage has caught up. Part of the mutation-testing selection
(benchmarks/results/mutation.md)."""

from __future__ import annotations

import math

import numpy as np
from test_loop_fast import ACCEL, JM, SPEED, N, ctl, emulated, move
from test_safety_fast import goals_of, within_limits_on_the_emulator

from trunkbot.controller import Controller
from trunkbot.motion.trajectory import Phase, Trajectory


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
