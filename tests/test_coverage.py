"""Coverage of the feeding planner (issue #9): where the independent solver (tests/oracle/) finds
a grasp pose and the resting trunk is clear, the planner plans; where it refuses, it says why.

- `grasp_search` (the least-squares grasp-pose search) finds the grasps the thesis's goal IK
  cannot: at the edge of reach (the point two segments back cannot be straight above the tip)
  and wraps whose thesis layout is out of reach; each such plan's grasp pose passes the
  oracle's own acceptance test, and the whole plan its motion check.
- Hypothesis, over easy placements (in front of the root, mid-height, both trunks, pinch and
  wrap): wherever the oracle finds a pose and the resting trunk is clear, a plan comes back.
- Every refusal over placements anywhere in front of the root (many out of reach) is a
  PlanError whose ``reason`` is one of the documented ones and says what was tried.
- The start check (tests/oracle/start.py) and the planner agree: a resting trunk inside the
  `--at` table is `rest_blocked`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from oracle import collision as co
from oracle import grasp_pose, motion
from oracle.spec import load_spec
from oracle.start import rest_why_not

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import TABLE_EDGE_MARGIN_M, load_foods
from trunkbot.errors import PlanError

TRUNKS = {"thesis": None, "prototype8": "prototype8"}
FOODS = load_foods()
REASONS = {"out_of_reach", "no_path", "rest_blocked", "no_hold", "mouth_unreachable",
           "unsafe_load", "limits", "too_short_to_wrap"}
SETTINGS = settings(max_examples=6, deadline=None, derandomize=True,
                    phases=(Phase.explicit, Phase.reuse, Phase.generate),
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

_cache: dict = {}


def _trunk(name: str):
    if name not in _cache:
        _cache[name] = (trunkbot.load(TRUNKS[name]).model, load_spec(TRUNKS[name]))
    return _cache[name]


def _scene(pos: np.ndarray, radius: float) -> co.Scene:
    """The `--at` scene, in the oracle's terms: a table at the food's bottom, its edge
    TABLE_EDGE_MARGIN_M in front of the food."""
    return co.Scene(float(pos[2] - radius), float(pos[0] - radius - TABLE_EDGE_MARGIN_M),
                    pos, radius)


def _plan(trunk: str, kind: str, pos: np.ndarray):
    model, _ = _trunk(trunk)
    return plan_feed(model, kind, pos, options=FeedOptions(load_check="off"))


def _check(spec, plan, pos: np.ndarray, radius: float) -> None:
    """The oracle's motion check, no contact (clearance 0; the margin is the quality tests')."""
    traj = plan.trajectory
    phases = [(p.name, p.start_s, p.end_s) for p in traj.phases]
    res = motion.check(dataclasses.replace(spec, clearance_m=0.0), traj.times, traj.angles,
                       _scene(pos, radius), plan.grasp, phases[0][2], phases)
    assert res.faults == [], res.faults


def _grasp_pose_of(plan) -> np.ndarray:
    traj = plan.trajectory
    k = int(np.argmin(np.abs(traj.times - traj.phases[0].end_s)))
    return traj.angles[k]


# Placements where the thesis's own goals give no clear grasp (found by benchmarks/feeding.py):
# a nut at the edge of reach, off to the side; a wrap whose thesis layout is out of reach.
HARD = [
    ("thesis", "nut", (0.311450, 0.679640, -0.343364)),
    ("thesis", "cabbage", (0.331095, 0.0, -0.620803)),
]


@pytest.mark.timeout(300)
@pytest.mark.parametrize(("trunk", "kind", "at"), HARD, ids=[f"{t}-{k}" for t, k, _ in HARD])
def test_the_grasp_search_plans_where_the_thesis_goals_give_no_clear_pose(trunk, kind, at):
    _, spec = _trunk(trunk)
    pos = np.array(at)
    radius = FOODS.foods[kind].radius_m
    plan = _plan(trunk, kind, pos)
    # the plan's grasp pose is a grasp by the oracle's own definition, at its clearance
    prob = grasp_pose._Problem(spec, _scene(pos, radius), plan.grasp)
    assert prob.why_not(_grasp_pose_of(plan)) == ""
    _check(spec, plan, pos, radius)


easy = st.one_of(
    st.tuples(st.sampled_from(tuple(TRUNKS)), st.sampled_from(("nut", "banana", "carrot")),
              st.floats(0.3, 0.5), st.floats(-0.2, 0.2), st.floats(-0.75, -0.55)),
    st.tuples(st.just("thesis"), st.sampled_from(("apple", "cabbage")),
              st.floats(0.3, 0.45), st.floats(-0.2, 0.2), st.floats(-0.7, -0.5)),
)


@pytest.mark.timeout(600)
@SETTINGS
@given(easy)
def test_an_easy_placement_with_a_grasp_pose_plans(p) -> None:
    trunk, kind, x, y, z = p
    _, spec = _trunk(trunk)
    pos = np.array([x, y, z]) * spec.length
    food = FOODS.foods[kind]
    scene = _scene(pos, food.radius_m)
    if rest_why_not(spec, scene) or not grasp_pose.solve(spec, scene, food.grasp).found:
        return  # no feed possible there: the refusal tests cover it
    plan = _plan(trunk, kind, pos)
    _check(spec, plan, pos, food.radius_m)


anywhere = st.tuples(st.sampled_from(tuple(TRUNKS)), st.sampled_from(tuple(FOODS.foods)),
                     st.floats(0.05, 1.1), st.floats(-1.0, 1.0), st.floats(-1.1, 0.0))


@pytest.mark.timeout(600)
@SETTINGS
@given(anywhere)
def test_every_refusal_names_a_documented_reason_and_what_was_tried(p) -> None:
    trunk, kind, x, y, z = p
    _, spec = _trunk(trunk)
    pos = np.array([x, y, z]) * spec.length
    try:
        _plan(trunk, kind, pos)
    except PlanError as exc:
        assert exc.reason in REASONS, exc
        assert str(exc).strip() and "\n" not in str(exc)
        if exc.reason in ("out_of_reach", "no_path", "rest_blocked"):
            assert exc.tried, f"{exc.reason} without what was tried: {exc}"


def test_a_resting_trunk_inside_the_table_is_not_a_feasible_placement_and_is_refused():
    _, spec = _trunk("thesis")
    pos = np.array([0.083611, 0.071044, -0.594282])  # the --at table reaches under the root
    radius = FOODS.foods["apple"].radius_m
    assert "into the table" in rest_why_not(spec, _scene(pos, radius))
    with pytest.raises(PlanError) as exc:
        _plan("thesis", "apple", pos)
    assert exc.value.reason == "rest_blocked"
    clear = np.array([0.35, 0.05, -0.6]) * spec.length  # the food well out in front
    assert rest_why_not(spec, _scene(clear, FOODS.foods["nut"].radius_m)) == ""


# High tables near the root (z > -0.35 L): at the top of reach no pose is the full approach
# height above the grasp, and the grasp a start gives may have no way down where another
# start's has (benchmarks/results/feeding.md). None of these placements was tuned for. Where
# the oracle finds a grasp pose and the resting trunk is not in the table (within its
# clearance, the feed moves clear first), the planner plans, and the plan is clean: no
# refusal at all, neither `out_of_reach` nor `no_path` (every feasible placement of the
# benchmark plans).
high = st.one_of(
    st.tuples(st.sampled_from(tuple(TRUNKS)), st.sampled_from(("nut", "banana", "carrot")),
              st.floats(0.22, 0.45), st.floats(-0.45, 0.45), st.floats(-0.35, -0.03)),
    st.tuples(st.just("thesis"), st.sampled_from(("apple", "cabbage")),
              st.floats(0.25, 0.5), st.floats(-0.45, 0.45), st.floats(-0.45, -0.2)),
)


@pytest.mark.timeout(900)
@SETTINGS
@given(high)
def test_over_a_high_table_a_grasp_pose_the_oracle_finds_the_planner_finds(p) -> None:
    trunk, kind, x, y, z = p
    _, spec = _trunk(trunk)
    pos = np.array([x, y, z]) * spec.length
    food = FOODS.foods[kind]
    scene = _scene(pos, food.radius_m)
    if "into the" in rest_why_not(spec, scene) or \
            not grasp_pose.solve(spec, scene, food.grasp).found:
        return  # no feed possible there: the resting trunk in the table, or no grasp pose
    plan = _plan(trunk, kind, pos)
    _check(spec, plan, pos, food.radius_m)
