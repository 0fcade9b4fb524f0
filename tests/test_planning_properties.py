"""Property tests of the feeding planner (issue #9) over random placements and random scenes,
on the default trunk and prototype8, measured by the independent checker in tests/oracle/:

- every plan returned touches nothing: no flesh sample (tapered capsules, checked at every
  control cycle) in the table, another item, the head spheres or itself, nor — before the
  grasp, except the grasping flesh — in the food; it stays within the joint limits, is timed
  within the velocity and acceleration limits and takes the food from the side the thesis says
  (left for y >= 0);
- and it keeps the margin: all those clearances at least `planning.clearance_m` (10 mm when
  absent), the grasp's contact with the food excepted — at every control cycle, and between
  cycles (the plan checked again at four times the control rate);
- it is within every servo's velocity and acceleration limit as the controller plays it
  (finite differences at the control rate, no tolerance);
- and it has no back-and-forth near a goal (`oracle.motion.goal_reversals`: in the last 20 %
  of a scene no servo's velocity changes sign with more than 2 °/s and 1° of travel on both
  sides without the motion coming to rest between);
- every refusal is a PlanError carrying a non-empty machine-readable ``reason``.

Example counts are small (each example plans a whole feed): the whole file runs in well under
two minutes on the 2-core CI machine. Shrinking is off for the same reason: a failure prints the
example that failed as drawn.
"""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st
from oracle import collision as co
from oracle import motion
from oracle.spec import load_spec

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import Item, Scene, Table, load_foods
from trunkbot.errors import PlanError

TRUNKS = {"thesis": None, "prototype8": "prototype8"}  # built-in configs
FOODS = load_foods()
KINDS = tuple(FOODS.foods)
OLD_PLANNER = importlib.util.find_spec("trunkbot.planning") is None
old_planner_fails = pytest.mark.xfail(
    OLD_PLANNER, strict=False,
    reason="the keyframe planner on main (no trunkbot.planning yet) passes the table closer "
    "than planning.clearance_m, ignores other items and refuses without a reason (issue #9)")
DENSE = 4  # clearance checked again at this many times the control rate: between cycles
# Placements where the planner once broke these rules (benchmarks/results/feeding.md, issue
# #9), as fractions of the trunk's length: a plan 3.3x over the acceleration limit (the thesis
# nut), prototype8 curls 6-9.5 mm close to themselves (flesh sampled too sparsely, a pair at
# the edge of the non-adjacent rule), a cabbage 2.7x over.
KNOWN = [("thesis", "nut", 0.33031, -0.76483, -0.40288), ("prototype8", "nut", 0.4, 0.0, -0.6),
         ("prototype8", "banana", 0.4, 0.0, -0.45),
         ("prototype8", "carrot", 0.25245, 0.53293, -0.32733)]

