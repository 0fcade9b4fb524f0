"""The tip gripper in the control loop, fast: a pinch played over the real SDK on the emulated
chain (prototype8 and an XL330 gripper) through an in-process port, in virtual time (no pty, no
thread, no wall clock). The fingers open before the approach, close at the grasp, the trunk
waits until they have stopped, and then either goes on holding the food or the feed stops with
the trunk holding where it is. Part of the mutation-testing selection
(benchmarks/results/mutation.md)."""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Iterator

import numpy as np
import pytest
from test_safety_fast import CFG, JM, N

from trunkbot.config import GripperConfig
from trunkbot.controller import Controller, ControllerSettings, RunReport
from trunkbot.gripper import GripperDriver, attach, close_ends
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.ticks import RAD_PER_TICK
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.safety import stage_limits
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.faults import parse_fault_spec
from trunkbot.sim.gripper import place_object
from trunkbot.sim.ports import InProcessPort

GRIP = GripperConfig(
    id=17, model="XL330-M288", open_deg=60.0, closed_deg=-30.0, goal_current_ma=300.0
)
GCFG = dataclasses.replace(CFG, gripper=GRIP)
SPEED, ACCEL = stage_limits(GCFG)
DT = 0.01
FOOD_M = 0.024  # between fingers 60 mm apart when open: they stop at 6°

# The pinch: approach the food (0-1 s, fingers open), close at once at 1 s, lift to the mouth
# (1-2 s), open there at 2.3 s. The trunk is still at the close, as a feed plan holds it.
CLOSE_S, OPEN_S, END_S = 1.0, 2.3, 2.6
GRASP = np.zeros((N, 2))
GRASP[:, 0] = math.radians(10.0)
MOUTH = np.zeros((N, 2))
MOUTH[:, 0] = math.radians(-10.0)
MOUTH[2, 1] = math.radians(8.0)


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


def pinch(with_gripper: bool = True) -> Trajectory:
    t = np.round(np.arange(round(END_S / DT) + 1) * DT, 10)
    approach = _min_jerk(t / CLOSE_S)[:, None, None] * GRASP[None]
    lift = GRASP[None] + _min_jerk((t - CLOSE_S) / 1.0)[:, None, None] * (MOUTH - GRASP)[None]
    angles = np.where(t[:, None, None] < CLOSE_S, approach, lift)
    grip = np.where((t >= CLOSE_S) & (t < OPEN_S), GRIP.closed_rad, GRIP.open_rad)
    phases = (
        Phase("approach", 0.0, CLOSE_S),
        Phase("lift", CLOSE_S, 2.0),
        Phase("mouth", 2.0, END_S),
    )
    return Trajectory(t, angles, phases, grip if with_gripper else None)


def deg(ticks: float) -> float:
    return (ticks - 2048) * 360.0 / 4096


@dataclasses.dataclass
class Fed:
    report: RunReport
    driver: GripperDriver
    cycles: list[tuple[float, float, bool]]  # per cycle: run time, finger angle °, moving
    close_at: float  # run time at which the gripper was told to close
    goal: np.ndarray  # 0.1 s after the run: the trunk's Goal Position (2N,) ticks
    present: np.ndarray  # ... and Present Position
    torque: list[bool]
    last_sent: np.ndarray  # the last goal each trunk servo received
    fingers_deg: float  # where the fingers are then


@contextlib.contextmanager
def rig(
    food_m: float | None, start: np.ndarray | None = None, faults: str | None = None
) -> Iterator[tuple[DynamixelBus, object, VirtualClock]]:
    clock = VirtualClock()
    chain = emulated_chain(
        GCFG, clock, start_angles=start, faults=parse_fault_spec(faults) if faults else None
    )
    bus = DynamixelBus.from_config(GCFG, port=InProcessPort(chain))
    bus.open()
    try:
        bus.verify_chain()
        attach(bus, GRIP)
        bus.configure()
        bus.torque_on_safely()
        place_object(chain.servo(GRIP.id), GRIP, food_m)
        # fingers at a quarter of full speed: the wait at the close spans several health steps
        chain.servo(GRIP.id).set("Profile Velocity", 100)
        yield bus, chain, clock
    finally:
        bus.close()


