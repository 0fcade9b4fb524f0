"""The kinematic simulator's scene checks on hand-made traces (geometry computed here)."""

from __future__ import annotations

import math

import numpy as np

import trunkbot
from trunkbot.behaviors.foods import Table
from trunkbot.sim.world import SceneSpec, simulate

TRUNK = trunkbot.load()
MODEL = TRUNK.model
N = MODEL.n
L = float(MODEL.lengths.sum())
AXIS = np.array([math.sin(math.radians(25)), 0.0, -math.cos(math.radians(25))])
TIP_R = float(MODEL.radii[-1])


def still(seconds: float, angles: np.ndarray, rate: float = 10.0):
    t = np.arange(0.0, seconds + 1e-9, 1.0 / rate)
    return t, np.repeat(angles[None], t.size, axis=0)


def test_touching_food_with_the_tip_is_a_grasp():
    r = 0.03
    food = AXIS * (L + TIP_R + r - 0.005)  # just touching the straight trunk's tip
    t, q = still(1.0, np.zeros((N, 2)))
    rep = simulate(MODEL, t, q, SceneSpec(food, r, MODEL.mouth))
    assert rep.grasped and rep.grasp_t_s == 0.0
    assert rep.through_food is None
    assert abs(rep.tip_to_food_min_m - (TIP_R + r - 0.005)) < 1e-9


def test_food_out_of_touch_is_not_grasped():
    r = 0.03
    food = AXIS * (L + TIP_R + r + 0.05)
    t, q = still(1.0, np.zeros((N, 2)))
    rep = simulate(MODEL, t, q, SceneSpec(food, r, MODEL.mouth))
    assert not rep.grasped and not rep.reached_mouth


def about_base_y(angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the base frame's y axis through P0 (the origin)."""
    c, s_ = math.cos(angle), math.sin(angle)
    ry = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])
    return MODEL.base_rotation @ ry @ MODEL.base_rotation.T


def swing(total_deg: float, steps: int):
    """Joint 0 head from 0 to ``total_deg`` in equal steps: the whole trunk swings about P0
    (negative: forward, so the tip of the 25°-forward trunk rises from the first step)."""
    t = np.linspace(0.0, 1.0, steps)
    q = np.zeros((steps, N, 2))
    q[:, 0, 0] = np.radians(np.linspace(0.0, total_deg, steps))
    return t, q


def test_grasped_food_lies_still_until_the_grip_rises_then_moves_with_it():
    r = 0.03
    food = AXIS * (L + TIP_R + r - 0.005)  # touching the straight trunk's tip
    t, q = swing(-30.0, 61)  # 0.5° a step: the tip moves 7 mm, still touching
    rep = simulate(MODEL, t, q, SceneSpec(food, r, MODEL.mouth))
    assert rep.grasped and rep.grasp_t_s == 0.0
    # sample 1 is the first where the tip has risen: the food is picked up there, where it lay,
    # and turns with the trunk through the remaining 29.5°
    assert np.allclose(rep.food_path[1], food)
    assert np.allclose(rep.food_path[-1], about_base_y(math.radians(-29.5)) @ food, atol=1e-9)


def test_food_the_trunk_moves_away_from_stays_where_it_lies():
    r = 0.03
    food = AXIS * (L + TIP_R + r - 0.005)
    t, q = swing(-30.0, 4)  # 10° a step: the tip leaves the food at once
    rep = simulate(MODEL, t, q, SceneSpec(food, r, MODEL.mouth))
    assert rep.grasped  # it touched
    assert np.allclose(rep.food_path[-1], food)  # but never picked it up


def test_food_brought_to_the_mouth():
    r = 0.02
    food = AXIS * (L + TIP_R + r - 0.005)
    t, q = swing(-30.0, 61)
    carried = about_base_y(math.radians(-29.5)) @ food  # where it ends up
    near = carried + np.array([0.0, 0.0, 0.03])
    rep = simulate(MODEL, t, q, SceneSpec(food, r, near, mouth_tol_m=0.04))
    assert rep.reached_mouth
    # eaten the moment it comes within 4 cm; it never gets closer than the 3 cm it ends at
    assert 0.03 - 1e-9 <= rep.food_to_mouth_min_m <= 0.04
    rep = simulate(MODEL, t, q, SceneSpec(food, r, near, mouth_tol_m=0.02))
    assert not rep.reached_mouth


def test_a_wrap_needs_several_wrapping_spheres_close_to_the_food():
    pts = MODEL.fk(np.zeros((N, 2)))
    r = 0.03
    side = np.array([0.0, 1.0, 0.0])  # beside the straight trunk's end, to its left
    k = N - 3
    food = pts[k] + side * (MODEL.radii[k] + r + 0.015)  # 15 mm gap to P17
    t, q = still(0.5, np.zeros((N, 2)))
    wrap = SceneSpec(food, r, MODEL.mouth, grasp="wrap", grasp_points=(14, 15, 16, 17, 18, 19,
                                                                        20))
    gaps = np.linalg.norm(pts - food, axis=1) - MODEL.radii - r
    expected = np.count_nonzero(gaps[14:] <= 0.025) >= 3
    assert simulate(MODEL, t, q, wrap).grasped == expected
    one_point = SceneSpec(food, r, MODEL.mouth, grasp="wrap", grasp_points=(17,))
    assert not simulate(MODEL, t, q, one_point).grasped


def test_a_sphere_below_the_table_is_reported():
    t, q = still(0.5, np.zeros((N, 2)))
    lowest = (MODEL.fk(np.zeros((N, 2)))[:, 2] - MODEL.radii).min()
    far_food = np.array([2.0, 0.0, 0.0])
    above = SceneSpec(far_food, 0.02, MODEL.mouth, table=Table(lowest - 0.001))
    below = SceneSpec(far_food, 0.02, MODEL.mouth, table=Table(lowest + 0.01))
    assert simulate(MODEL, t, q, above).table_contact is None
    msg = simulate(MODEL, t, q, below).table_contact
    assert msg is not None and "1.0 cm into the table" in msg


def test_passing_through_food_is_reported():
    pts = MODEL.fk(np.zeros((N, 2)))
    r = 0.03
    food = pts[5]  # centred on a point of the trunk: the flesh passes right through it
    t, q = still(0.5, np.zeros((N, 2)))
    rep = simulate(MODEL, t, q, SceneSpec(food, r, MODEL.mouth))
    assert rep.through_food is not None and rep.through_food.startswith("P")


def test_the_planner_and_the_simulator_hold_by_the_same_rule():
    """Each keeps its own copy (the checker shares no code with what it checks)."""
    from trunkbot.behaviors import grasp
    from trunkbot.sim import world

    assert grasp.PINCH_HOLD_TOL_M == world.PINCH_HOLD_TOL_M
    assert grasp.WRAP_HOLD_TOL_M == world.WRAP_HOLD_TOL_M
    assert grasp.WRAP_HOLD_CONTACTS == world.WRAP_HOLD_CONTACTS
