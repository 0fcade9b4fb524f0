"""`plan all` / `feed all`: every item of a scene in turn, the ones left on the table as
obstacles, the ones that cannot be fed reported one by one."""

import json

import numpy as np

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions
from trunkbot.behaviors.foods import Item, Scene, load_foods, load_scene
from trunkbot.behaviors.meal import plan_meal
from trunkbot.cli import main

MODEL = trunkbot.load().model
FOODS = load_foods()


def flesh_gap(model, angles, centre, radius):
    """The smallest gap (m) from the trunk's flesh (spheres at P_i and halfway between) to a
    sphere, by hand."""
    pts = model.fk(angles)
    mids = (pts[:-1] + pts[1:]) / 2
    r_mid = (model.radii[:-1] + model.radii[1:]) / 2
    c = np.vstack([pts[1:], mids[1:]])
    r = np.concatenate([model.radii[1:], r_mid[1:]])
    return float((np.linalg.norm(c - centre, axis=1) - r - radius).min())


def test_every_item_of_the_table_is_eaten_and_the_rest_stay_clear():
    scene = load_scene("table")
    meal = plan_meal(MODEL, scene, FeedOptions(load_check="off"))
    assert [c.kind for c in meal.courses] == [it.kind for it in scene.items]
    assert all(c.plan is not None for c in meal.courses)
    clearance = MODEL.config.planning.clearance_m
    for k, c in enumerate(meal.courses):
        traj = c.plan.trajectory
        for later in scene.items[k + 1:]:  # still on the table while item k is eaten
            r = FOODS.food(later.kind).radius_m
            gaps = [flesh_gap(MODEL, a, later.position_m, r) for a in traj.angles[::4]]
            assert min(gaps) > clearance - 0.002, (c.kind, later.kind, min(gaps))
    # the feeds play one after another, from rest to rest: no jump between them
    t = meal.trajectory
    step = np.abs(np.diff(t.angles, axis=0)).max()
    assert step < np.radians(2.0)
    assert np.isclose(t.duration_s, sum(c.plan.duration_s for c in meal.courses))


def test_an_item_out_of_reach_is_reported_and_the_others_still_eaten():
    table = load_scene("table").table
    scene = Scene("two", "two.yaml", table, (
        Item("nut", np.array([0.95, 0.0, -0.628])),  # beyond the trunk's 0.83 m
        Item("banana", np.array([0.34, -0.10, -0.622]))))
    meal = plan_meal(MODEL, scene, FeedOptions(load_check="off"))
    far, banana = meal.courses
    assert far.plan is None and far.reason == "out_of_reach" and "out of reach" in far.error
    assert banana.plan is not None
    assert meal.to_json()["ok"] is False and meal.to_json()["planned"] == 1


def test_plan_all_cli(capsys):
    code = main(["plan", "all", "--scene", "low-table", "--load-check", "off", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["ok"] is True
    assert [i["food"] for i in out["items"]] == ["nut", "banana", "carrot"]
    code = main(["plan", "all", "--at", "0.3", "0", "-0.6"])
    assert code == 2 and "give --scene FILE" in capsys.readouterr().err
