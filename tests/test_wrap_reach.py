"""A trunk too short to wrap is told so in one line, before any solving — by the library
(`plan_feed`), so `plan`, `feed`, `plan all` and the benchmark all get the same answer."""

from __future__ import annotations

import json

import numpy as np
import pytest

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.cli import main
from trunkbot.errors import PlanError


def test_prototype8_is_too_short_to_wrap_the_apple(capsys) -> None:
    code = main(["plan", "apple", "--at", "0.15", "0.0", "-0.40", "--config",
                 "prototype8", "--json"])
    assert code == 3
    out = json.loads(capsys.readouterr().out)
    assert out["reason"] == "too_short_to_wrap"
    assert "too short to wrap the apple" in out["error"] and "\n" not in out["error"]
    assert "--grasp pinch" in out["error"] and "12 joints" in out["error"]


@pytest.mark.parametrize("kind", ["apple", "cabbage"])
def test_the_library_refuses_the_same_wrap_wherever_the_food_is(kind) -> None:
    """Where a kinematic wrap exists (the benchmark's grid, the planner once placed one)."""
    model = trunkbot.load("prototype8").model
    for at in ((0.22, 0.0, -0.4125), (0.3, 0.1, -0.35)):
        with pytest.raises(PlanError) as exc:
            plan_feed(model, kind, np.array(at), options=FeedOptions(load_check="off"))
        assert exc.value.reason == "too_short_to_wrap"


def test_a_meal_names_the_wrap_it_cannot_make_and_eats_the_rest(tmp_path, capsys) -> None:
    scene = tmp_path / "near.yaml"  # within prototype8's reach (the shipped table is not)
    scene.write_text("name: near\ntable: {top_z_m: -0.46, edge_x_m: 0.12}\nitems:\n"
                     "  - {kind: nut, position_m: [0.22, 0.08, -0.448]}\n"
                     "  - {kind: apple, position_m: [0.25, -0.12, -0.42]}\n")
    code = main(["plan", "all", "--scene", str(scene), "--config", "prototype8", "--json",
                 "--load-check", "off"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out
    assert [(it["food"], it["ok"], it.get("reason")) for it in out["items"]] == [
        ("nut", True, None), ("apple", False, "too_short_to_wrap")]


def test_the_thesis_trunk_still_wraps(capsys) -> None:
    assert main(["plan", "apple", "--scene", "table", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["grasp"] == "wrap"


def test_the_feeding_reports_too_short_list_is_what_the_rule_refuses(monkeypatch) -> None:
    # benchmarks/feeding_report.py states the refused (trunk, food) pairs itself, so that the
    # coverage denominator does not move with the rule: they must be exactly the rule's
    from pathlib import Path

    from trunkbot.behaviors.foods import load_foods
    from trunkbot.behaviors.wrap_reach import check_wrap

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import feeding_report

    refused = set()
    for trunk in ("thesis", "prototype8"):
        model = trunkbot.load(None if trunk == "thesis" else trunk).model
        for name, food in load_foods().foods.items():
            if food.grasp != "wrap":
                continue
            try:
                check_wrap(model, food)
            except PlanError:
                refused.add((trunk, name))
    assert refused == feeding_report.TOO_SHORT_TO_WRAP
