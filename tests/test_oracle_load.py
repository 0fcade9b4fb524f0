"""The oracle's static load (tests/oracle/load.py) measures what it claims to.

Its torques agree with trunkbot's load model (derived separately), a horizontal segment's
torque is worked out by hand, and a holdable grasp pose it returns passes the grasp-pose
acceptance test and the load limit, each checked again here.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracle import collision as co
from oracle import grasp_pose
from oracle import load as ol
from oracle.spec import load_spec, spec_from_config

import trunkbot
from trunkbot.behaviors.foods import load_foods
from trunkbot.behaviors.load import gravity_torques, segment_masses, tip_mass_kg
from trunkbot.config import parse_config


def test_torques_match_trunkbots_load_model() -> None:
    trunk = trunkbot.load(None)
    spec, mass = load_spec(None), ol.mass_spec(trunk.model.config)
    rng = np.random.default_rng(5)
    q = rng.uniform(trunk.model.lower(), trunk.model.upper(), size=(6, spec.n, 2))
    food = np.array([0.3, -0.1, -0.5])
    ours = ol.torques(spec, mass, q, 0.12, food)
    for k in range(q.shape[0]):
        theirs = gravity_torques(trunk.model, q[k], segment_masses(trunk.model.config), 0.12,
                                 food, tip_mass_kg(trunk.model.config))
        np.testing.assert_allclose(ours[k], theirs, atol=1e-9)


def test_a_horizontal_segment_by_hand() -> None:
    # one 0.1 m segment straight out along +x (tilt 90°), an XM430-W350 pair (2 x 82 g) and
    # 0.5 kg/m of frame at its middle, a 30 g gripper and 0.2 kg of food at its tip:
    # 9.81 (0.214 x 0.05 + 0.23 x 0.1) N·m about the pitch... or head axis, whichever is level
    raw = {"geometry": {"segments": [{"length_m": 0.1, "radius_m": 0.03}],
                        "tip_radius_m": 0.02},
           "base": {"tilt_deg": 90.0}, "mass": {"structure_kg_per_m": 0.5},
           "gripper": {"id": 3, "model": "XL330-M288", "mass_kg": 0.03, "open_deg": 60,
                       "closed_deg": -30, "goal_current_ma": 300, "opening_m": 0.06},
           "servos": [{"joint": 0, "role": "head", "id": 1, "model": "XM430-W350"},
                      {"joint": 0, "role": "pitch", "id": 2, "model": "XM430-W350"}]}
    cfg = parse_config(raw, "one.yaml")
    spec = spec_from_config(cfg, np.zeros((1, 2)))
    mass = ol.mass_spec(cfg)
    assert mass.segment_kg[0] == pytest.approx(0.05 + 2 * 0.082)
    tau = ol.torques(spec, mass, np.zeros((1, 1, 2)), 0.2, np.array([0.1, 0.0, 0.0]))[0, 0]
    assert float(np.max(np.abs(tau))) == pytest.approx(
        9.81 * (0.214 * 0.05 + (0.03 + 0.2) * 0.1), rel=1e-9)
    assert float(np.min(np.abs(tau))) == pytest.approx(0.0, abs=1e-12)
    assert ol.fractions(spec, mass, np.zeros((1, 1, 2)), 0.2,
                        np.array([0.1, 0.0, 0.0])).max() == pytest.approx(
        float(np.max(np.abs(tau))) / 4.1, rel=1e-9)


def test_a_holdable_pose_is_valid_and_held() -> None:
    # a banana low and to the side: the plain solver's first pose loads joint 8's pitch
    # servo beyond its limit; the load-aware search finds one that the servos hold
    trunk = trunkbot.load(None)
    spec, mass = load_spec(None), ol.mass_spec(trunk.model.config)
    banana = load_foods().food("banana")
    pos = np.array([0.165548, -0.206934, -0.496643])
    scene = co.Scene(float(pos[2] - banana.radius_m), float(pos[0] - banana.radius_m - 0.03),
                     pos, banana.radius_m, ())
    res = ol.holdable(spec, mass, scene, banana.grasp, banana.mass_kg)
    assert res.exists and res.holdable
    assert res.held_fraction <= mass.limit < res.fraction
    # the pose itself, checked again: the grasp-pose acceptance test and the load
    plain = grasp_pose._Problem(spec, scene, banana.grasp)
    assert res.angles is not None and plain.why_not(res.angles) == ""
    assert ol.fractions(spec, mass, res.angles[None], banana.mass_kg, pos).max() <= mass.limit
    first = grasp_pose.solve(spec, scene, banana.grasp)
    assert first.found and ol.fractions(spec, mass, first.angles[None], banana.mass_kg,
                                        pos).max() == pytest.approx(res.fraction)
