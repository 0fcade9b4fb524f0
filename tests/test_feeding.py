"""Whole feeds: every kind on both sides over a (coarse) grid, checked sample by sample
with checks written here, not borrowed from the planner."""

import functools
import math

import numpy as np
import pytest

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import load_foods, load_scene
from trunkbot.errors import PlanError, UsageError
from trunkbot.hardware.control_table import model as servo_model

MODEL = trunkbot.load().model
FOODS = load_foods()
# near-low and far-high for each grasp (the wrap's reach is shorter: see the README)
POINTS = {"pinch": [(0.18, -0.64), (0.30, -0.60)], "wrap": [(0.18, -0.64), (0.24, -0.60)]}
CASES = [(kind, x, side * 0.12, z) for kind in FOODS.foods for side in (1, -1)
         for x, z in POINTS[FOODS.foods[kind].grasp]]


@functools.cache
def planned(kind, x, y, z, mouth="keyframes"):
    return plan_feed(MODEL, kind, np.array([x, y, z]),
                     options=FeedOptions(mouth=mouth, load_check="off"))


def velocity_limits():
    """Half the no-load speed of each servo's model (the documented default), rad/s (N, 2)."""
    out = np.empty((MODEL.n, 2))
    for s in MODEL.config.servos:
        out[s.joint, 0 if s.role == "head" else 1] = (
            0.5 * servo_model(s.model).no_load_speed_rpm * 2 * math.pi / 60)
    return out


def sign_changes(v):
    """Sign changes of one servo's velocity series, ignoring samples below 2 % of its peak."""
    keep = np.abs(v) > 0.02 * np.abs(v).max() if np.abs(v).max() > 0 else np.zeros_like(v, bool)
    s = np.sign(v[keep])
    return int(np.count_nonzero(s[1:] != s[:-1]))


def table_clearance(centres, radii, top, edge):
    """Distance of each sphere from the table block {x >= edge, z <= top}, by hand."""
    out = []
    for (x, _, z), r in zip(centres, radii, strict=True):
        if x >= edge and z <= top:
            out.append(-min(x - edge, top - z) - r)
        else:
            out.append(math.hypot(max(edge - x, 0.0), max(z - top, 0.0)) - r)
    return np.array(out)


WRAPPING = list(range(14, 21))  # P14…P20 on the 20-joint trunk: the wrap's contact points


def wrap_gaps_mm(pts, food, centre):
    """Gap (mm) from each wrapping sphere's surface to the food's, by hand."""
    return [round((float(np.linalg.norm(pts[k] - centre)) - MODEL.radii[k] - food.radius_m)
                  * 1000, 1) for k in WRAPPING]


def holds(pts, food, centre, grasp):
    """The simulator's rule: a pinch's tip within 10 mm of the food's surface; a wrap: at
    least 3 of P14…P20 within 25 mm of it."""
    if grasp == "pinch":
        return np.linalg.norm(pts[-1] - centre) - MODEL.radii[-1] - food.radius_m <= 0.010
    return sum(gap <= 25.0 for gap in wrap_gaps_mm(pts, food, centre)) >= 3


