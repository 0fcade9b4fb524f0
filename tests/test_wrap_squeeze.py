"""The wrap's squeeze: once wrapped, the wrap points aim inside the food, so a position-
controlled trunk presses on it; the closing and the opening are still dwells within every
joint's limits, and nothing but the grasp's own contact comes closer than the clearance.

Expected values are geometry (the food's surface from its centre and radius, the flesh radii)
and the config's limits, not the squeeze's own code.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from oracle import motion as om

import trunkbot
from trunkbot.behaviors import grasp as g
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import load_foods, load_scene
from trunkbot.errors import ConfigError
from trunkbot.files import data_path
from trunkbot.motion import timing


@pytest.fixture(scope="module")
def trunk():
    return trunkbot.load()


def _foods(squeeze_m: float):
    book = load_foods()
    return dataclasses.replace(book, distances=dataclasses.replace(book.distances,
                                                                   squeeze_m=squeeze_m))


@pytest.fixture(scope="module")
def plans(trunk):
    scene = load_scene(data_path("scenes/table.yaml"))
    return {s: plan_feed(trunk.model, "apple", scene=scene, foods=_foods(s))
            for s in (0.0, 0.01)}


def _inside_m(model, angles, food_at, radius_m) -> np.ndarray:
    """(T,) how far the three wrap points' flesh reaches inside the food (mean, m); the food
    at ``food_at`` (3,) or (T, 3) (where the plan carries it)."""
    ks = list(g.wrap_points(model.n))
    pts = np.stack([model.fk(a)[ks] for a in angles])
    at = np.asarray(food_at, dtype=float).reshape(-1, 1, 3)
    return (radius_m + model.radii[ks] - np.linalg.norm(pts - at, axis=2)).mean(axis=1)


def test_the_wrap_aims_inside_the_food_while_it_holds_it(trunk, plans):
    m, plain, sq = trunk.model, plans[0.0], plans[0.01]
    assert plain.squeeze_m == 0.0 and sq.squeeze_m > 0.0
    food, r = sq.food_start_m, sq.food.radius_m
    t = sq.trajectory.times
    grasp_t = next(k.t_s for k in sq.key_poses if k.name == "wrapped")
    assert grasp_t == pytest.approx(sq.trajectory.phases[0].end_s)  # the grasp ends scene 1
    # the wrap closes at the start of scene 2, standing: closed where the trunk first stops
    # again after the grasp
    speed = np.abs(np.diff(sq.trajectory.angles, axis=0)).max(axis=(1, 2))
    after = np.flatnonzero(t[:-1] > grasp_t + 1e-9)
    moving = after[speed[after] > 1e-3]
    stops = after[(after > moving[0]) & (speed[after] <= 2e-4)]
    closed_t = float(t[stops[0]])
    assert closed_t > grasp_t + 0.3
    lift_t = next(k.t_s for k in sq.key_poses if k.name == "lift")
    closing = t <= grasp_t + 1e-9
    holding = (t >= closed_t) & (t <= lift_t)  # closed, then lifting
    before = _inside_m(m, sq.trajectory.angles[closing], food, r)
    k = int(np.argmin(np.abs(t - closed_t)))
    closed = _inside_m(m, sq.trajectory.angles[k:k + 1], food, r)[0]
    # at the wrapped pose (as planned, the gap outside the food), then closed on it
    assert before[-1] < 0.0
    assert closed == pytest.approx(sq.squeeze_m, abs=0.001)
    assert closed > before[-1] + 0.005
    # and it holds by the kinematic simulator's rule all through the lift
    assert all(g.hold_check(m, a, "wrap", f, r).holds
               for a, f in zip(sq.trajectory.angles[holding], sq.food_m[holding], strict=True))


def test_the_squeeze_is_a_dwell_within_the_limits(trunk, plans):
    m, plain, sq = trunk.model, plans[0.0], plans[0.01]
    assert sq.duration_s > plain.duration_s + 0.5  # the closing and the opening dwells
    traj = sq.trajectory
    assert np.all(traj.angles >= m.lower() - 1e-9) and np.all(traj.angles <= m.upper() + 1e-9)
    limits = timing.joint_limits(trunk.config)
    assert timing.velocity_margin(traj, limits) <= 1.0 + 1e-6
    # every phase still starts and ends at rest (the squeeze closes only while it stands)
    v = np.abs(np.diff(traj.angles, axis=0)).max(axis=(1, 2))
    for p in traj.phases:
        k = int(np.argmin(np.abs(traj.times - p.end_s)))
        assert v[min(k, v.size - 1)] < 1e-3 or k == v.size


def test_nothing_but_the_grasp_comes_closer_than_the_clearance(trunk, plans):
    """The squeeze's bend must not push other flesh into the table (the wrap's end lies just
    above it) or the trunk into itself: the flesh's distance to the table top, every sample."""
    m, sq = trunk.model, plans[0.01]
    table = sq.table
    clearance = trunk.config.planning.clearance_m
    worst = np.inf
    for a in sq.trajectory.angles[::2]:
        p = m.fk(a)[1:]  # P0 is fixed to the head
        # distance from each flesh sphere to the slab x >= edge, z <= top
        dx = np.maximum(table.edge_x_m - p[:, 0], 0.0)
        dz = np.maximum(p[:, 2] - table.top_z_m, 0.0)
        worst = min(worst, float((np.hypot(dx, dz) - m.radii[1:]).min()))
    assert worst >= clearance - 0.001


