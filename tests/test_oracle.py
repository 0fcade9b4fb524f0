"""The independent measuring stick (tests/oracle/) measures what it claims to.

Its kinematics agree with `trunkbot.model.TrunkModel` (derived separately from DESIGN.md), its
table distance with `Table.clearance`, the grasp poses it finds are valid by TrunkModel's own
FK, and the motion checker flags a motion that goes through the table, too fast, or past a
limit.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracle import collision as co
from oracle import grasp_pose, kinematics, motion
from oracle.spec import load_spec

import trunkbot
from trunkbot.behaviors.foods import Table

TRUNKS = (None, "prototype8")


@pytest.fixture(scope="module", params=TRUNKS, ids=("thesis", "prototype8"))
def trunk(request):
    return load_spec(request.param), trunkbot.load(request.param).model


def test_fk_matches_trunk_model(trunk) -> None:
    spec, model = trunk
    rng = np.random.default_rng(3)
    q = rng.uniform(model.lower(), model.upper(), size=(20, model.n, 2))
    ours = kinematics.points(spec, q)
    for k in range(q.shape[0]):
        np.testing.assert_allclose(ours[k], model.fk(q[k]), atol=1e-12)


def test_table_distance_matches_trunkbot_table() -> None:
    rng = np.random.default_rng(4)
    c = rng.uniform(-0.5, 0.5, size=(500, 3))
    for edge in (None, 0.1):
        t = Table(-0.2, edge)
        np.testing.assert_allclose(co.table_distance(c, -0.2, edge), t.clearance(c, 0.0),
                                   atol=1e-12)


def test_flesh_covers_the_segments(trunk) -> None:
    spec, _ = trunk
    fl = co.flesh(spec)
    # samples at every point P_i carry its radius; the tip is the last sample
    np.testing.assert_allclose(fl.radius[:: fl.k], spec.radii)
    # spacing at most a third of the local radius: the sampled surface is within 1.4 % of it
    gaps = np.diff(fl.arc)
    assert np.all(gaps <= np.minimum(fl.radius[:-1], fl.radius[1:]) / 3 + 1e-12)


@pytest.mark.parametrize("grasp,radius", [("pinch", 0.012), ("wrap", 0.04)])
def test_grasp_pose_found_is_valid_by_trunk_models_fk(trunk, grasp, radius) -> None:
    spec, model = trunk
    food = np.array([0.35, 0.08, -0.65]) * spec.length
    scene = co.Scene(food[2] - radius, food[0] - radius - 0.03, food, radius)
    res = grasp_pose.solve(spec, scene, grasp)
    assert res.found, res.why
    q = res.angles
    assert model.within_limits(q)
    pts = model.fk(q)
    w = model.radii
    clearance = spec.clearance_m
    assert np.all(pts[:, 2] - w - (food[2] - radius) >= clearance - 1e-6)  # above the table
    if grasp == "pinch":
        top = food + np.array([0.0, 0.0, radius + w[-1]])
        assert np.linalg.norm(pts[-1] - top) <= grasp_pose.TIP_TOL_M
        for a, b in ((-3, -2), (-2, -1)):
            d = (pts[b] - pts[a]) / np.linalg.norm(pts[b] - pts[a])
            assert d[2] <= -np.cos(np.radians(grasp_pose.VERTICAL_DEG))
    else:
        ks = list(co.wrap_points(model.n))
        gaps = np.linalg.norm(pts[ks] - food, axis=1) - w[ks] - radius
        assert np.all(gaps <= grasp_pose.WRAP_GAP_MAX_M)
        assert np.all(gaps >= -grasp_pose.CONTACT_PRESS_M - 1e-6)
        assert np.all(pts[ks, 2] <= food[2] + radius + 1e-6)  # beside it, not on top


def test_no_grasp_pose_beyond_the_trunks_length(trunk) -> None:
    spec, _ = trunk
    food = np.array([1.05, 0.0, -0.3]) * spec.length
    scene = co.Scene(food[2] - 0.012, food[0] - 0.05, food, 0.012)
    assert not grasp_pose.solve(spec, scene, "pinch", seeds=3).found


def _straight_down(spec, times: np.ndarray, angle: float) -> np.ndarray:
    q = np.zeros((times.size, spec.n, 2))
    q[:, 0, 0] = angle * times / times[-1]
    return q


def test_motion_checker_flags_table_speed_and_limits() -> None:
    spec = load_spec(None)
    times = np.arange(0, 2.0001, 0.01)
    food = np.array([0.4, 0.0, -0.6]) * spec.length
    low = co.Scene(-0.5, None, food, 0.01)  # the straight trunk reaches 0.75 m down
    slow = motion.check(spec, times, _straight_down(spec, times, 0.01), low, "pinch", 1.0)
    assert any(f.startswith("table") for f in slow.faults)
    high = co.Scene(-2.0, None, np.array([5.0, 0, -1.9]), 0.01)
    fine = motion.check(spec, times, _straight_down(spec, times, 0.05), high, "pinch", 1.0)
    assert fine.faults == []
    fast = motion.check(spec, times[:3], _straight_down(spec, times[:3], 0.5), high,
                        "pinch", 1.0)
    assert any(f.startswith("velocity") for f in fast.faults)
    over = motion.check(spec, times, _straight_down(spec, times, 2.0), high, "pinch", 1.0)
    assert any("past its limit" in f for f in over.faults)


def test_reversals_count_back_and_forth() -> None:
    t = np.linspace(0, 1, 101)
    q = np.zeros((t.size, 1, 2))
    q[:, 0, 0] = np.sin(2 * np.pi * 3 * t)  # three periods: six turns, minus the ends
    assert motion.reversals(t, q, 0.0, 1.0) == 6
    q[:, 0, 0] = t**2
    assert motion.reversals(t, q, 0.0, 1.0) == 0


@pytest.mark.parametrize("grasp", ["pinch", "wrap"])
def test_solver_jacobian_matches_finite_differences(trunk, grasp) -> None:
    spec, _ = trunk
    food = np.array([0.4, -0.1, -0.6]) * spec.length
    other = ((food + np.array([0.05, 0.1, 0.0]), 0.03),)
    scene = co.Scene(food[2] - 0.04, food[0] - 0.07, food, 0.04, other)
    prob = grasp_pose._Problem(spec, scene, grasp)
    rng = np.random.default_rng(5)
    for x in (spec.rest.ravel(), rng.uniform(0.5 * prob.lo, 0.5 * prob.hi)):
        jac = prob.jac(x)
        h = 1e-7
        num = np.stack([(prob.fun(x + h * e) - prob.fun(x - h * e)) / (2 * h)
                        for e in np.eye(x.size)], axis=1)
        np.testing.assert_allclose(jac, num, atol=1e-5)
