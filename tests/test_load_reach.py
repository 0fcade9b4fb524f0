"""Where no grasp pose exists that the servos hold, `plan` refuses it and says why (issue 10).

"No grasp pose the servos hold" is the independent oracle's answer (tests/oracle/load.py: its
own grasp-pose search, with the servos' static load from the servo data's masses as one more
condition), not the planner's.
"""

from __future__ import annotations

import json

import numpy as np
from oracle import collision as co
from oracle import load as ol
from oracle.spec import load_spec

import trunkbot
from trunkbot.behaviors.foods import load_foods
from trunkbot.cli import main

# a cabbage high, far out and to the side (a placement of the feeding benchmark's random set):
# the trunk must be held out nearly level and twisted to wrap it. (The oracle's search is a
# local one: where it finds no pose the servos hold, the planner may still find one, as it
# does at x = 0.5 L, z = -0.45 L of the grid; this placement is well beyond: 114 % of stall.)
CABBAGE_AT = (0.452255, -0.320071, -0.312864)


def test_a_placement_no_servo_holds_is_refused_naming_joint_and_torque(capsys) -> None:
    trunk = trunkbot.load(None)
    spec, mass = load_spec(None), ol.mass_spec(trunk.model.config)
    cabbage = load_foods().food("cabbage")
    pos = np.array(CABBAGE_AT)
    scene = co.Scene(float(pos[2] - cabbage.radius_m), float(pos[0] - cabbage.radius_m - 0.03),
                     pos, cabbage.radius_m, ())
    oracle = ol.holdable(spec, mass, scene, cabbage.grasp, cabbage.mass_kg)
    assert oracle.exists and not oracle.holdable, oracle  # the premise: within reach, not held

    code = main(["plan", "cabbage", "--at", *map(str, CABBAGE_AT), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 3 and out["ok"] is False
    assert out["reason"] == "unsafe_load", out
    msg = out["error"]
    assert "joint " in msg and "servo must hold" in msg and "N·m" in msg and "stall" in msg
    # what would help: where the food is, stronger servos (and how to size for them)
    assert "nearer the root or lower" in msg
    assert f"trunkbot size --at cabbage {CABBAGE_AT[0]:.3f}" in msg
    assert "--load-check warn" in msg
