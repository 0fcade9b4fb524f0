"""A resting trunk within the clearance of the table, not touching it (docs/planning.md, "A
resting trunk within the clearance"): the feed moves clear first and settles back last, and
on the way it never comes closer to the table than the resting trunk is. Measured by the
independent checker (tests/oracle/), not by the planner's own model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from oracle import collision as co
from oracle import motion
from oracle.kinematics import points
from oracle.spec import load_spec
from oracle.start import rest_why_not

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import load_foods
from trunkbot.errors import PlanError

FOODS = load_foods()
# thesis cabbages on the `--at` table near the root: the resting trunk 1.3 and 5.8 mm from
# the table top (benchmarks/results/feeding.md)
NEAR = [("cabbage", (0.165548, 0.0, -0.496643)), ("cabbage", (0.176405, 0.396351, -0.458034))]


@pytest.fixture(scope="module")
def thesis():
    return trunkbot.load(None).model, load_spec(None)


def _scene(pos: np.ndarray, radius: float) -> co.Scene:
    # the `--at` table: its top at the food's bottom, its edge 3 cm in front of the food
    return co.Scene(float(pos[2] - radius), float(pos[0] - radius - 0.03), pos, radius)


def _table_gaps(spec, traj, scene: co.Scene) -> tuple[np.ndarray, np.ndarray]:
    """(times, the flesh's smallest gap to the table) at every control cycle."""
    tc = motion.control_times(traj.times, spec.rate_hz)
    q = motion.sample(traj.times, traj.angles, tc)
    fl = co.flesh(spec)
    c = fl.centres(points(spec, q))
    gap = co.table_distance(c, scene.table_top, scene.table_edge) - fl.radius
    return tc, gap.min(axis=1)


@pytest.mark.parametrize(("kind", "at"), NEAR)
def test_a_resting_trunk_near_the_table_moves_clear_first_never_closer(thesis, kind, at):
    model, spec = thesis
    pos = np.array(at)
    food = FOODS.foods[kind]
    scene = _scene(pos, food.radius_m)
    why = rest_why_not(spec, scene)
    assert "from the table" in why, why  # within the clearance, not in the table
    plan = plan_feed(model, kind, pos, options=FeedOptions(load_check="off"))
    tc, gap = _table_gaps(spec, plan.trajectory, scene)
    at_rest = float(gap[0])
    assert 0.0 < at_rest < spec.clearance_m
    # never closer to the table than the resting trunk is, at any control cycle
    assert gap.min() >= at_rest - 1e-6, (gap.min(), at_rest)
    # clear by the full clearance before the grasp, and until the food is eaten
    phases = plan.trajectory.phases
    first = tc[np.flatnonzero(gap >= spec.clearance_m - 1e-6)[0]]
    assert first < phases[0].end_s
    middle = (tc > first) & (tc <= phases[1].end_s)
    assert gap[middle].min() >= spec.clearance_m - 1e-6
    # the whole plan passes the checker (every kind of clearance, every limit)
    ph = [(p.name, p.start_s, p.end_s) for p in phases]
    res = motion.check(spec, plan.trajectory.times, plan.trajectory.angles, scene, plan.grasp,
                       ph[0][2], ph)
    assert res.faults == [], res.faults
    # and says so: the JSON's rest clearance, a warning naming the table
    js = plan.to_json()
    assert js["rest_clearance_m"] == pytest.approx(at_rest, abs=5e-4)
    assert any("resting trunk" in w and "table" in w for w in js["warnings"])
    assert [k["name"] for k in js["key_poses"]][:2] == ["rest", "moved clear"]


def test_the_checker_faults_a_plan_that_starts_by_moving_closer(thesis):
    """The checker's rule: a relaxed start that first moves toward the table is a fault."""
    model, spec = thesis
    kind, at = NEAR[0]
    pos = np.array(at)
    scene = _scene(pos, FOODS.foods[kind].radius_m)
    plan = plan_feed(model, kind, pos, options=FeedOptions(load_check="off"))
    traj = plan.trajectory
    ph = [(p.name, p.start_s, p.end_s) for p in traj.phases]
    moved = next(k.t_s for k in plan.key_poses if k.name == "moved clear")
    # the same plan, its first stretch bent toward the table: away from 'moved clear' first
    angles = traj.angles.copy()
    first = traj.times <= moved
    rest, clear = angles[0], angles[np.flatnonzero(first)[-1]]
    s = traj.times[first] / moved  # 0 … 1 along the first stretch
    bump = np.sin(np.pi * s)[:, None, None] * 0.5 * (rest - clear)[None]
    angles[first] = angles[first] + bump
    _, gap = _table_gaps(spec, dataclasses.replace(traj, angles=angles), scene)
    assert gap.min() < gap[0] - 1e-4  # it does come closer than at rest
    loose = dataclasses.replace(spec, velocity=np.full_like(spec.velocity, np.inf),
                                acceleration=np.full_like(spec.acceleration, np.inf))
    res = motion.check(loose, traj.times, angles, scene, plan.grasp, ph[0][2], ph)
    assert any("the resting trunk has" in f for f in res.faults), res.faults
    # and a plan that never moves clear: the rest pose held for the whole first phase
    still = traj.angles.copy()
    before = traj.times < ph[0][2]
    still[before] = traj.angles[0]
    res = motion.check(loose, traj.times, still, scene, plan.grasp, ph[0][2], ph)
    assert any("never moves clear" in f for f in res.faults), res.faults


def test_a_resting_trunk_touching_the_table_is_still_refused(thesis):
    model, spec = thesis
    pos = np.array([0.165548, 0.0, -0.372482])  # an apple: P6 2 mm into its table at rest
    scene = _scene(pos, FOODS.foods["apple"].radius_m)
    assert "into the table" in rest_why_not(spec, scene)
    with pytest.raises(PlanError) as exc:
        plan_feed(model, "apple", pos, options=FeedOptions(load_check="off"))
    assert exc.value.reason == "rest_blocked"


def test_the_relaxed_world_asks_no_more_than_the_rest_pose_keeps_and_no_less(thesis):
    """`World.relaxed_at`: at rest every margin is >= 0 (the table's worst exactly 0); a pose
    nearer the table than rest is not clear in it; obstacles clear at rest keep theirs."""
    from trunkbot.behaviors.foods import Table
    from trunkbot.motion import keyframes as kf
    from trunkbot.planning.collision import Ball, World

    model, _ = thesis
    rest = kf.load_keyframes().rest_pose(model)
    head = Ball("the head", np.array([-0.45, 0.0, 0.10]), 0.25)
    far = World(model, Table(-5.0, None), [head], 0.010)
    gap = float(far.margins(rest[None]).table[0].min())
    # a floor the resting trunk's flesh is 4 mm above (6 mm short of the clearance)
    world = World(model, Table(-5.0 + gap + 0.006, None), [head], 0.010)
    assert float(world.margins(rest[None]).table[0].min()) == pytest.approx(-0.006, abs=1e-9)
    relaxed = world.relaxed_at(rest)
    m = relaxed.margins(rest[None])
    assert m.table[0].min() == pytest.approx(0.0, abs=1e-9)
    assert m.balls[0].min() == pytest.approx(world.margins(rest[None]).balls[0].min())
    lower = rest.copy()
    lower[0, 1] += 0.01  # the root pitched: the trunk swings, its lowest flesh moves
    d_world = float(world.margins(lower[None]).table[0].min() -
                    world.margins(rest[None]).table[0].min())
    # whichever way it moved, the relaxed margin follows the plain one shifted by 6 mm
    assert float(relaxed.margins(lower[None]).table[0].min()) == pytest.approx(d_world,
                                                                               abs=1e-9)