@pytest.mark.parametrize("kind, x, y, z", CASES)
def test_every_kind_on_both_sides(kind, x, y, z):
    food = FOODS.food(kind)
    plan = planned(kind, x, y, z)
    traj = plan.trajectory
    # converged, on the side the thesis's rule says
    assert all(s.converged for s in plan.scenes)
    assert [s.name for s in plan.scenes] == ["rest->food", "food->mouth", "mouth->rest"]
    assert plan.side == ("left" if y > 0 else "right")
    assert plan.grasp == food.grasp
    # within the joint limits at every sample
    lim = MODEL.config.limits_rad
    assert np.all(traj.angles >= lim[:, :, 0] - 1e-9) and np.all(traj.angles <= lim[:, :, 1] + 1e-9)
    # speeds and accelerations by finite differences
    dt = np.diff(traj.times)
    v = np.diff(traj.angles, axis=0) / dt[:, None, None]
    assert np.all(np.abs(v) <= velocity_limits()[None] + 1e-9)
    a = np.diff(v, axis=0) / ((dt[1:] + dt[:-1]) / 2)[:, None, None]
    assert np.all(np.abs(a) <= velocity_limits()[None] / 0.4 * 1.05)  # full speed in 0.4 s
    # at rest at every scene change (and at the start and the end)
    for t in [0.0, *(s.start_s + s.duration_s for s in plan.scenes)]:
        k = int(np.argmin(np.abs(traj.times - t)))
        near = v[max(0, k - 1):k + 1]
        # each servo within 2 % of its own limit (the root's XM540-W270 is 3.5x slower than
        # the tip's XL330-M288: one global figure would hold the tip to the root's speed)
        assert np.all(np.abs(near) < 0.02 * velocity_limits()[None])
    # no flesh sphere inside the table (top at the food's bottom, edge 3 cm in front of it)
    top, edge = z - food.radius_m, x - food.radius_m - 0.03
    grasp_t = plan.scenes[0].start_s + plan.scenes[0].duration_s
    for k in range(0, traj.times.size, 3):
        pts = MODEL.fk(traj.angles[k])
        assert table_clearance(pts, MODEL.radii, top, edge).min() > -0.0011
        if traj.times[k] < grasp_t - 1e-9:
            # nothing passes through the food before the grasp (grasping spheres may touch)
            d = np.linalg.norm(pts - [x, y, z], axis=1) - MODEL.radii - food.radius_m
            assert d.min() > -0.0031
    # the grasp itself
    q = traj.sample(grasp_t)
    pts = MODEL.fk(q)
    if food.grasp == "pinch":
        grip = np.array([x, y, z + food.radius_m + MODEL.radii[-1]])
        assert np.linalg.norm(pts[-1] - grip) < 0.0015
        assert pts[-3][2] > pts[-1][2] + 0.03  # coming down from above
    else:
        bearings = []
        for k in (14, 17, 20):
            d = pts[k] - [x, y, z]
            ring = food.radius_m + MODEL.radii[k]
            assert ring - 0.002 < math.hypot(d[0], d[1]) < ring + 0.03
            bearings.append(math.atan2(d[1], d[0]))
        # clockwise seen from above on the left, anticlockwise (mirrored) on the right
        turn = np.diff(np.unwrap(bearings))
        assert np.all(turn < 0) if y > 0 else np.all(turn > 0)
    # and it holds the food by the simulator's rule (trunkbot.sim.world)
    assert holds(pts, food, [x, y, z], plan.grasp), wrap_gaps_mm(pts, food, [x, y, z])
    # the last part of the reach (above the food -> grasp) has no back-and-forth
    above = next(k.t_s for k in plan.key_poses if k.name == "above the food")
    window = (traj.times[1:] > above + 1e-9) & (traj.times[1:] <= grasp_t + 1e-9)
    for j in range(MODEL.n):
        for r in range(2):
            assert sign_changes(v[window, j, r]) == 0, (j, r)


@pytest.mark.parametrize("kind", ["nut", "banana", "apple"])
def test_the_thesis_sequences_in_order(kind):
    plan = planned(kind, 0.18, 0.12, -0.64)
    names = [k.name for k in plan.key_poses]
    expected = {
        "nut": ["pull_toward_body", "entering_mouth", "in_mouth"],
        "banana": ["pull_toward_body", "raise_regrip", "entering_mouth", "in_mouth"],
        "apple": ["pull_unbent", "in_mouth_other_side"],
    }[kind]
    grasp = "grasp" if kind != "apple" else "wrapped"
    assert names[:3] == ["rest", "above the food", grasp]
    assert names[3] == "lift"
    assert names[4:4 + len(expected)] == expected
    assert names[-1] == "rest"
    # the trajectory really passes through each key pose, one after the other
    times = [k.t_s for k in plan.key_poses]
    assert times == sorted(times)
    for key in plan.key_poses:
        k = int(np.argmin(np.abs(plan.trajectory.times - key.t_s)))
        assert np.abs(plan.trajectory.angles[k] - key.angles).max() < 0.01


def test_mirror_symmetry():
    for kind in ("nut", "apple"):
        left = planned(kind, 0.18, 0.12, -0.64).trajectory
        right = planned(kind, 0.18, -0.12, -0.64).trajectory
        assert np.allclose(left.times, right.times)
        assert np.allclose(left.angles[:, :, 0], right.angles[:, :, 0], atol=1e-6)
        assert np.allclose(left.angles[:, :, 1], -right.angles[:, :, 1], atol=1e-6)


def test_centre_food_is_taken_from_the_left():
    plan = planned("apple", 0.18, 0.0, -0.64)
    assert plan.side == "left" and plan.scenes[0].converged


def test_mouth_by_keyframes_and_by_ik():
    kf = planned("nut", 0.18, 0.12, -0.64)
    by_ik = planned("nut", 0.18, 0.12, -0.64, mouth="ik")
    assert kf.mouth_error_m < 0.02
    assert by_ik.mouth_error_m < 0.002
    # the food (carried at the tip) really is at the mouth when the tip is in it
    t = by_ik.scenes[1].start_s + by_ik.scenes[1].duration_s
    k = int(np.argmin(np.abs(by_ik.trajectory.times - t)))
    assert np.linalg.norm(by_ik.food_m[k - 1] - MODEL.mouth) < 0.01
    assert [k.name for k in by_ik.key_poses][4:6] == ["below the mouth", "in the mouth"]


