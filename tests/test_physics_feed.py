"""The must-show of issue 13: the README's apple feed in physics, through the real SDK on the
physics emulator's pty, ends with the apple in the mouth, moved there by contacts only.

It does not (docs/physics.md, "What physics shows about today's feeds"): the shipped trunk's
wrap presses on the apple from one side only (about 85° of it), where two squeezed ends of an
arc hold a ball by friction only beyond 90° (μ = 1). Played by ideal servos the same plan fails
the same way (benchmarks/wrap_ideal.py), while a wrap laid by hand from P11 (129°) with its
ends squeezed together lifts the apple: the planner does not make that wrap yet, and the
emulated servos sag several centimetres off the plan at the wrapping end while they move. The
test is kept, strict: the day a trunk, a wrap or a grasp makes it pass, the mark must go.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="the planned wrap covers 87° of the apple, one-sided: two squeezed "
                   "ends hold it only beyond 90° (docs/physics.md)")
def test_the_apple_feed_in_physics_ends_in_the_mouth(tmp_path):
    res = subprocess.run([sys.executable, "-m", "trunkbot", "feed", "apple", "--scene", "table",
                          "--dry-run", "--physics", "--json", "--no-progress"],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    if not res.stdout:  # a crash is not the expected failure (pytest.fail is no AssertionError)
        pytest.fail(f"no JSON (exit {res.returncode}): {res.stderr[-400:]}")
    out = json.loads(res.stdout)
    food = out["executed"]["physics"]["food"]
    assert food["fate"] != "untouched"  # moved, and only by contacts: nothing else moves it
    assert food["eaten"], res.stderr
    assert food["to_mouth_min_m"] <= 0.04
    assert res.returncode == 0, res.stderr