PROPERTY = settings(max_examples=5, deadline=None, derandomize=True,
                    phases=(Phase.explicit, Phase.reuse, Phase.generate),
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

_cache: dict = {}


def _trunk(name: str):
    if name not in _cache:
        _cache[name] = (trunkbot.load(TRUNKS[name]).model, load_spec(TRUNKS[name]))
    return _cache[name]


def _check_plan(spec, plan, food_at: np.ndarray, radius: float, table: Table,
                others: tuple = (), margin: bool = False) -> None:
    """No contact (``margin``: no closer than the trunk's clearance), within every limit."""
    if not margin:
        spec = dataclasses.replace(spec, clearance_m=0.0)
    traj = plan.trajectory
    phases = [(p.name, p.start_s, p.end_s) for p in traj.phases]
    scene = co.Scene(table.top_z_m, table.edge_x_m, food_at, radius, others)
    res = motion.check(spec, traj.times, traj.angles, scene, plan.grasp, phases[0][2], phases)
    assert res.faults == [], res.faults
    # as the controller plays it, within every limit (the check above allows 1 % / 5 %)
    assert res.velocity_fraction <= 1.0 + 1e-9, res.velocity_fraction
    assert res.acceleration_fraction <= 1.0 + 1e-9, res.acceleration_fraction
    # clear between the control cycles too: the clearances at DENSE times the rate
    dense = dataclasses.replace(spec, rate_hz=spec.rate_hz * DENSE,
                                velocity=np.full_like(spec.velocity, np.inf),
                                acceleration=np.full_like(spec.acceleration, np.inf))
    between = motion.check(dense, traj.times, traj.angles, scene, plan.grasp, phases[0][2],
                           phases)
    assert between.faults == [], between.faults
    goal = motion.goal_reversals(traj.times, traj.angles, spec, phases)
    assert goal.moving == 0, goal.where
    assert plan.side == ("left" if food_at[1] >= 0 else "right")


def _refusal_has_reason(exc: PlanError) -> None:
    reason = getattr(exc, "reason", None)
    assert isinstance(reason, str) and reason.strip(), f"no reason on: {exc}"


placement = st.tuples(st.sampled_from(tuple(TRUNKS)), st.sampled_from(KINDS),
                      st.floats(0.2, 0.6), st.floats(-0.25, 0.25), st.floats(-0.9, -0.45))


def _plan_at(trunk: str, kind: str, x: float, y: float, z: float):
    model, spec = _trunk(trunk)
    pos = np.array([x, y, z]) * spec.length
    return spec, pos, plan_feed(model, kind, pos, options=FeedOptions(load_check="off"))


def _at_placement(p, margin: bool) -> None:
    trunk, kind, x, y, z = p
    try:
        spec, pos, plan = _plan_at(trunk, kind, x, y, z)
    except PlanError:
        return  # refusals: their own test
    _check_plan(spec, plan, pos, FOODS.foods[kind].radius_m, plan.table, margin=margin)


@pytest.mark.timeout(150)
@old_planner_fails
@PROPERTY
@given(placement)
def test_every_plan_at_a_placement_touches_nothing_and_is_within_limits(p) -> None:
    _at_placement(p, margin=False)


@pytest.mark.timeout(240)
@old_planner_fails
@PROPERTY
@given(placement)
@example(KNOWN[0]).via("a known failure")
@example(KNOWN[1]).via("a known failure")
@example(KNOWN[2]).via("a known failure")
@example(KNOWN[3]).via("a known failure")
def test_every_plan_at_a_placement_keeps_the_clearance_margin(p) -> None:
    _at_placement(p, margin=True)


@pytest.mark.timeout(150)
@old_planner_fails
@PROPERTY
@given(placement)
def test_every_refusal_at_a_placement_carries_a_reason(p) -> None:
    try:
        _plan_at(*p)
    except PlanError as exc:
        _refusal_has_reason(exc)


@st.composite
def scenes(draw):
    """A table at a random height with 2-4 items on it, anywhere (some out of reach)."""
    trunk = draw(st.sampled_from(tuple(TRUNKS)))
    length = _trunk(trunk)[1].length
    top = draw(st.floats(-0.9, -0.45)) * length
    edge = draw(st.floats(0.1, 0.35)) * length
    items: list[Item] = []
    want = draw(st.integers(2, 4))
    for _ in range(3 * want):  # an item drawn onto another is skipped
        if len(items) == want:
            break
        kind = draw(st.sampled_from(KINDS))
        r = FOODS.foods[kind].radius_m
        x = edge + r + draw(st.floats(0.0, 0.9)) * length
        y = draw(st.floats(-0.6, 0.6)) * length
        pos = np.array([x, y, top + r])
        if all(np.linalg.norm(pos - it.position_m) > r + FOODS.foods[it.kind].radius_m + 0.03
               for it in items):
            items.append(Item(kind, pos))
    return trunk, Scene("random", "hypothesis", Table(top, edge), tuple(items))


def _plan_scene(trunk: str, scene: Scene):
    model, spec = _trunk(trunk)
    target = scene.items[0]
    plan = plan_feed(model, target.kind, scene=scene, options=FeedOptions(load_check="off"))
    return spec, target, plan


def _in_scene(s, margin: bool) -> None:
    trunk, scene = s
    try:
        spec, target, plan = _plan_scene(trunk, scene)
    except PlanError:
        return
    others = tuple((it.position_m, FOODS.foods[it.kind].radius_m) for it in scene.items[1:])
    _check_plan(spec, plan, target.position_m, FOODS.foods[target.kind].radius_m, scene.table,
                others, margin=margin)


@pytest.mark.timeout(150)
@old_planner_fails
@PROPERTY
@given(scenes())
def test_every_plan_in_a_scene_touches_nothing_and_is_within_limits(s) -> None:
    _in_scene(s, margin=False)


@pytest.mark.timeout(150)
@old_planner_fails
@PROPERTY
@given(scenes())
def test_every_plan_in_a_scene_keeps_the_clearance_margin(s) -> None:
    _in_scene(s, margin=True)


@pytest.mark.timeout(150)
@old_planner_fails
@PROPERTY
@given(scenes())
def test_every_refusal_in_a_scene_carries_a_reason(s) -> None:
    try:
        _plan_scene(*s)
    except PlanError as exc:
        _refusal_has_reason(exc)
