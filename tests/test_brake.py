"""The brake after Ctrl-C or a fault: along the planned path, jerk-limited, every joint stopping
together, and never into the table the plan kept clear of.

The offline tests run the brake's goals through the real `SafetyStage` (what the bus would be
sent); the last one runs a feed on the emulated chain, interrupts it near the table and checks
what the servos did with the kinematic simulator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import load_scene
from trunkbot.brake import JointBrake, PathBrake, brake_for
from trunkbot.controller import Controller, ControllerSettings
from trunkbot.dry_run import dry_run_bus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.safety import SafetyStage, stage_limits
from trunkbot.sim.world import SceneSpec, simulate

TRUNK = trunkbot.load()
CFG = TRUNK.config
DT = 0.01
SPEED, ACCEL = stage_limits(CFG)
DECEL = np.minimum(ACCEL, math.radians(240.0))


@pytest.fixture(scope="module", params=["apple"])
def feed_plan(request):
    return plan_feed(TRUNK.model, request.param, scene=load_scene("table"),
                     options=FeedOptions(load_check="warn"))


@pytest.fixture(scope="module", params=["nut", "apple"])
def any_feed_plan(request):
    """A pinch and a wrap: a constant-deceleration brake per joint put both about 5 mm into
    the table (stopped on the way down to the food)."""
    return plan_feed(TRUNK.model, request.param, scene=load_scene("table-mirrored"),
                     options=FeedOptions(load_check="warn"))


def table_depth(angles: np.ndarray, table) -> tuple[float, int]:
    """How deep (m) the deepest sphere of any pose (T, N, 2) sinks into the table, and where."""
    worst, where = -math.inf, -1
    for k, q in enumerate(angles):
        d = float(-table.clearance(TRUNK.model.fk(q), TRUNK.model.radii).min())
        if d > worst:
            worst, where = d, k
    return worst, where


def braked(plan, t_stop: float) -> np.ndarray:
    """Play ``plan`` through the stage up to ``t_stop``, then brake: the goals sent (T, N, 2),
    before their rounding to ticks."""
    stage = SafetyStage(JointMap.from_config(CFG), SPEED, ACCEL)
    stage.reset(plan.angles[0])
    sent = []
    t = 0.0
    while t < t_stop - 1e-9:
        stage.limit(plan.sample(t), DT, t)
        sent.append(stage.previous)
        t += DT
    brake = brake_for(plan, t - DT, stage.previous, stage.velocity, DECEL)
    assert isinstance(brake, PathBrake)
    for i in range(1, 1000):
        goal, rest = brake.goal(i * DT)
        stage.limit(goal, DT, t)
        sent.append(stage.previous)
        if rest and not np.any(stage.velocity):
            break
    else:
        pytest.fail("the brake never came to rest")
    return np.array(sent)


def test_braking_anywhere_in_a_feed_stays_as_clear_of_the_table_as_the_plan(any_feed_plan):
    feed_plan = any_feed_plan
    plan = feed_plan.trajectory
    planned, _ = table_depth(plan.angles[::5], feed_plan.table)
    # every 0.25 s of the motion, and densely where the trunk is closest to the table
    _, k_close = table_depth(plan.angles, feed_plan.table)
    t_close = float(plan.times[k_close])
    stops = sorted(set(np.round(np.r_[np.arange(0.3, plan.end_s, 0.25),
                                      np.linspace(t_close - 1.0, t_close, 11)], 2)))
    for t_stop in stops:
        if not 0.1 < t_stop < plan.end_s:
            continue
        depth, k = table_depth(braked(plan, t_stop)[-200:], feed_plan.table)
        # a pose on the path is as clear as the plan (plus a tick of rounding, 0.1 mm)
        assert depth <= max(planned, 0.0) + 1e-4, (t_stop, depth, k)


def test_the_path_brake_stops_every_joint_at_once_and_jerk_limited(feed_plan):
    plan = feed_plan.trajectory
    t_stop = 3.0
    goals = braked(plan, t_stop)[int(t_stop / DT) - 2:]
    v = np.diff(goals, axis=0) / DT  # (T-1, N, 2)
    a = np.diff(v, axis=0) / DT
    moving = np.abs(v) > 1e-6  # rad/s: still moving at all
    last_moving = np.array([np.flatnonzero(moving[:, j, ax]).max(initial=-1)
                            for j in range(CFG.n_joints) for ax in (0, 1)])
    started = last_moving[last_moving >= 0]
    assert started.size > 4
    # synchronised: every joint that was moving comes to rest within 2 cycles of the others
    speeds = np.abs(v).max(axis=0).ravel()
    fast = last_moving[speeds > math.radians(5)]
    assert fast.max() - fast.min() <= 2, fast
    # within the deceleration limit at every cycle (rounding of the ticks aside)
    assert (np.abs(a) <= ACCEL[None] * 1.0001).all()
    # and the brake itself is jerk-limited: its deceleration grows over its jerk time, not
    # in one cycle (the first braking cycle decelerates less than a fifth of the limit)
    brake = PathBrake(plan, t_stop - DT, DECEL)
    s = np.array([brake.path_time(i * DT) for i in range(4)])
    sdd = np.diff(s, 2) / DT ** 2
    full = 1.0 / max(float((np.abs(np.gradient(plan.sample(np.linspace(t_stop, t_stop + 1, 201)),
                                               np.linspace(t_stop, t_stop + 1, 201), axis=0))
                            / DECEL[None]).max()), 1e-9)
    assert abs(sdd[0]) < 0.25 * full


def test_off_the_path_the_joint_brake_stops_every_joint_together():
    rng = np.random.default_rng(3)
    v = rng.uniform(-1.0, 1.0, (CFG.n_joints, 2))
    brake = JointBrake(np.zeros((CFG.n_joints, 2)), v, DECEL)
    goals = np.array([brake.goal(i * DT)[0] for i in range(int(brake.duration_s / DT) + 4)])
    speed = np.abs(np.diff(goals, axis=0)) / DT
    # every DOF still moves until the last cycles, none stops early (time-synchronised)
    assert (speed[-int(0.1 / DT) - 4] > 1e-6).all()
    assert brake.goal(brake.duration_s + 1.0)[1]
    assert np.abs(np.diff(goals[-3:], axis=0)).max() < 1e-9


def test_a_ctrl_c_near_the_table_brakes_clear_of_it_and_holds_on_the_emulator(feed_plan):
    plan = feed_plan.trajectory
    _, k_close = table_depth(plan.angles, feed_plan.table)
    t_stop = max(float(plan.times[k_close]) - 0.6, 0.2)
    with dry_run_bus(CFG, start_angles=plan.angles[0]) as dr:
        ctl = Controller(dr.bus, dr.joint_map, dr.clock, SPEED, ACCEL, ControllerSettings())
        ctl.on_cycle = lambda t, q, ph: ctl.stop.set("interrupted by Ctrl-C") if (
            t >= t_stop) else None
        report = ctl.run(plan)
        dr.clock.sleep(1.0)
        dr.chain.update()
        goal = np.array([dr.chain.servo(int(i)).get("Goal Position") for i in dr.joint_map.ids])
        torque = [dr.chain.servo(int(i)).torque_on for i in dr.joint_map.ids]
        present = dr.bus.read_present()
    assert report.interrupted and "stopping" in report.telemetry.phase
    scene = SceneSpec(food_position=feed_plan.food_start_m, food_radius_m=0.04,
                      mouth=feed_plan.mouth_m, table=feed_plan.table)
    world = simulate(TRUNK.model, report.telemetry.t_s, report.telemetry.goal, scene)
    assert world.table_contact is None
    # holding: the last goal sent stays the goal, torque on, the chain where it stopped
    assert goal.tolist() == dr.joint_map.to_ticks(report.telemetry.goal[-1]).tolist()
    assert all(torque)
    assert np.abs(present - goal).max() <= 3