def test_json_report_fields():
    out = planned("nut", 0.18, 0.12, -0.64).to_json()
    for key in ("ok", "food", "grasp", "side", "phases", "grasp_error_m", "mouth_error_m",
                "duration_s", "max_joint_speed_dps", "min_clearance_m", "worst_load_margin"):
        assert key in out
    assert {"name", "start_s", "duration_s", "converged"} <= set(out["phases"][0])
    assert out["min_clearance_m"] >= 0


def test_refusals_say_why_and_what_was_tried():
    # beyond the trunk's length plus its flesh and the food's radius: refused at once
    with pytest.raises(PlanError, match=r"out of reach: .* beyond the trunk's length 0\.828 m") \
            as beyond:
        plan_feed(MODEL, "nut", np.array([0.9, 0.0, -0.6]))
    assert beyond.value.reason == "out_of_reach"
    # a wrap whose first wrapping point (P14) cannot come near the food: refused at once
    with pytest.raises(PlanError, match=r"out of reach for a wrap: its centre is 0\.854 m "
                       r"from the root, and the first wrapping point P14") as wrap:
        plan_feed(MODEL, "cabbage", np.array([0.6, 0.1, -0.6]))
    assert wrap.value.reason == "out_of_reach" and wrap.value.tried
    with pytest.raises(UsageError, match="unknown food 'pizza'"):
        plan_feed(MODEL, "pizza", np.array([0.2, 0.0, -0.6]))
    scene = load_scene("table")
    low = type(scene)("t", "t.yaml", scene.table, (type(scene.items[0])(
        "nut", np.array([0.3, 0.0, -0.7])),))
    with pytest.raises(UsageError, match="below the table"):
        plan_feed(MODEL, "nut", scene=low)


def test_food_beyond_the_old_distance_rule_plans_when_a_grasp_pose_exists():
    """0.98 L from the root was once refused unsearched; the oracle (tests/oracle) finds a pinch
    pose for this banana 0.812 m from P0 (0.98 L = 0.811 m; the table at its bottom)."""
    pos = np.array([0.248321, -0.206934, -0.744964])
    assert np.linalg.norm(pos - MODEL.base_position) > 0.98 * MODEL.lengths.sum()
    plan = planned("banana", *pos)
    assert plan.grasp == "pinch" and plan.min_clearance_m >= 0


def test_the_40_x430_trunk_cannot_hold_itself_and_the_plan_says_so():
    """With the servo masses of config/thesis-x430.yaml, the gravity torque on the root and on
    the first XL430s exceeds their stall torque in nearly every feeding pose (a nut out in
    front here; close in and low the load-aware planner finds motions they hold): the load
    check refuses."""
    x430 = trunkbot.load("trunkbot/data/thesis-x430.yaml").model
    with pytest.raises(PlanError, match=r"joint \d+ (head|pitch) servo must hold .* stall"):
        plan_feed(x430, "nut", np.array([0.3, 0.0, -0.5]))
    plan = plan_feed(x430, "nut", np.array([0.3, 0.0, -0.5]),
                     options=FeedOptions(load_check="off"))
    assert plan.load.worst_fraction > 1.0 and not plan.load_ok


def test_the_default_trunk_holds_itself():
    """The shipped trunk (sized by `trunkbot size`) passes the refusing load check."""
    plan = plan_feed(MODEL, "nut", np.array([0.18, 0.12, -0.64]))
    assert plan.load_ok and plan.load.worst_fraction <= MODEL.config.mass.max_load_fraction


def test_a_lighter_trunk_with_another_joint_count_passes_the_load_check():
    proto = trunkbot.load("trunkbot/data/prototype8.yaml").model
    plan = plan_feed(proto, "nut", np.array([0.2, 0.08, -0.45]))
    assert plan.load_ok and plan.load.worst_fraction <= proto.config.mass.max_load_fraction
    assert plan.trajectory.angles.shape[1:] == (8, 2)
    assert plan.grasp_error_m < 0.001


