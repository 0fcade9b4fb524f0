"""The planner's parts (trunkbot/planning): kinematics and gradients against finite
differences and `TrunkModel`, distances against geometry written here, the optimisers and
the timing against the limits, checked by hand."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import trunkbot
from trunkbot.behaviors.foods import Table
from trunkbot.config import parse_config
from trunkbot.errors import ConfigError
from trunkbot.motion.timing import joint_limits
from trunkbot.planning import kinematics as kin
from trunkbot.planning import optimise, sampling
from trunkbot.planning import timing as ptiming
from trunkbot.planning.collision import Ball, Held, World, table_distance

THESIS = trunkbot.load().model
PROTO = trunkbot.load("prototype8").model


def random_poses(model, k, seed, spread=0.6):
    rng = np.random.default_rng(seed)
    return rng.uniform(-spread, spread, (k, model.n, 2))


def box_distance(p, top, edge):
    """Signed distance from a point to the block {x >= edge, z <= top}, by hand."""
    x, z = p[0], p[2]
    if x >= edge and z <= top:
        return -min(x - edge, top - z)
    return math.hypot(max(edge - x, 0.0), max(z - top, 0.0))


@pytest.mark.parametrize("model", [THESIS, PROTO], ids=["thesis", "prototype8"])
def test_batched_kinematics_is_the_model_s(model):
    q = random_poses(model, 5, 1)
    c = kin.chain(model, q)
    for k in range(5):
        assert np.allclose(c.points[k], model.fk(q[k]), atol=1e-12)
        # a point fixed in the tip segment's frame is where the model's frames put it
        off = np.array([0.01, -0.02, 0.03])
        pose = model.pose(q[k])
        assert np.allclose(kin.attached(c, model.n - 1, off)[k],
                           pose.points[-1] + pose.frames[-1] @ off, atol=1e-12)


@pytest.mark.parametrize("model", [THESIS, PROTO], ids=["thesis", "prototype8"])
def test_penalty_gradient_matches_finite_differences(model):
    q = random_poses(model, 2, 2)
    balls = [Ball("a", np.array([0.25, 0.1, -0.4]), 0.1),
             Ball("b", np.array([0.05, -0.1, -0.5]), 0.12)]
    w = World(model, Table(-0.45, 0.1), balls, 0.01,
              held=Held(model.n, np.array([0.0, 0.0, 0.04]), 0.03))
    value, grad = w.penalty(q, 0.2)
    assert value > 0
    num = np.zeros_like(q)
    eps = 1e-6
    for idx in np.ndindex(q.shape):
        up, dn = q.copy(), q.copy()
        up[idx] += eps
        dn[idx] -= eps
        num[idx] = (w.penalty(up, 0.2)[0] - w.penalty(dn, 0.2)[0]) / (2 * eps)
    assert np.allclose(grad, num, atol=1e-5 * max(1.0, np.abs(num).max()))


def test_margin_jacobian_matches_finite_differences():
    q = random_poses(THESIS, 1, 3)[0]
    w = World(THESIS, Table(-0.5, 0.15), [Ball("a", np.array([0.2, 0.0, -0.5]), 0.08)], 0.01)
    rows = np.flatnonzero(np.isfinite(w.margin_rows(q)))
    jac = w.margin_jacobian(q, rows)
    eps = 1e-6
    for i in range(0, q.size, 7):
        up, dn = q.ravel().copy(), q.ravel().copy()
        up[i] += eps
        dn[i] -= eps
        num = (w.margin_rows(up.reshape(q.shape))[rows]
               - w.margin_rows(dn.reshape(q.shape))[rows]) / (2 * eps)
        assert np.allclose(jac[:, i], num, atol=1e-6)


@given(st.floats(-1, 1), st.floats(-1, 0.2))
def test_table_distance_is_the_box_distance(x, z):
    top, edge = -0.4, 0.2
    d, grad = table_distance(Table(top, edge), np.array([[x, 0.3, z]]))
    assert d[0] == pytest.approx(box_distance((x, 0.3, z), top, edge), abs=1e-12)
    assert np.linalg.norm(grad[0]) == pytest.approx(1.0)


def test_the_margins_are_distances_less_the_clearance():
    q = random_poses(THESIS, 1, 5, 0.3)[0]
    ball = Ball("a", np.array([0.5, 0.0, -0.2]), 0.05)
    w = World(THESIS, Table(-0.7, 0.3), [ball], 0.01)
    m = w.margins(q[None])
    pts = THESIS.fk(q)
    fl = w.flesh
    for s in range(1, fl.seg.size):  # P0 is fixed to the head: not checked
        # the flesh sample: a point of the tapered capsule, by hand
        i, f = int(fl.seg[s]), float(fl.frac[s])
        if i == THESIS.n:
            centre, r = pts[-1], THESIS.radii[-1]
        else:
            centre = (1 - f) * pts[i] + f * pts[i + 1]
            r = (1 - f) * THESIS.radii[i] + f * THESIS.radii[i + 1]
        assert m.table[0, s] == pytest.approx(box_distance(centre, -0.7, 0.3) - r - 0.01)
        d = np.linalg.norm(centre - ball.centre) - r - ball.radius
        assert m.balls[0, s, 0] == pytest.approx(d - 0.01)
    # every point P_k is a sample, and the samples along a segment are no farther apart
    # than half the smaller radius (the sampled surface is the capsule's within ~1 %)
    for k in range(THESIS.n + 1):
        assert np.count_nonzero((fl.seg == k) & (fl.frac == 0.0)) == 1
    gaps = np.diff(fl.arc)
    assert np.all(gaps <= 0.5 * np.minimum(fl.radius[1:], fl.radius[:-1]) + 1e-12)


@pytest.mark.parametrize("model", [THESIS, PROTO], ids=["thesis", "prototype8"])
def test_self_collision_sees_a_trunk_curled_onto_itself(model):
    w = World(model, Table(-5.0), [], 0.01)
    assert w.worst(model.straight()[None])[0] > 0  # straight: nothing near anything
    curled = np.zeros((model.n, 2))
    curled[:, 0] = model.upper()[:, 0]  # every head joint at its limit: a full curl or more
    m = w.margins(curled[None])
    assert m.self_.min() < 0
    # and the distance is the flesh samples' by hand
    p = int(np.argmin(m.self_[0]))
    a, b = w.pairs[p]
    pts = model.fk(curled)
    fl = w.flesh

    def sample(s):
        i, f = int(fl.seg[s]), float(fl.frac[s])
        if i == model.n:
            return pts[-1], model.radii[-1]
        return ((1 - f) * pts[i] + f * pts[i + 1],
                (1 - f) * model.radii[i] + f * model.radii[i + 1])

    (ca, ra), (cb, rb) = sample(a), sample(b)
    # the capsule may reach fl.dip beyond the sample spheres: the requirement grows by it
    assert m.self_[0, p] == pytest.approx(np.linalg.norm(ca - cb) - ra - rb - 0.01
                                          - fl.dip[a] - fl.dip[b])
    # only flesh far apart along the trunk is paired (more than 1.5 (r_a + r_b) of trunk,
    # less a quarter of the sample spacing on each side) ...
    spacing = np.diff(fl.arc)
    quarter = np.maximum(np.append(spacing, 0), np.insert(spacing, 0, 0)) / 4
    pa, pb = w.pairs[:, 0], w.pairs[:, 1]
    assert np.all(fl.arc[pb] - fl.arc[pa] + quarter[pa] + quarter[pb]
                  > 1.5 * (fl.radius[pa] + fl.radius[pb]))
    # ... and every pair of samples whose own arc distance passes the rule is one
    far = {(int(i), int(j)) for i, j in zip(*np.triu_indices(fl.seg.size, 1), strict=True)
           if fl.arc[j] - fl.arc[i] > 1.5 * (fl.radius[i] + fl.radius[j])}
    assert far <= {(int(i), int(j)) for i, j in w.pairs}


def test_the_shipped_heads_leave_the_rest_pose_and_the_mouth_free():
    from trunkbot.motion.keyframes import load_keyframes

    keys = load_keyframes()
    for model in (THESIS, PROTO):
        assert len(model.config.head) >= 1
        pts = model.fk(keys.rest_pose(model))
        for h in model.config.head:
            gap = np.linalg.norm(pts[1:] - h.center_m, axis=1) - model.radii[1:] - h.radius_m
            assert gap.min() > model.config.planning.clearance_m
            # the biggest food (cabbage, 6 cm) fits in the mouth with the clearance to spare
            assert np.linalg.norm(model.mouth - h.center_m) - h.radius_m > 0.06 + 0.01


def test_planning_and_head_config_keys():
    raw = {"geometry": {"segments": [{"length_m": 0.2, "radius_m": 0.05}] * 3,
                        "tip_radius_m": 0.04}}
    cfg = parse_config(raw, "t.yaml")
    assert cfg.planning.clearance_m == 0.010 and cfg.head == ()
    cfg = parse_config({**raw, "planning": {"clearance_m": 0.02},
                        "head": {"spheres": [{"center_m": [-0.3, 0, 0], "radius_m": 0.1}]}},
                       "t.yaml")
    assert cfg.planning.clearance_m == 0.02
    assert np.allclose(cfg.head[0].center_m, [-0.3, 0, 0]) and cfg.head[0].radius_m == 0.1
    with pytest.raises(ConfigError, match=r"t\.yaml: head\.spheres\[0\]\.radius_m"):
        parse_config({**raw, "head": {"spheres": [{"center_m": [0, 0, 0], "radius_m": -1}]}},
                     "t.yaml")
    with pytest.raises(ConfigError, match=r"t\.yaml: planning\.clearance: unknown key"):
        parse_config({**raw, "planning": {"clearance": 0.01}}, "t.yaml")


def test_clear_pose_moves_a_pose_out_of_an_obstacle_and_keeps_its_goal():
    model = PROTO
    q0 = np.zeros((model.n, 2))
    q0[:, 0] = 0.15
    pts = model.fk(q0)
    k = 4
    ball = Ball("in the way", pts[k] + np.array([0.03, 0.0, 0.0]), 0.03)
    w = World(model, Table(-5.0), [ball], 0.01)
    assert w.worst(q0[None])[0] < 0
    res = optimise.clear_pose(w, q0, [(model.n, pts[-1])])
    q = res.angles
    got = model.fk(q)
    assert np.linalg.norm(got[-1] - pts[-1]) < 1e-4
    gaps = np.linalg.norm(got - ball.centre, axis=1) - model.radii - ball.radius
    assert gaps[1:].min() >= 0.01 - 1e-4
    assert model.within_limits(q)


def test_optimise_path_clears_a_blocked_straight_line():
    model = PROTO
    a = np.zeros((model.n, 2))
    a[:, 1] = 0.25
    b = -a
    mid = model.fk(np.zeros((model.n, 2)))
    ball = Ball("post", mid[6] + np.array([0.0, 0.0, 0.0]), 0.015)
    w = World(model, Table(-5.0), [ball], 0.01)
    seed = np.linspace(a, b, 8)
    assert optimise.path_margin(w, seed) < 0
    res = optimise.optimise_path(w, seed)
    assert res.clear
    assert np.allclose(res.poses[0], a) and np.allclose(res.poses[-1], b)
    # the spline the result describes, sampled densely and checked by hand
    path = optimise.spline_samples(res.poses, 0.005)
    for q in path[::3]:
        pts = model.fk(q)
        gap = np.linalg.norm(pts - ball.centre, axis=1) - model.radii - ball.radius
        assert gap[1:].min() >= 0.01 - 2e-4


def test_a_leg_from_a_pose_cleared_just_to_its_requirement_is_taken():
    """A pose moved clear (a cleared keyframe, a lift by least squares) may keep only a
    fraction of a millimetre beyond the clearance; a leg from it, moving away, must still be
    found (the spline's margin there can be no larger than the pose's own)."""
    model = PROTO
    a = np.zeros((model.n, 2))
    a[:, 1] = 0.25
    b = -a
    mid = model.fk(np.zeros((model.n, 2)))
    tip_a, tip_b = model.fk(a)[-1], model.fk(b)[-1]
    out = (tip_a - tip_b) / np.linalg.norm(tip_a - tip_b)  # the tip moves away from it
    spare = 0.0002
    r = 0.02
    post = Ball("post", mid[6], 0.015)
    centre = tip_a + out * (model.radii[-1] + r + 0.01)
    for _ in range(3):  # moved out until the pose keeps just `spare` beyond the clearance
        w = World(model, Table(-5.0), [post, Ball("behind", centre, r)], 0.01)
        centre = centre + out * (spare - w.worst(a[None])[0])
    w = World(model, Table(-5.0), [post, Ball("behind", centre, r)], 0.01)
    assert 0.0 <= w.worst(a[None])[0] <= spare + 1e-6
    res = optimise.optimise_path(w, np.linspace(a, b, 8))
    assert res.clear
    path = optimise.spline_samples(res.poses, 0.005)
    assert float(w.worst(path).min()) >= -1e-4


@pytest.mark.parametrize("curve", ["linear", "spline"])
def test_toppra_timing_is_within_the_limits_and_rests_at_the_ends(curve):
    model = THESIS
    limits = joint_limits(model.config)
    poses = np.stack([random_poses(model, 1, s, 0.3)[0] for s in range(5)])
    traj = ptiming.time_poses(poses, limits, "x", 100.0, curve)
    assert np.allclose(traj.angles[0], poses[0]) and np.allclose(traj.angles[-1], poses[-1])
    dt = np.diff(traj.times)
    v = np.diff(traj.angles, axis=0) / dt[:, None, None]
    a = np.diff(v, axis=0) / ((dt[1:] + dt[:-1]) / 2)[:, None, None]
    assert np.all(np.abs(v) <= limits.velocity[None] + 1e-9)
    assert np.all(np.abs(a) <= limits.acceleration[None] + 1e-9)
    assert np.abs(v[0]).max() < 0.03 * limits.velocity.min()
    assert np.abs(v[-1]).max() < 0.03 * limits.velocity.min()


def test_the_sampling_planner_imports_and_finds_a_way_around():
    assert sampling.available()
    model = PROTO
    a = np.zeros((model.n, 2))
    a[:, 1] = 0.25
    b = -a
    ball = Ball("post", model.fk(np.zeros((model.n, 2)))[6], 0.015)
    w = World(model, Table(-5.0), [ball], 0.01)
    path = sampling.plan(w, a, b)
    assert path is not None
    assert np.allclose(path[0], a) and np.allclose(path[-1], b)
    assert optimise.path_margin(w, path) >= -1e-4


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_backprop_of_a_held_point_matches_finite_differences(seed):
    model = PROTO
    q = random_poses(model, 1, seed)
    off = np.array([0.0, 0.01, 0.03])
    target = np.array([0.1, 0.2, -0.3])

    def loss(qq):
        c = kin.chain(model, qq)
        p = kin.attached(c, model.n - 1, off)
        return float(np.sum((p - target) ** 2)), c, p

    _, c, p = loss(q)
    grad = kin.backprop(c, np.zeros_like(c.points), p, 2 * (p - target), model.n - 1)
    eps = 1e-6
    for idx in list(np.ndindex(q.shape))[::3]:
        up, dn = q.copy(), q.copy()
        up[idx] += eps
        dn[idx] -= eps
        assert grad[idx] == pytest.approx((loss(up)[0] - loss(dn)[0]) / (2 * eps), abs=1e-6)


def test_a_mouth_far_from_where_the_keyframes_end_is_refused_beyond_the_tolerance(tmp_path):
    """A scene whose mouth is in reach but 20 cm above where the in-mouth keyframe can be
    moved to: refused as mouth_unreachable naming the config key; with the key widened the
    same request plans, and its food really ends that far from the mouth."""
    import dataclasses
    from pathlib import Path

    from trunkbot.behaviors.feeding import FeedOptions, plan_feed
    from trunkbot.behaviors.foods import load_scene
    from trunkbot.errors import PlanError

    scene = load_scene("table")
    plan = plan_feed(THESIS, "nut", scene=scene, options=FeedOptions(load_check="off"))
    assert plan.mouth_error_m < THESIS.config.planning.mouth_tolerance_m  # the default scene
    high = dataclasses.replace(scene, mouth_m=np.asarray(THESIS.mouth) + np.array([0.0, 0.0, 0.2]))
    with pytest.raises(PlanError) as exc:
        plan_feed(THESIS, "nut", scene=high, options=FeedOptions(load_check="off"))
    assert exc.value.reason == "mouth_unreachable"
    assert "planning.mouth_tolerance_m" in str(exc.value)
    text = (Path("trunkbot") / "data" / "trunk.yaml").read_text()
    assert "\n  clearance_m: 0.010" in text
    wide = tmp_path / "wide.yaml"
    wide.write_text(text.replace("\n  clearance_m: 0.010",
                                 "\n  mouth_tolerance_m: 0.5\n  clearance_m: 0.010"))
    model = trunkbot.load(str(wide)).model
    plan = plan_feed(model, "nut", scene=high, options=FeedOptions(load_check="off"))
    # the carried food where the food->mouth scene ends: it is not at this mouth
    traj = plan.trajectory
    k = int(np.argmin(np.abs(traj.times - traj.phases[1].end_s)))
    food = plan.food_m[k]
    assert np.all(np.isfinite(food))
    assert np.linalg.norm(food - high.mouth_m) > 0.04


def test_a_motion_that_sweeps_through_an_obstacle_between_two_clear_samples_is_caught():
    """The tip swings from one side of a ball to the other between two samples, each clear
    of it: the check between samples finds the motion in between inside it."""
    from trunkbot.planning.checks import worst_between

    model = PROTO
    a = np.zeros((model.n, 2))
    a[0, 0] = 0.12
    b = -a
    ball = Ball("post", model.fk(np.zeros((model.n, 2)))[-1], 0.01)
    w = World(model, Table(-5.0), [ball], 0.01)
    at, between = worst_between(w, np.stack([a, b]))
    assert at.min() > 0.0  # both samples clear
    assert between[0] < 0.0  # ... the swing between them is not
    # the same motion sampled finely: the ball really is hit, as deep as reported or deeper
    f = np.linspace(0.0, 1.0, 201)[:, None, None]
    assert w.worst(a[None] + f * (b - a)[None]).min() <= between[0] + 1e-9


@pytest.mark.parametrize("model", [THESIS, PROTO], ids=["thesis", "prototype8"])
def test_the_travel_bound_covers_how_far_the_flesh_moves_between_two_poses(model):
    """World.travel_bound (joint step × lever arm) is at least the path length of every flesh
    sample along the linear joint motion, measured by FK at fine steps."""
    w = World(model, Table(-5.0), [], 0.01)
    rng = np.random.default_rng(3)
    for _ in range(5):
        a = rng.uniform(model.lower(), model.upper()) * 0.5
        b = a + rng.normal(0.0, 0.03, a.shape)
        bound = w.travel_bound(a[None], b[None])[0]
        f = np.linspace(0.0, 1.0, 401)
        centres = np.stack([w.flesh.mix @ model.fk(a + t * (b - a)) for t in f])
        path = np.linalg.norm(np.diff(centres, axis=0), axis=2).sum(axis=0)
        assert np.all(path <= bound[:w.flesh.seg.size] + 1e-9)
        if w.pads is not None:  # the gripper's pads: every corner of their box
            poses = [model.pose(a + t * (b - a)) for t in f]
            corners = np.stack([p.points[-1] + w.pad_corners @ p.frames[-1].T for p in poses])
            path = np.linalg.norm(np.diff(corners, axis=0), axis=2).sum(axis=0)
            assert np.all(path <= bound[w.pad_body] + 1e-9)
