"""A trunk too short to wrap is told so in one line, before any solving."""

from __future__ import annotations

import json

from trunkbot.cli import main


def test_prototype8_is_too_short_to_wrap_the_apple(capsys) -> None:
    code = main(["plan", "apple", "--at", "0.15", "0.0", "-0.40", "--config",
                 "prototype8", "--json"])
    assert code == 3
    out = json.loads(capsys.readouterr().out)
    assert out["reason"] == "too_short_to_wrap"
    assert "too short to wrap the apple" in out["error"] and "\n" not in out["error"]
    assert "--grasp pinch" in out["error"] and "12 joints" in out["error"]


def test_the_thesis_trunk_still_wraps(capsys) -> None:
    assert main(["plan", "apple", "--scene", "table", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["grasp"] == "wrap"
