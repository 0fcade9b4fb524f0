"""`trunkbot size`: the lightest servos that hold the feeding workspace, or a plain refusal.

Expected torques are worked out by hand from the e-manual's figures (see each test); the sized
config is checked by the planner's own load check, not by the sizing code.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import yaml

from trunkbot.behaviors.feeding import plan_feed
from trunkbot.behaviors.sizing import size_servos, supplies
from trunkbot.behaviors.workspace import Placement, Workspace, default_placements
from trunkbot.cli import main
from trunkbot.config import load_config, parse_config
from trunkbot.errors import PlanError
from trunkbot.hardware.control_table import MODELS
from trunkbot.model import TrunkModel


def _one_joint(payload_kg: float, structure: float = 0.0) -> tuple:
    """One 0.1 m segment pointing straight out along +x (tilt 90°), food at the tip."""
    raw = {"geometry": {"segments": [{"length_m": 0.1, "radius_m": 0.03}],
                        "tip_radius_m": 0.02},
           "base": {"tilt_deg": 90.0}, "mass": {"structure_kg_per_m": structure},
           "servos": [{"joint": 0, "role": "head", "id": 1},
                      {"joint": 0, "role": "pitch", "id": 2}]}
    cfg = parse_config(raw, "one.yaml")
    model = TrunkModel(cfg)
    ws = Workspace(np.zeros((1, 1, 2)), np.array([payload_kg]), np.array([[0.1, 0.0, 0.0]]),
                   np.zeros(1), np.zeros(1, dtype=int), [Placement("nut", scene="x")])
    return cfg, model, ws


def test_one_horizontal_joint_by_hand() -> None:
    # 0.3 kg at 0.1 m: 0.2943 N·m, plus the pair's own mass at 0.05 m. An XL330-M288 pair
    # (2 x 18 g) adds 0.0177 N·m: 0.312 N·m, 60 % of its 0.52 N·m stall: the lightest holds.
    cfg, model, ws = _one_joint(0.3)
    sizing = size_servos(cfg, model, ws)
    assert [a.model for a in sizing.axes] == ["XL330-M288", "XL330-M288"]
    loaded = max(sizing.axes, key=lambda a: a.torque_nm)
    assert loaded.torque_nm == pytest.approx(9.81 * (0.3 * 0.1 + 0.036 * 0.05), rel=1e-6)
    assert loaded.worst_load_fraction == pytest.approx(loaded.torque_nm / 0.52, rel=1e-6)
    assert sizing.total_mass_kg == pytest.approx(0.036)


def test_a_heavier_food_takes_the_next_lighter_servo_on_the_loaded_axis_only() -> None:
    # 0.5 kg: 0.49 N·m is 94 % of an XL330's 0.52; an XC330-M288 (0.93 N·m, 23 g) holds it at
    # 54 %. The axis that carries nothing (about the segment itself) keeps the 18 g XL330.
    cfg, model, ws = _one_joint(0.5)
    sizing = size_servos(cfg, model, ws)
    assert sorted(a.model for a in sizing.axes) == ["XC330-M288", "XL330-M288"]
    loaded = max(sizing.axes, key=lambda a: a.torque_nm)
    assert loaded.model == "XC330-M288"
    assert loaded.torque_nm == pytest.approx(9.81 * (0.5 * 0.1 + 0.041 * 0.05), rel=1e-6)


def test_no_servo_holds_a_very_heavy_food() -> None:
    # 20 kg at 0.1 m: 19.6 N·m, more than any X-series servo's 10.6 N·m
    cfg, model, ws = _one_joint(20.0)
    with pytest.raises(PlanError, match=r"joint 0.*19\.\d\d N·m.*XM540-W270.*would help") as e:
        size_servos(cfg, model, ws)
    assert e.value.reason == "unsafe_load"


def test_a_grid_placement_no_servo_holds_is_left_out_and_named() -> None:
    # two feeds: the scene's 0.3 kg at 0.1 m (0.31 N·m: an XL330 pair holds it) and a grid
    # point's 20 kg (19.6 N·m, beyond an XM540-W270's 0.8 x 10.6 N·m). The grid point is out of
    # reach of any trunk of these servos: left out, named with the torque it would need (the
    # strongest pair, 2 x 165 g, adds 9.81 x 0.33 x 0.05 N·m); the scene's feed is sized.
    cfg, model, _ = _one_joint(0.0)
    ws = Workspace(np.zeros((2, 1, 2)), np.array([0.3, 20.0]), np.array([[0.1, 0.0, 0.0]] * 2),
                   np.zeros(2), np.array([0, 1]),
                   [Placement("nut", scene="x"),
                    Placement("nut", position_m=(0.1, 0.0, 0.0), grid=True)])
    sizing = size_servos(cfg, model, ws)
    assert [a.model for a in sizing.axes] == ["XL330-M288", "XL330-M288"]
    assert len(sizing.beyond) == 1
    b = sizing.beyond[0]
    assert (b.placement, b.joint) == (1, 0)
    assert b.torque_nm == pytest.approx(9.81 * (20.0 * 0.1 + 0.33 * 0.05), rel=1e-6)
    assert b.fraction == pytest.approx(b.torque_nm / 10.6, rel=1e-6)
    # the same food where the user asked for it (not a grid point) must be held: exit 3
    ws.placements[1] = Placement("nut", position_m=(0.1, 0.0, 0.0))
    with pytest.raises(PlanError, match=r"joint 0.*19\.\d\d N·m"):
        size_servos(cfg, model, ws)


def test_a_joint_stays_on_one_supply_unless_mixing_is_allowed() -> None:
    # 1.0 kg at 0.1 m: 0.98 N·m, beyond an XC330's 0.93. The lightest pair that holds is an
    # XL430-W250 (1.4 N·m, 12 V) on the loaded axis with an 18 g XL330-M288 (5 V) on the
    # other: 9.81 (0.1 + 0.0752 x 0.05) = 1.018 N·m, 73 %. A joint on one supply takes a
    # 2XL430-W250 body (98.2 g, both axes 1.4 N·m at 12 V): 9.81 (0.1 + 0.0982 x 0.05)
    # = 1.029 N·m, 74 %; an XL430 pair (114.4 g) and a 2XC430 (102 g) are heavier.
    cfg, model, ws = _one_joint(1.0)
    mixed = size_servos(cfg, model, ws, one_supply_per_joint=False)
    assert sorted(a.model for a in mixed.axes) == ["XL330-M288", "XL430-W250"]
    one = size_servos(cfg, model, ws)
    assert [a.model for a in one.axes] == ["2XL430-W250", "2XL430-W250"]
    loaded = max(one.axes, key=lambda a: a.torque_nm)
    assert loaded.torque_nm == pytest.approx(9.81 * (1.0 * 0.1 + 0.0982 * 0.05), rel=1e-6)
    assert len(one.supplies) == 1 and one.supplies[0].voltage_v == 11.1  # its rated voltage


def test_servos_that_fit_their_segment_come_first() -> None:
    # 3.4 kg at the end of a 30 mm bone: 9.81 x 3.4 x 0.03 = 1.0 N·m, beyond an XC330's 0.93.
    # On one supply the lightest that holds is a 2XL430-W250 (98.2 g), but its 36 mm body
    # does not fit the 30 mm bone; two XL430-W250 side by side (28.5 mm, 114.4 g) do.
    raw = {"geometry": {"segments": [{"length_m": 0.03, "radius_m": 0.06}],
                        "tip_radius_m": 0.06},
           "base": {"tilt_deg": 90.0}, "mass": {"structure_kg_per_m": 0.0},
           "servos": [{"joint": 0, "role": "head", "id": 1},
                      {"joint": 0, "role": "pitch", "id": 2}]}
    cfg = parse_config(raw, "short.yaml")
    model = TrunkModel(cfg)
    ws = Workspace(np.zeros((1, 1, 2)), np.array([3.4]), np.array([[0.03, 0.0, 0.0]]),
                   np.zeros(1), np.zeros(1, dtype=int), [Placement("nut", scene="x")])
    assert [a.model for a in size_servos(cfg, model, ws).axes] == ["XL430-W250"] * 2
    lightest = size_servos(cfg, model, ws, fit_segments=False)
    assert [a.model for a in lightest.axes] == ["2XL430-W250"] * 2


def test_x330_and_x430_need_two_supplies() -> None:
    cfg, model, ws = _one_joint(0.5)
    chosen = list(size_servos(cfg, model, ws).axes)
    chosen[0] = replace(chosen[0], model="XM430-W350")
    out = supplies(chosen)
    assert sorted(s.voltage_v for s in out) == [5.0, 12.0]


HEAVY = """
name: too-heavy
geometry: {root_radius_m: 0.16, taper: 5.0, length_per_radius: 0.5}
joints: {count: 20}
mass: {structure_kg_per_m: 20.0}
"""


def test_cli_refuses_a_trunk_too_heavy_for_any_servo(tmp_path, capsys) -> None:
    path = tmp_path / "heavy.yaml"
    path.write_text(HEAVY)
    code = main(["size", "--config", str(path), "--scenes-only", "--food", "nut", "--json"])
    assert code == 3
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is False and out["reason"] == "unsafe_load"
    assert "no servo of the catalogue holds joint" in out["error"]
    assert "N·m" in out["error"] and "shorter" in out["error"]


# four nut placements within prototype8's reach (x 0.12 / 0.20 m, z -0.48 / -0.40 m)
P8_NUTS = [(0.1196, 0.0, -0.478), (0.1993, 0.093, -0.399), (0.1993, 0.0, -0.478),
           (0.1196, 0.093, -0.399)]


def test_sized_prototype8_passes_the_planners_load_check(tmp_path, capsys) -> None:
    """Not tuned for: prototype8, sized on four nut placements (`--at`; the built-in scenes are
    beyond its reach); the written config is then planned at each with the planner's refusing
    load check."""
    out_path = tmp_path / "p8-sized.yaml"
    at = [a for p in P8_NUTS for a in ("--at", "nut", *map(str, p))]
    code = main(["size", "--config", "prototype8", "--scenes-only", "--food", "nut", *at,
                 "--json", "--write", str(out_path)])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    limit = report["max_load_fraction"]
    assert report["placements"]["planned"] == 4
    assert len(report["placements"]["refused"]) == 3  # the scenes' nuts: out of its reach
    for j in report["joints"]:
        for role in ("head", "pitch"):
            assert j[role]["worst_load_fraction"] <= limit
            assert j[role]["mass_kg"] > 0 and "placement" in j[role]["pose"]
    assert report["total_mass_kg"] > report["servo_mass_kg"] > 0
    assert report["supplies"] and all(s["peak_current_a"] > 0 for s in report["supplies"])
    written = yaml.safe_load(out_path.read_text())
    assert len(written["servos"]) == 16
    cfg = load_config(out_path)
    model = TrunkModel(cfg)
    for pos in P8_NUTS:
        plan = plan_feed(model, "nut", np.array(pos))  # load check: refuse
        assert plan.load.worst_fraction <= limit + 1e-9


def test_default_trunk_is_sized_to_hold_itself() -> None:
    """The shipped trunk: 21 points, taper 5:1, l_i = w_i/2, 25°, and no servo above its
    load limit on the table scene (the full check is `plan FOOD --scene table`)."""
    cfg = load_config()
    assert cfg.n_joints == 20
    assert cfg.radii_m[0] / cfg.radii_m[-1] == pytest.approx(5.0)
    assert np.allclose(cfg.lengths_m, cfg.radii_m[:-1] / 2)
    assert math.degrees(cfg.base_tilt_rad) == pytest.approx(25.0)
    assert cfg.gripper is not None and cfg.gripper.model == "XL330-M288"
    # each joint's two servos run on one supply: their e-manual input ranges overlap
    for j in range(cfg.n_joints):
        head, pitch = (MODELS[s.model] for s in cfg.servos if s.joint == j)
        lo = max(head.input_voltage_v[0], pitch.input_voltage_v[0])
        hi = min(head.input_voltage_v[1], pitch.input_voltage_v[1])
        assert lo <= hi, f"joint {j}: {head.name} and {pitch.name} need different supplies"


def test_size_takes_extra_placements(capsys) -> None:
    code = main(["size", "--scenes-only", "--food", "nut", "--at", "nut", "0.33", "-0.21",
                 "-0.37", "--at", "nut", "3.0", "0.0", "-3.0", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    # the three built-in scenes' nuts and the first --at; the second is 4 m away
    assert out["placements"]["planned"] == 4
    assert out["placements"]["refused"] == ["nut at (3.00, 0.00, -3.00) m"]


@pytest.mark.parametrize("at", [["pear", "0.3", "0", "-0.5"], ["nut", "0.3", "x", "-0.5"],
                                ["nut", "0.3", "0", "inf"]])
def test_size_refuses_a_bad_placement(at, capsys) -> None:
    assert main(["size", "--scenes-only", "--at", *at]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_size_on_the_shipped_trunk_sizes_it(capsys):
    # a builder runs `size` on the shipped trunk first: it sizes it (exit 0). Its scenes are
    # part of the workspace the shipped servos were chosen for (the scenes and the benchmark's
    # grid), so no servo it picks for them alone is stronger than the shipped one
    code = main(["size", "--scenes-only", "--json"])
    assert code == 0, capsys.readouterr().err
    out = json.loads(capsys.readouterr().out)
    assert out["worst_load_fraction"] <= out["max_load_fraction"]
    assert out["placements"]["refused"] == [] and out["placements"]["beyond_catalogue"] == []
    shipped = {(s.joint, s.role): s.model for s in load_config().servos}
    for j in out["joints"]:
        for role in ("head", "pitch"):
            ours, theirs = j[role]["model"], shipped[(j["joint"], role)]
            assert MODELS[ours].stall_torque_nm <= MODELS[theirs].stall_torque_nm, (j, theirs)


def test_the_sizing_grid_is_the_feeding_benchmarks(monkeypatch) -> None:
    # `size` and benchmarks/feed_port.py (through benchmarks/feeding.py's generator) size and
    # measure the same workspace: every food at the benchmark's grid points (one side, y >= 0:
    # the trunk and the side rule are symmetric), relative to the trunk's length
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import feeding

    length = float(sum(load_config().lengths_m))
    ours = {(p.kind, p.position_m) for p in default_placements(trunk_length_m=length) if p.grid}
    theirs = {(p["food"], tuple(p["pos"])) for p in feeding.placements("thesis", length, False)
              if p["set"] == "grid" and p["pos"][1] >= 0.0}
    assert ours == theirs and len(ours) == 200