def feed(
    food_m: float | None,
    start: np.ndarray | None = None,
    stop_at: float | None = None,
    faults: str | None = None,
) -> Fed:
    """Play the pinch as a feed does (every close checked); ``stop_at``: a stop request at
    that run time."""
    plan = pinch()
    with rig(food_m, start, faults) as (bus, chain, clock):
        driver = GripperDriver(bus, GRIP, plan, close_ends(plan, GRIP), clock)
        c = Controller(bus, JM, clock, SPEED, ACCEL, ControllerSettings(), gripper=driver)
        cycles = []
        fingers = chain.servo(GRIP.id)

        def on_cycle(t: float, q: np.ndarray, phase: str) -> None:
            cycles.append((t, deg(fingers.get("Present Position")), bool(fingers.get("Moving"))))
            if stop_at is not None and t >= stop_at:
                c.stop.set("test stop")

        c.on_cycle = on_cycle
        report = c.run(plan)
        closed = [t for t, g in chain.received_goals[GRIP.id] if deg(g) < 0.0]
        # the loop's t = 0 is after run()'s start-up reads: find it from the first trunk goal
        first_goal = chain.received_goals[int(JM.ids[0])][0][0]
        close_at = (closed[0] - first_goal) if closed else math.inf
        last_sent = np.array([chain.received_goals[int(i)][-1][1] for i in JM.ids])
        clock.advance(0.1)  # within the Bus Watchdog (200 ms)
        chain.update()
        servos = [chain.servo(int(i)) for i in JM.ids]
        return Fed(
            report,
            driver,
            cycles,
            close_at,
            np.array([s.get("Goal Position") for s in servos]),
            np.array([s.get("Present Position") for s in servos]),
            [s.torque_on for s in servos],
            last_sent,
            deg(fingers.get("Present Position")),
        )


def at(fed: Fed, t: float) -> tuple[float, float, bool]:
    return next(c for c in fed.cycles if c[0] >= t - 1e-9)


# -- a grasp that holds ----------------------------------------------------------------------


@pytest.fixture  # per test: mutmut runs, for a mutant, only the tests that ran its code
def held() -> Fed:
    start = np.zeros((N, 2))
    start[3, 0] = math.radians(8.0)  # off the plan's first pose: an ease-in first
    return feed(FOOD_M, start=start)


def test_a_pinch_that_holds_the_food_plays_to_the_end(held):
    r = held.report
    assert r.completed and r.stopped is None and not r.interrupted
    assert r.gripper_missed is False and r.ease_in_s > 0.2
    assert [c["result"] for c in held.driver.checks] == ["holding"]
    assert held.driver.checks[0]["current_ma"] >= 0.8 * GRIP.goal_current_ma
    assert held.driver.checks[0]["angle_deg"] == pytest.approx(6.0, abs=1.0)  # on the food
    assert r.telemetry.events == []
    # the trunk ended where the plan ends, holding it, torque on
    assert np.abs(JM.to_angles(held.goal) - MOUTH).max() < RAD_PER_TICK
    assert all(held.torque)


def test_the_fingers_are_open_before_the_approach_ends_and_close_at_the_grasp(held):
    lead = held.report.ease_in_s
    # wide open well before the close, through the approach
    assert all(
        a == pytest.approx(GRIP.open_deg, abs=1.0) and not m
        for t, a, m in held.cycles
        if lead + 0.6 <= t < lead + CLOSE_S - 0.02
    )
    # told to close at the plan's close time (after the ease-in), not before, not later
    assert lead + CLOSE_S - 1e-6 <= held.close_at <= lead + CLOSE_S + 3 * DT
    # ... when the trunk is at the grasp pose
    tel = held.report.telemetry
    k = int(np.searchsorted(tel.t_s, held.close_at))
    assert np.abs(tel.goal[k] - GRASP).max() < 2 * RAD_PER_TICK


def test_the_trunk_waits_at_the_grasp_until_the_fingers_have_stopped(held):
    tel = held.report.telemetry
    lead = held.report.ease_in_s
    after = [(t, m) for t, _, m in held.cycles if t > held.close_at]
    still = next(k for k, (_, m) in enumerate(after) if not m)
    moving = [t for t, _ in after[:still]]  # from the close until they stop
    assert moving and moving[-1] - moving[0] > 0.2  # they take a while: several health steps
    stopped_at = moving[-1] + DT
    for t in moving:  # while they move, the trunk stays at the grasp
        k = int(np.searchsorted(tel.t_s, t - 1e-9))
        assert np.abs(tel.goal[k] - GRASP).max() < 2 * RAD_PER_TICK, t
    # then it plays the rest of the plan, none of it skipped or slowed: the run lasts the
    # plan plus the wait
    wait = stopped_at - (lead + CLOSE_S)
    assert tel.t_s[-1] == pytest.approx(lead + END_S + wait, abs=2.5 * DT)
    # ... and the lift begins once they have stopped (the plan's lift is under way 0.3 s in)
    lifted = np.abs(tel.goal - GRASP).max(axis=(1, 2)) > math.radians(1.0)
    first_lift = tel.t_s[np.flatnonzero(lifted & (tel.t_s > held.close_at))[0]]
    assert stopped_at < first_lift < stopped_at + 0.4


