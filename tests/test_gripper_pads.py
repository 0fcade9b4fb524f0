"""The tip gripper's pads are solid: the planner keeps them off the table, the other items, the
head and the trunk itself (issue #9's collision rules, with #10's gripper part of the trunk),
and the pinch, whose pads go round the food, still plans."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from oracle import collision as co
from oracle import motion
from oracle.spec import load_spec

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import Table, load_foods, load_scene
from trunkbot.model import TrunkModel
from trunkbot.planning.collision import Ball, World

MODEL = trunkbot.load().model  # the default trunk has a gripper
BARE = TrunkModel(dataclasses.replace(MODEL.config, gripper=None))
TIP_R = float(MODEL.radii[-1])
OPENING = float(MODEL.config.gripper.opening_m)


def pad_box_corners(pose) -> np.ndarray:
    """The corners (8, 3) of the box the pads stay inside, by hand from docs/building.md:
    |x| <= w_N, |y| <= opening/2 + 4 mm, 0 <= z <= 1.5 w_N in the last segment's frame at P_N."""
    half = np.array([TIP_R, OPENING / 2 + 0.004, 0.75 * TIP_R])
    local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    local = local * half + [0.0, 0.0, 0.75 * TIP_R]
    return pose.points[-1] + local @ pose.frames[-1].T


def test_pads_in_the_table_below_a_clear_tip_are_a_collision():
    q = MODEL.straight()
    pose = MODEL.pose(q)
    lowest = float(pad_box_corners(pose)[:, 2].min())
    top = lowest + 0.003  # the pads 3 mm into the table ...
    tip_gap = float(pose.points[-1][2] - TIP_R - top)
    assert tip_gap > 0.010 + 0.002  # ... where the tip's flesh keeps its clearance
    world = World(MODEL, Table(top), [], 0.010)
    margin, what = world.describe_worst(q)
    assert margin < -0.010  # contact, not only too close
    assert "pads" in what and "table" in what
    assert world.worst(q[None])[0] == pytest.approx(-0.003 - 0.010, abs=1e-6)
    # a trunk without a gripper: nothing there
    assert World(BARE, Table(top), [], 0.010).worst(q[None])[0] > 0.0


def test_an_item_beside_the_open_pads_is_a_collision():
    q = MODEL.straight()
    pose = MODEL.pose(q)
    frame = pose.frames[-1]
    # a 5 mm ball 2 mm outside the +y pad, half way along it: 50 mm from the tip's centre
    centre = pose.points[-1] + frame @ [0.0, OPENING / 2 + 0.004 + 0.007, 0.03]
    ball = Ball("a pea", centre, 0.005)
    assert np.linalg.norm(centre - pose.points[-1]) - TIP_R - 0.005 > 0.010  # tip clear
    world = World(MODEL, Table(-5.0), [ball], 0.010)
    assert world.worst(q[None])[0] == pytest.approx(0.002 - 0.010, abs=1e-6)
    assert World(BARE, Table(-5.0), [ball], 0.010).worst(q[None])[0] > 0.0


def _scene_plan(kind: str):
    scene = load_scene("table")
    plan = plan_feed(MODEL, kind, scene=scene, options=FeedOptions(load_check="refuse"))
    foods = load_foods()
    target = next(it for it in scene.items if it.kind == kind)
    others = tuple((it.position_m, foods.foods[it.kind].radius_m) for it in scene.items
                   if it is not target)
    traj = plan.trajectory
    phases = [(p.name, p.start_s, p.end_s) for p in traj.phases]
    oscene = co.Scene(scene.table.top_z_m, scene.table.edge_x_m, target.position_m,
                      foods.foods[kind].radius_m, others)
    return plan, motion.check(load_spec(None), traj.times, traj.angles, oscene, plan.grasp,
                              phases[0][2], phases)


@pytest.mark.parametrize("kind", ["nut", "carrot"])
def test_the_pinch_plans_with_its_pads_clear_of_the_table(kind):
    """The table scene's pinches plan, and the independent checker (its own pad geometry)
    finds the pads clear: the nut's reach 5 mm short of the table while the tip rests on it
    (no contact is the rule there); the carrot's, planned without the pads, came within 1 mm
    of the table as it was carried off."""
    plan, chk = _scene_plan(kind)
    assert plan.grasp == "pinch"
    assert chk.faults == [], chk.faults
    assert chk.clearance_m["pads"] >= 0.010 - 1e-6
    assert chk.clearance_m["pads_on_food"] > 0.0