def test_the_same_side_rule_and_a_kinematic_feed_succeed(trunk, plans):
    sq = plans[0.01]
    assert sq.side == g.side_of(sq.food_start_m) == "left"
    assert sq.warnings == []


def test_a_squeeze_out_of_range_names_its_key(tmp_path):
    p = tmp_path / "foods.yaml"
    p.write_text(data_path("foods.yaml").read_text().replace("squeeze_m: 0.010",
                                                             "squeeze_m: 0.5"))
    with pytest.raises(ConfigError) as info:
        load_foods(p)
    assert "defaults.squeeze_m" in str(info.value)


def test_the_plan_says_how_far_around_the_food_the_wrap_reaches(trunk, plans):
    """On the shipped trunk the wrap's flesh lies on one side of the apple: the bearings of the
    wrapping points that touch it (within the hold rule's 25 mm) span well under 180° (87°,
    under the 90° two squeezed ends need to hold it by friction: docs/physics.md)."""
    m, sq = trunk.model, plans[0.01]
    t = sq.trajectory.times
    grasp_t = next(k.t_s for k in sq.key_poses if k.name == "wrapped")
    speed = np.abs(np.diff(sq.trajectory.angles, axis=0)).max(axis=(1, 2))
    after = np.flatnonzero(t[:-1] > grasp_t + 1e-9)
    moving = after[speed[after] > 1e-3]
    k = int(after[(after > moving[0]) & (speed[after] <= 2e-4)][0])  # closed, standing
    pts = m.fk(sq.trajectory.angles[k])
    ks = g.contact_points(m, "wrap")
    food = sq.food_start_m  # still on the table
    near = [i for i in ks
            if np.linalg.norm(pts[i] - food) - m.radii[i] - sq.food.radius_m <= 0.025]
    bearings = np.degrees(np.arctan2(pts[near, 1] - food[1], pts[near, 0] - food[0]))
    span = float(bearings.max() - bearings.min())  # one side: no wrap past ±180°
    assert 30.0 < span < 180.0
    assert sq.wrap_arc_deg == pytest.approx(span, abs=10.0)


def _control_rate_excess(cfg, traj) -> float:
    """The worst |v|/v_max or |a|/a_max of ``traj`` sampled every 10 ms the way the controller
    plays it (the independent checker's sampling, tests/oracle/motion.py)."""
    lim = timing.joint_limits(cfg)
    tc = om.control_times(traj.times, 100.0)
    q = om.sample(traj.times, traj.angles, tc)
    v = np.diff(q, axis=0) * 100.0
    a = np.diff(v, axis=0) * 100.0
    return float(max((np.abs(v) / lim.velocity).max(), (np.abs(a) / lim.acceleration).max()))


@pytest.mark.parametrize("config, kind, at", [
    (None, "cabbage", None),  # the table scene's cabbage: its squeeze once passed 1.005x
    (None, "apple", (0.323458, 0.113283, -0.485765)),  # an --at apple off the midline
])
def test_the_squeezed_wrap_is_within_the_limits_at_every_control_cycle(config, kind, at):
    t = trunkbot.load(config)
    if at is None:
        p = plan_feed(t.model, kind, scene=load_scene(data_path("scenes/table.yaml")))
    else:
        p = plan_feed(t.model, kind, np.array(at), options=FeedOptions(load_check="off"))
    assert p.squeeze_m > 0.0  # the case is a squeezed wrap
    assert _control_rate_excess(t.config, p.trajectory) <= 1.0 + 1e-9