def test_gravity_torque_by_hand():
    """One horizontal segment of 1 kg, 0.2 m long: 0.981 N·m about the root's head axis."""
    from trunkbot.behaviors.load import gravity_torques
    from trunkbot.config import parse_config
    from trunkbot.model import TrunkModel

    raw = {"geometry": {"segments": [{"length_m": 0.2, "radius_m": 0.05}],
                        "tip_radius_m": 0.04}, "base": {"tilt_deg": 90.0},
           "mass": {"segments_kg": [1.0]}}
    m = TrunkModel(parse_config(raw, "one.yaml"))
    assert m.fk(m.straight())[1] == pytest.approx([0.2, 0, 0], abs=1e-12)  # horizontal
    tau = gravity_torques(m, m.straight(), np.array([1.0]))
    # moment of 9.81 N at 0.1 m about the world y axis (the head axis): |τ| = 0.981
    assert abs(tau[0, 0]) == pytest.approx(0.981)
    assert tau[0, 1] == pytest.approx(0.0, abs=1e-12)
    tau2 = gravity_torques(m, m.straight(), np.array([1.0]), 0.5, np.array([0.2, 0, 0]))
    assert abs(tau2[0, 0]) == pytest.approx(0.981 + 0.5 * 9.81 * 0.2)


def test_the_wrap_closes_around_the_apple_where_the_qa_report_saw_no_grasp():
    """`trunkbot feed apple --at 0.35 0.15 -0.55 --dry-run`: the planner had widened the wrap's
    gap to 5 x wrap_gap_m (25 mm): no wrapping sphere came within 25 mm of the apple and the
    simulator saw no grasp. The wrap now closes (gaps widened in small steps)."""
    food = FOODS.food("apple")
    centre = [0.35, 0.15, -0.55]
    plan = planned("apple", *centre)
    wrapped = next(k for k in plan.key_poses if k.name == "wrapped")
    pts = MODEL.fk(wrapped.angles)
    assert holds(pts, food, centre, "wrap"), wrap_gaps_mm(pts, food, centre)
    assert max(wrap_gaps_mm(pts, food, centre)) < 25.0  # the whole wrap, not three points
    # and the kinematic simulator, following the planned motion, picks it up and eats it
    from trunkbot.behaviors.feeding import holding_frame
    from trunkbot.sim.world import SceneSpec, simulate

    scene = SceneSpec(np.array(centre), food.radius_m, plan.mouth_m, plan.table, "wrap",
                      tuple(WRAPPING), holding_frame(MODEL, "wrap"))
    seen = simulate(MODEL, plan.trajectory.times, plan.trajectory.angles, scene)
    assert seen.grasped and seen.reached_mouth


@pytest.mark.parametrize(("kind", "at"), [("nut", (0.26, 0.12, -0.628))])
def test_a_wrap_that_would_not_hold_the_food_is_refused(kind, at):
    """The trunk's wrapping end is 3-5 cm thick: around a nut lying on a table its spheres
    stay more than 2 cm from it, so the wrap would not hold: refused, saying why (exit 3).

    (The nut alone on its table, where the table scene had it before its items were spread
    out: there the neighbours, now obstacles, leave no room for a wrap at all. The banana and
    the carrot, 15-18 mm thick, are no longer in this list: with the wrapping flesh kept
    planning.clearance_m above the table, the wrap sits higher and comes within the
    simulator's hold distance of them.)"""
    with pytest.raises(PlanError, match=rf"the wrap would not hold the {kind} at .*P14–P20 "
                                        r"within 20 mm .*try --grasp pinch") as refused:
        plan_feed(MODEL, kind, np.array(at), options=FeedOptions(grasp="wrap",
                                                                  load_check="off"))
    assert refused.value.reason == "no_hold"


def test_every_grasp_of_the_shipped_scenes_holds_its_food():
    for name in ("table", "table-mirrored"):
        scene = load_scene(name)
        for item in scene.items:
            food = FOODS.food(item.kind)
            plan = plan_feed(MODEL, item.kind, scene=scene,
                             options=FeedOptions(load_check="off"))
            q = plan.trajectory.sample(plan.scenes[0].start_s + plan.scenes[0].duration_s)
            assert holds(MODEL.fk(q), food, item.position_m, plan.grasp), (name, item.kind)


def test_implausible_scene_items_are_refused_before_planning():
    scene = load_scene("table")
    item = type(scene.items[0])
    for bad, message in [
            (item("peanut", np.array([0.3, 0.0, -0.628])),
             r"t\.yaml: items\[1\]: unknown food kind 'peanut' \(known: nut, banana"),
            (item("nut", np.array([0.3, 0.0, -0.50])),
             r"t\.yaml: items\[1\]: the nut is 128 mm above the table"),
            (item("nut", np.array([0.05, 0.0, -0.628])),
             r"t\.yaml: items\[1\]: the nut at x=0\.050 m is off the table")]:
        odd = type(scene)("t", "t.yaml", scene.table, (scene.items[0], bad))
        with pytest.raises(UsageError, match=message):
            plan_feed(MODEL, "nut", scene=odd, options=FeedOptions(load_check="off"))
