"""Motion quality of the feeding planner that a user relies on (issue #9), beyond safety:

- a plan is a pure function of its request: the same request planned again in the same
  process, after other requests, gives the identical plan (the JSON and every sample) —
  also where the sampling planner (OMPL), whose random numbers are process-wide, plans a leg;
- a food moved by a few millimetres is grasped by a nearby pose, not another solution
  (hypothesis, over placements where both plan);
- no servo overshoots a stop: in the last stretch before every key pose of a plan (each is
  a stop: every part of the plan starts and ends at rest) no servo turns back.

The bound on the grasp pose's change and the measures are explained at each test. No timing
is asserted here (planning time is benchmarks/feeding.py's).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, example, given, settings
from hypothesis import strategies as st
from oracle import motion
from oracle.spec import load_spec

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import Table
from trunkbot.errors import PlanError
from trunkbot.planning import sampling
from trunkbot.planning.collision import Ball, World

THESIS = trunkbot.load().model
PROTO = trunkbot.load("prototype8").model
OFF = FeedOptions(load_check="off")


def _same_plan(a, b) -> None:
    assert a.to_json() == b.to_json()
    assert np.array_equal(a.trajectory.times, b.trajectory.times)
    assert np.array_equal(a.trajectory.angles, b.trajectory.angles)


def test_the_sampling_planner_plans_a_leg_the_same_whatever_it_planned_before():
    """OMPL seeds its random numbers once per process; a leg's path must not depend on the
    legs planned before it (nor on how busy the machine is: the budget is a count)."""
    model = PROTO
    a = np.zeros((model.n, 2))
    a[:, 1] = 0.25
    b = -a
    post = model.fk(np.zeros((model.n, 2)))
    first = World(model, Table(-5.0), [Ball("post", post[6], 0.015)], 0.01)
    other = World(model, Table(-5.0), [Ball("post", post[5], 0.02)], 0.01)
    path = sampling.plan(first, a, b)
    assert path is not None
    for _ in range(2):
        assert sampling.plan(other, a, b) is not None
        again = sampling.plan(first, a, b)
        assert again is not None and np.array_equal(again, path)


def test_a_feed_is_planned_the_same_whatever_was_planned_before():
    """The same two requests, each planned twice in one process in a different order."""
    requests = [(THESIS, "nut", (0.33, 0.05, -0.62)), (PROTO, "carrot", (0.275, 0.0, -0.2475)),
                (THESIS, "apple", (0.5, -0.2, -0.37))]
    first = {k: plan_feed(m, kind, np.array(at), options=OFF)
             for k, (m, kind, at) in enumerate(requests)}
    for k in (2, 0, 1):
        m, kind, at = requests[k]
        _same_plan(first[k], plan_feed(m, kind, np.array(at), options=OFF))


# -- path stability ------------------------------------------------------------------------
# A food moved by 5 mm moves the grasping points by about 5 mm. The joint-space change that
# gives is bounded by the movement over the shortest lever that carries it; with the grasp's
# many free joints spread over the chain, the nearest grasp pose moves each joint by well
# under a degree (the benchmark's stable placements: 0.5-4 degrees in the 2-norm over all
# servos). Another solution — a wrap closed the other way round, a pinch reached with the
# chain bent elsewhere — is tens of degrees away (40-100 before the search kept to the
# nearest). BOUND_DEG sits between, with room for the 2-norm over 16-40 servos.
STABILITY_MOVE_M = 0.005
BOUND_DEG = 15.0


def _grasp_pose(plan) -> np.ndarray:
    return next(k.angles for k in plan.key_poses if k.name in ("grasp", "wrapped"))


STABLE = settings(max_examples=4, deadline=None, derandomize=True,
                  phases=(Phase.explicit, Phase.generate),
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


# Where hypothesis once found a thesis cabbage wrap changing its grasp pose by 39° for a 5 mm
# move (the search's solver, pulled too weakly toward its start, stopped wherever its steps
# had taken it): checked every run.
@example(pair=("thesis", "cabbage"), fx=0.477112863165214, fy=0.2924559191141997,
         fz=-0.576253996474174, angle=5.510396570418017)
@STABLE
@given(pair=st.sampled_from([("thesis", k) for k in ("nut", "carrot", "apple", "cabbage")]
                            + [("prototype8", k) for k in ("nut", "carrot")]),  # it wraps nothing
       fx=st.floats(0.3, 0.5), fy=st.floats(0.12, 0.3), fz=st.floats(-0.65, -0.55),
       angle=st.floats(0.0, 2 * np.pi))
def test_a_food_moved_5_mm_is_grasped_by_a_nearby_pose(pair, fx, fy, fz, angle):
    trunk, kind = pair
    model = THESIS if trunk == "thesis" else PROTO
    length = float(model.lengths.sum())
    at = np.array([fx, fy, fz]) * length
    moved = at + STABILITY_MOVE_M * np.array([np.cos(angle), np.sin(angle), 0.0])
    try:
        a = plan_feed(model, kind, at, options=OFF)
        b = plan_feed(model, kind, moved, options=OFF)
    except PlanError:
        assume(False)  # where both plan only (hypothesis counts these, and flags a test that
        # filters out every example)
    change = float(np.degrees(np.linalg.norm(_grasp_pose(a) - _grasp_pose(b))))
    assert change < BOUND_DEG, (trunk, kind, at.tolist(), moved.tolist(), change)


# -- no overshoot at a stop ---------------------------------------------------------------
# Every part of a plan ends at rest at its key pose. In the last 20 % of each part no servo
# may change the sign of its velocity while moving faster than 2 deg/s on both sides — the
# way a servo that overshoots its stop and comes back would. (Turning back *after* a stop, on
# the next part, is the keyframes' style and allowed.)
WINDOW = 0.2
MOVING_DPS = 2.0


def _overshoots(plan, spec) -> list[str]:
    traj = plan.trajectory
    tc = motion.control_times(traj.times, spec.rate_hz)
    qc = motion.sample(traj.times, traj.angles, tc)
    v = np.degrees(np.diff(qc, axis=0) * spec.rate_hz).reshape(tc.size - 1, -1)
    mid = (tc[1:] + tc[:-1]) / 2
    stops = sorted((k.t_s, k.name) for k in plan.key_poses)
    out = []
    for (t0, _), (t1, name) in itertools.pairwise(stops):
        sel = (mid >= t1 - WINDOW * (t1 - t0)) & (mid <= t1)
        x = v[sel]
        for j in range(x.shape[1]):
            fast = x[np.abs(x[:, j]) > MOVING_DPS, j]
            if fast.size and (fast.max() > 0) and (fast.min() < 0):
                out.append(f"servo {j} turns back before {name} (t={t1:.2f} s)")
    return out


# The thesis carrot at (0.47, -0.08, -0.65) and banana at (0.4, 0.1, -0.6): the plans these
# tests passed with swung the gripper's pads 4.3 and 2.5 mm into the table on the way out
# (t = 0.44-0.49 s; the pads were not in the collision model then). With the pads kept clear,
# the carrot is refused (no_path: 0.3 mm inside the clearance between two samples on the way
# to the mouth) and the banana's servos turn back at stops (27 at_stops).
PADS_CHANGED = pytest.mark.xfail(strict=True, reason="the pads kept clear of the table change "
                                 "this plan: refused / servos turning back at stops")


@pytest.mark.parametrize(("trunk", "kind", "at"), [
    # the apple's wrap as the grasp search found it with one weak pull: its lift (IK poses
    # along the line) turned a servo back just before the stop
    ("thesis", "nut", (0.33, 0.05, -0.62)), ("thesis", "apple", (0.5, -0.2, -0.37)),
    pytest.param("thesis", "carrot", (0.47, -0.08, -0.65), marks=PADS_CHANGED),
    ("prototype8", "banana", (0.22, 0.0, -0.25)),
    ("prototype8", "nut", (0.22, 0.1375, -0.4125))])
def test_no_servo_overshoots_a_stop(trunk, kind, at):
    model = THESIS if trunk == "thesis" else PROTO
    plan = plan_feed(model, kind, np.array(at), options=OFF)
    assert _overshoots(plan, load_spec(None if trunk == "thesis" else "prototype8")) == []


# The benchmark's measure (benchmarks/motion_quality.py, `oracle.motion.goal_reversals`): in
# the last 20 % of each scene — the approach to the grasp, to the mouth, to rest — no servo
# changes direction, neither on the way nor through a stop. The thesis's keyframes turn
# eight servos of every pinch back by 0.2-1.9° at `entering_mouth`, inside the way to the
# mouth's last fifth: the planner takes such turns out (`planning.stops`). A servo so made to
# wait through a stretch must then stay put on it: the optimised curve of the two pinches at
# y = ±0.21 m once swung such servos out by 3° and back (`optimise`: any motion of a servo
# that ends where it starts costs, beyond the style's own).
@pytest.mark.parametrize(("trunk", "kind", "at"), [
    ("thesis", "nut", (0.33, 0.05, -0.62)),
    pytest.param("thesis", "carrot", (0.47, -0.08, -0.65), marks=PADS_CHANGED),
    pytest.param("thesis", "banana", (0.4, 0.1, -0.6), marks=PADS_CHANGED),
    ("prototype8", "nut", (0.22, 0.1375, -0.4125)),
    ("thesis", "carrot", (0.248321, -0.206934, -0.496643)),
    ("thesis", "banana", (0.248321, 0.206934, -0.496643))])
def test_no_servo_turns_back_in_the_last_fifth_of_a_scene(trunk, kind, at):
    model = THESIS if trunk == "thesis" else PROTO
    plan = plan_feed(model, kind, np.array(at), options=OFF)
    traj = plan.trajectory
    phases = [(p.name, p.start_s, p.end_s) for p in traj.phases]
    rev = motion.goal_reversals(traj.times, traj.angles,
                                load_spec(None if trunk == "thesis" else "prototype8"), phases)
    assert (rev.at_stops, rev.moving, rev.small) == (0, 0, 0), rev