def test_the_fingers_hold_the_food_to_the_mouth_and_open_there(held):
    lead = held.report.ease_in_s
    tel = held.report.telemetry
    t_mouth = tel.t_s[np.flatnonzero(np.array(tel.phase) == "mouth")[0]]
    on_food = [a for t, a, _ in held.cycles if held.close_at + 0.5 < t < t_mouth]
    assert on_food and all(a == pytest.approx(6.0, abs=1.0) for a in on_food)
    assert t_mouth > lead + CLOSE_S + 0.9
    assert held.fingers_deg == pytest.approx(GRIP.open_deg, abs=1.0)  # open in the mouth


def test_the_finger_gaps_are_tracked_on_the_runs_clock(held):
    """The kinematic simulator holds a pinched food only while the fingers are closed on it:
    it reads the gaps the driver tracked, at run times (the telemetry's clock)."""
    tel = held.report.telemetry
    times = [t for t, _ in held.driver.track]
    assert all(0.0 <= t <= tel.t_s[-1] for t in times) and times == sorted(times)
    gaps = dict(held.driver.track)
    closing = [t for t, w in held.driver.track if w < 1e-3]  # the close, as commanded
    assert closing and closing[0] == pytest.approx(held.close_at, abs=2 * DT)
    measured = [t for t, w in held.driver.track if w == pytest.approx(FOOD_M, abs=1e-3)]
    stopped_at = next(t for t, _, m in held.cycles if t > held.close_at and not m)
    assert measured and measured[0] == pytest.approx(stopped_at, abs=2 * DT)
    assert gaps[times[-1]] == pytest.approx(GRIP.opening_m)  # opened in the mouth


# -- a grasp that misses ---------------------------------------------------------------------


@pytest.fixture  # per test: mutmut runs, for a mutant, only the tests that ran its code
def missed() -> Fed:
    start = np.zeros((N, 2))
    start[3, 0] = math.radians(8.0)
    return feed(None, start=start)


def test_fingers_that_close_on_nothing_stop_the_feed_as_a_miss(missed):
    r = missed.report
    assert not r.completed and not r.interrupted and r.gripper_missed is True
    assert r.fault is None
    assert r.stopped.startswith(f"the gripper (servo {GRIP.id}) missed the food at t=")
    assert "it closed fully" in r.stopped
    # the time named is the plan's (what `trunkbot plan` shows), not the run's with its ease-in
    said = float(r.stopped.split(" at t=")[1].split(" s")[0])
    assert CLOSE_S <= said <= CLOSE_S + 2 * DT
    assert [c["result"] for c in missed.driver.checks] == ["missed"]
    assert missed.fingers_deg == pytest.approx(GRIP.closed_deg, abs=1.0)
    # what ended the run is the one event, at the last cycle
    assert r.telemetry.events == [(r.telemetry.t_s[-1], "fault", r.stopped)]


def test_after_a_miss_the_trunk_holds_at_the_grasp_torque_on(missed):
    # it never lifted: the last goal is the grasp pose, the chain is there and stays there
    assert np.abs(JM.to_angles(missed.last_sent) - GRASP).max() < 2 * RAD_PER_TICK
    assert (missed.goal == missed.last_sent).all()
    assert np.abs(missed.present - missed.goal).max() <= 2
    assert all(missed.torque)
    tel = missed.report.telemetry
    assert tel.t_s[-1] < missed.report.ease_in_s + CLOSE_S + 1.0  # stopped at the close


# -- other ways a pinch ends -----------------------------------------------------------------


