"""The planner plans for the servos' static load (issue 10): grasp poses ranked by it, key
poses moved to ones the servos hold, paths bent below it (`trunkbot.planning.load_cost`).

The load check that the plan must pass (`trunkbot.behaviors.load.worst_load`, the refusing
default) stays the verdict; these tests measure with it, and with finite differences.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from oracle import load as ol
from test_planning_properties import _check_plan, _trunk, placement

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import Table, load_foods
from trunkbot.behaviors.load import gravity_torques, worst_load
from trunkbot.errors import PlanError
from trunkbot.motion.keyframes import load_keyframes
from trunkbot.planning import kinematics as kin
from trunkbot.planning import optimise as opt
from trunkbot.planning.collision import Held, World
from trunkbot.planning.load_cost import Loads

MODELS = {name: trunkbot.load(name).model for name in (None, "prototype8")}
KEYS = load_keyframes()


def _food(model, held, c, kg):
    if held is None or kg <= 0:
        return None
    if isinstance(held, Held):
        return kin.attached(c, held.hold - 1, held.offset)
    return np.broadcast_to(held, (c.points.shape[0], 3))


@pytest.mark.parametrize("name", list(MODELS), ids=["thesis", "prototype8"])
@pytest.mark.parametrize("carried", ["none", "held", "lying"])
def test_torques_are_the_load_checks_and_their_gradients_the_finite_differences(name, carried):
    model = MODELS[name]
    loads = Loads.of(model.config)
    rng = np.random.default_rng(3)
    q = rng.uniform(0.7 * model.lower(), 0.7 * model.upper(), (3, model.n, 2))
    held = {"none": None, "held": Held(model.n - 2, np.array([0.01, -0.02, 0.03]), 0.04),
            "lying": np.array([0.3, 0.1, -0.4])}[carried]
    kg = 0.0 if held is None else 0.25
    c = kin.chain(model, q)
    at = _food(model, held, c, kg)
    tau = loads.torques(c, kg, at)
    for k in range(q.shape[0]):
        ref = gravity_torques(model, q[k], loads.masses, kg, None if at is None else at[k],
                              loads.tip_kg)
        np.testing.assert_allclose(tau[k], ref, rtol=1e-9, atol=1e-9)
    w = rng.normal(size=q.shape)

    def total(qq):
        cc = kin.chain(model, qq)
        return float(np.sum(w * loads.torques(cc, kg, _food(model, held, cc, kg))))

    fd = np.zeros_like(q)
    for idx in np.ndindex(q.shape):
        d = np.zeros_like(q)
        d[idx] = 1e-6
        fd[idx] = (total(q + d) - total(q - d)) / 2e-6
    np.testing.assert_allclose(loads.weighted_gradient(c, w, kg, held), fd, atol=1e-6)
    # the per-servo Jacobian of the load fractions (the grasp search's and SLSQP's rows)
    rows = np.array([0, 1, 2 * model.n - 1])
    jac = loads.jacobian(model, q[0], rows, kg, held)
    for j in range(2 * model.n):
        d = np.zeros(2 * model.n)
        d[j] = 1e-6
        up = loads.fractions(model, (q[0].ravel() + d).reshape(1, model.n, 2), kg, held)
        dn = loads.fractions(model, (q[0].ravel() - d).reshape(1, model.n, 2), kg, held)
        np.testing.assert_allclose(jac[:, j], (up - dn).ravel()[rows] / 2e-6, atol=1e-6)


def _heavy_path_case(model, rng):
    """Rest, then a seeded random pose the servos cannot hold (three knots: the spline passes
    through it), then a light pose near rest: the knots of a path too heavy on the way."""
    rest = KEYS.rest_pose(model)
    loads = Loads.of(model.config)
    limit = model.config.mass.max_load_fraction
    for _ in range(10_000):  # about one in ten random poses is this heavy
        q = rng.uniform(model.lower(), model.upper())
        if loads.fractions(model, q[None]).max() > limit + 0.05:
            break
    end = np.clip(rest + rng.uniform(-0.1, 0.1, rest.shape), model.lower(), model.upper())
    return np.stack([rest, q, q, q, end])


@pytest.mark.parametrize("name", list(MODELS), ids=["thesis", "prototype8"])
@given(seed=st.integers(0, 10_000))
@settings(max_examples=4, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@example(seed=0)
def test_the_optimiser_bends_a_path_the_servos_cannot_hold_toward_their_limit(name, seed):
    """Paths the servos would not hold (seeded through a random heavy pose), optimised with
    the gravity-torque cost, stay clear and load the worst servo less than without it, by
    the load check on the curve sampled three times as densely as the optimiser's check;
    when the optimiser says the servos hold it, they do (at or below
    mass.max_load_fraction). (Not always: a random pose can be too far from any held way
    for its penalty rounds; the planner then keeps the load-blind path, and the load check
    refuses it.)"""
    model = MODELS[name]
    knots = _heavy_path_case(model, np.random.default_rng(seed))
    world = World(model, Table(-10.0), [], 0.0)  # nothing to avoid: the load alone bends it
    limit = model.config.mass.max_load_fraction

    def checked(res):
        dense = opt.spline_samples(res.poses, opt.DENSE_STEP_RAD / 3)
        return worst_load(model, np.arange(len(dense), dtype=float), dense).worst_fraction

    assert checked(opt.PathResult(knots, 0.0, 0)) > limit  # the premise: as seeded, too heavy
    blind = checked(opt.optimise_path(world, knots))
    assert blind > limit  # ... and optimised without the cost
    res = opt.optimise_path(world, knots, load=opt.PathLoad(Loads.of(model.config)))
    assert res.clear
    assert checked(res) < blind
    if res.load_ok:
        assert checked(res) <= limit
    if seed == 0:  # the first example (one of the most): bent all the way
        assert res.load_ok


def test_a_path_the_servos_hold_is_not_bent_by_the_load_cost():
    """Below the aim the cost is zero: the optimised path is the one without it (here bent
    round a table that the way from rest to the raised ready shape passes through)."""
    model = MODELS[None]
    rest = KEYS.rest_pose(model)
    ready = KEYS.pose(model, KEYS.ready, "left")
    world = World(model, Table(-0.6, 0.2), [], 0.01)
    seed = opt.densify(np.stack([rest, ready]), 0.25)
    load = opt.PathLoad(Loads.of(model.config))
    assert world.worst(opt.densify(seed)).min() < 0  # the premise: it must be bent
    a = opt.optimise_path(world, seed)
    assert a.clear and load.worst(model, opt.spline_samples(a.poses)) < load.loads.aim
    b = opt.optimise_path(world, seed, load=load)
    np.testing.assert_array_equal(a.poses, b.poses)


# Placements of the feeding benchmark (its grid, x and z in units of the trunk's length) where
# the load-blind planner's motion loads a servo beyond mass.max_load_fraction: one pinch on the
# grid's middle row, one far out and high (a random placement), one wrap.
BLIND_TOO_HEAVY = [("nut", (0.331, 0.0, -0.372)), ("banana", (0.570, -0.149, -0.044)),
                   ("cabbage", (0.331, 0.0, -0.621))]


@pytest.mark.parametrize(("food", "at"), BLIND_TOO_HEAVY, ids=[f for f, _ in BLIND_TOO_HEAVY])
def test_the_planner_finds_a_motion_the_servos_hold_where_the_load_blind_one_does_not(food, at):
    model = MODELS[None]
    pos = np.array(at)
    blind = plan_feed(model, food, pos, options=FeedOptions(load_check="off"))
    assert blind.load.worst_fraction > model.config.mass.max_load_fraction  # the premise
    plan = plan_feed(model, food, pos)  # the default: refuse
    assert plan.load_ok and plan.load.worst_fraction <= model.config.mass.max_load_fraction


@pytest.mark.timeout(300)
@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(placement)
def test_a_load_aware_plan_touches_nothing_and_the_oracle_finds_it_held(p) -> None:
    """At placements drawn at random (the default trunk and prototype8, placements the planner
    was not tuned on), a plan with the default, refusing load check keeps the clearance and
    every limit (the oracle's motion check), and the oracle's own load model (its kinematics,
    the servo data's masses) finds every servo at or below mass.max_load_fraction throughout,
    the food counted from the grasp until it is eaten."""
    trunk, kind, x, y, z = p
    model, spec = _trunk(trunk)
    pos = np.array([x, y, z]) * spec.length
    try:
        plan = plan_feed(model, kind, pos)
    except PlanError as exc:
        assert exc.reason, exc
        return
    food = load_foods().food(kind)
    _check_plan(spec, plan, pos, food.radius_m, plan.table, margin=True)
    traj = plan.trajectory
    grasp_t = next(k.t_s for k in plan.key_poses if k.name in ("grasp", "wrapped"))
    mass = ol.mass_spec(model.config)
    held = (traj.times >= grasp_t) & (traj.times <= plan.eaten_s)
    worst = 0.0
    for now, kg in ((held, food.mass_kg), (~held, 0.0)):
        if now.any():
            at = np.nan_to_num(plan.food_m[now])
            f = ol.fractions(spec, mass, traj.angles[now], kg, at if kg else None)
            worst = max(worst, float(f.max()))
    assert worst <= mass.limit + 1e-3, worst  # the oracle's kinematics: a hair's difference