def test_a_stop_during_the_close_is_an_interruption_not_a_miss():
    """Ctrl-C while the fingers close on nothing: the run brakes and holds, and says it was
    interrupted (exit 130), not that the food was missed (exit 6): a stopped gripper is not
    checked."""
    fed = feed(None, stop_at=CLOSE_S + 0.1)
    r = fed.report
    assert r.interrupted and r.stopped == "test stop" and r.gripper_missed is False
    assert fed.driver.checks == []
    assert [k for _, k, _ in r.telemetry.events] == ["stop"]
    assert r.telemetry.phase[-1] == "stopping"
    assert np.abs(JM.to_angles(fed.goal) - GRASP).max() < 2 * RAD_PER_TICK
    assert (fed.goal == fed.last_sent).all() and all(fed.torque)


def test_a_gripper_that_stops_answering_stops_the_feed_naming_it_not_as_a_miss():
    """Unplugged in the mouth before it opens: the feed stops (the food cannot be let go),
    blames the gripper's servo, and the trunk holds in the mouth."""
    fed = feed(FOOD_M, faults=f"unplug:{GRIP.id}@2.0")
    r = fed.report
    assert not r.completed and not r.interrupted and r.gripper_missed is False
    assert f"servo {GRIP.id}" in r.stopped and "the gripper" in r.stopped
    assert [k for _, k, _ in r.telemetry.events] == ["fault"]
    assert [c["result"] for c in fed.driver.checks] == ["holding"]
    assert np.abs(JM.to_angles(fed.goal) - MOUTH).max() < 2 * RAD_PER_TICK
    assert np.abs(fed.present - fed.goal).max() <= 2 and all(fed.torque)


def test_a_motion_without_a_gripper_column_leaves_the_fingers_where_they_are():
    """An older motion file (no gripper column) replayed on a trunk with a gripper: the fingers
    are not moved, and the run plays to the end."""
    plan = pinch(with_gripper=False)
    with rig(None) as (bus, chain, clock):
        driver = GripperDriver(bus, GRIP, plan, close_ends(plan, GRIP), clock)
        report = Controller(bus, JM, clock, SPEED, ACCEL, gripper=driver).run(plan)
        goals = chain.received_goals[GRIP.id]
        fingers = deg(chain.servo(GRIP.id).get("Present Position"))
    assert report.completed and report.stopped is None
    assert goals == [] and fingers == pytest.approx(0.0, abs=0.5)


# -- a stop after the wait -------------------------------------------------------------------


def line_lost(chain) -> None:
    chain.faults.drop_next = 10**6  # no servo answers any more; goals still get through


@pytest.mark.parametrize("kind", ["stop", "line lost"])
def test_a_stop_after_the_wait_brakes_from_where_the_plan_has_got_to(kind, held):
    """The wait at the close shifts the rest of the plan: a stop (or a lost line) in the lift
    brakes exactly as it would have at the same point of the plan without a wait."""
    lead = held.report.ease_in_s
    # the run's last cycle, and the last one it would have had without the wait
    last = round(held.report.telemetry.t_s[-1] / DT)
    wait = (last - math.floor((lead + END_S + 1e-9) / DT)) * DT
    assert wait > 0.2
    in_plan = 1.4  # the lift under way

    def run(plan_gripper: bool, at: float):
        plan = pinch(with_gripper=plan_gripper)
        start = np.zeros((N, 2))
        start[3, 0] = math.radians(8.0)
        with rig(FOOD_M, start) as (bus, chain, clock):
            driver = (
                GripperDriver(bus, GRIP, plan, close_ends(plan, GRIP), clock)
                if plan_gripper
                else None
            )
            c = Controller(bus, JM, clock, SPEED, ACCEL, ControllerSettings(), gripper=driver)

            def on_cycle(t, q, phase):
                if t >= at - 1e-9 and not c.stop.is_set():
                    if kind == "stop":
                        c.stop.set("test stop")
                    elif chain.faults.drop_next == 0:
                        line_lost(chain)

            c.on_cycle = on_cycle
            report = c.run(plan)
            k0 = int(np.searchsorted(report.telemetry.t_s, at - 1e-9))
            sent = np.array([[g for _, g in chain.received_goals[int(i)]] for i in JM.ids]).T
            return report, report.telemetry.goal[k0:], sent[-1]

    waited, after_wait, held_at = run(True, lead + in_plan + wait)
    plain, no_wait, plain_held_at = run(False, lead + in_plan)
    assert waited.stopped is not None and waited.stopped == plain.stopped
    assert waited.interrupted == plain.interrupted == (kind == "stop")
    assert "stopping" in waited.telemetry.phase
    assert after_wait.shape == no_wait.shape
    assert np.abs(after_wait - no_wait).max() < 1e-9
    assert (held_at == plain_held_at).all()
