"""`trunkbot plan`: JSON, the motion file, the picture, and exit codes."""

import json
import os
from pathlib import Path

import pytest
from _helpers import deadline

from trunkbot.cli import main
from trunkbot.motion.motion_file import read_motion

LIGHT = "trunkbot/data/prototype8.yaml"  # a trunk whose servos hold it (the default's do not)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_json_motion_file_and_picture(capsys, tmp_path):
    csv, png = tmp_path / "nut.csv", tmp_path / "nut.png"
    code, out, err = run(capsys, "plan", "nut", "--at", "0.2", "0.08", "-0.45", "--config",
                         LIGHT, "--json", "--out", str(csv), "--render", str(png))
    assert code == 0, err
    d = json.loads(out)
    assert d["ok"] is True and d["food"] == "nut" and d["grasp"] == "pinch"
    assert d["side"] == "left"
    assert [p["name"] for p in d["phases"]] == ["rest->food", "food->mouth", "mouth->rest"]
    assert all(p["converged"] for p in d["phases"])
    for key in ("grasp_error_m", "mouth_error_m", "duration_s", "max_joint_speed_dps",
                "min_clearance_m", "worst_load_margin"):
        assert isinstance(d[key], float)
    assert d["phases"][2]["start_s"] + d["phases"][2]["duration_s"] == pytest.approx(
        d["duration_s"], abs=1e-5)
    meta, traj = read_motion(csv)
    assert meta.joints == 8 and meta.extra["food"] == "nut" and meta.rate_hz == 100.0
    # replay can name the segment that differs: prototype8.yaml's name and segment lengths
    assert meta.extra.get("trunk") == "prototype-8"
    assert meta.extra.get("segment_lengths_mm") == [90.0, 85.0, 80.0, 75.0, 65.0, 60.0, 50.0,
                                                    45.0]
    assert traj.duration_s == pytest.approx(d["duration_s"], abs=1e-5)
    assert [p.name for p in traj.phases] == ["rest->food", "food->mouth", "mouth->rest"]
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_human_output(capsys):
    code, out, _ = run(capsys, "plan", "nut", "--at", "0.2", "0.08", "-0.45", "--config", LIGHT)
    assert code == 0 and "rest->food" in out and "worst servo load" in out


@pytest.mark.parametrize("argv, code, message", [
    (["plan", "pizza", "--at", "0.2", "0", "-0.6"], 2, "unknown food 'pizza'"),
    (["plan", "nut", "--at", "0.2", "nan", "-0.6"], 2, "not a finite number"),
    (["plan", "nut", "--at", "0.2", "x", "-0.6"], 2, "'x' is not a number"),
    (["plan", "nut", "--at", "0.9", "0", "-0.6"], 3, "out of reach"),
    (["plan", "nut", "--scene", "nope.yaml"], 2, "no such file"),
    (["plan", "apple", "--scene", "low-table"], 2, "the scene has no apple"),
    # the 40 x X430 trunk's servos cannot hold it (docs/building.md): refused, joint named
    # (out in front: close in and low, the load-aware planner finds a motion they hold)
    (["plan", "nut", "--at", "0.3", "0.0", "-0.5", "--config",
      "thesis-x430"], 3, "servo must hold"),
])
def test_refusals_and_exit_codes(capsys, argv, code, message):
    got, out, err = run(capsys, *argv, "--json")
    assert got == code
    d = json.loads(out)
    assert d["ok"] is False and message in d["error"] and d["exit_code"] == code
    assert message in err


def test_food_below_the_table_is_bad_input(capsys, tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("table: {top_z_m: -0.6}\n"
                     "items:\n  - {kind: nut, position_m: [0.3, 0, -0.7]}\n")
    code, _, err = run(capsys, "plan", "nut", "--scene", str(scene))
    assert code == 2 and "below the table" in err


def test_load_check_can_be_relaxed_with_a_warning(capsys):
    # out in front (near the root and low, the planner finds a motion the X430s nearly hold)
    code, out, err = run(capsys, "plan", "nut", "--at", "0.3", "0.0", "-0.5", "--json",
                         "--load-check", "warn", "--config", "thesis-x430")
    assert code == 0
    d = json.loads(out)
    assert d["worst_load_margin"] > 1.0 and d["warnings"] and "warning: static load" in err


def test_scene_and_grasp_override(capsys):
    code, out, err = run(capsys, "plan", "apple", "--scene", "table", "--json",
                         "--load-check", "off", "--mouth", "ik")
    assert code == 0, err
    d = json.loads(out)
    assert d["grasp"] == "wrap" and d["mouth_error_m"] < 0.002


@pytest.mark.parametrize("extra", [["--scaling", "trapezoid"], ["--scaling", "thesis"],
                                   ["--blend", "slerp"]])
def test_other_scalings_and_blends(capsys, extra):
    code, out, err = run(capsys, "plan", "nut", "--at", "0.2", "0.08", "-0.45", "--config",
                         LIGHT, "--json", *extra)
    assert code == 0, err
    d = json.loads(out)
    assert all(p["converged"] for p in d["phases"])
    if "--scaling" in extra:
        assert d["scaling"] == extra[1]


def refused(capsys, *argv):
    """Run a command that must be refused: (exit code, its one stderr line)."""
    code, _, err = run(capsys, *argv)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return code, lines[0]


def test_a_binary_scene_is_one_line_not_a_traceback(capsys, tmp_path):
    scene = tmp_path / "photo.png"
    scene.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8)
    code, line = refused(capsys, "plan", "nut", "--scene", str(scene))
    assert code == 2 and f"{scene}: not a text file" in line


def test_a_pipe_as_scene_is_refused_not_waited_for(capsys, tmp_path):
    fifo = tmp_path / "scene.yaml"
    os.mkfifo(fifo)
    with deadline():
        code, line = refused(capsys, "plan", "nut", "--scene", str(fifo))
    assert code == 2 and f"{fifo}: is not a regular file" in line


def test_a_yaml_error_in_a_scene_is_one_line(capsys, tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("table: {top_z_m: -0.64\nitems: [\n")
    code, line = refused(capsys, "plan", "nut", "--scene", str(scene))
    assert code == 2 and f"{scene}: line " in line and "<unicode string>" not in line


SCENE_HEAD = "table: {top_z_m: -0.64, edge_x_m: 0.14}\nitems:\n"
NUT, APPLE = ("  - {kind: nut, position_m: [0.26, 0.12, -0.628]}\n",
              "  - {kind: apple, position_m: [0.20, 0.12, -0.600]}\n")


@pytest.mark.parametrize("item, message", [
    # the QA report's cases: 12 cm above the table, in front of its edge, an unknown kind
    ("  - {kind: nut, position_m: [0.30, 0.0, -0.50]}\n",
     "items[2]: the nut is 128 mm above the table: its lowest point is at z=-0.512 m, "
     "the top at z=-0.640 m"),
    ("  - {kind: nut, position_m: [0.05, 0.0, -0.628]}\n",
     "items[2]: the nut at x=0.050 m is off the table: its centre is 90 mm in front of the "
     "near edge at x=0.140 m"),
    ("  - {kind: peanut, position_m: [0.30, 0.0, -0.628]}\n",
     "items[2]: unknown food kind 'peanut' (known: nut, banana, carrot, apple, cabbage)"),
])
def test_implausible_scenes_are_refused_before_planning(capsys, tmp_path, item, message):
    scene = tmp_path / "scene.yaml"
    scene.write_text(SCENE_HEAD + NUT + APPLE + item)
    # the planned nut (items[0]) is fine; the scene as a whole is not
    code, line = refused(capsys, "plan", "nut", "--scene", str(scene), "--config", LIGHT)
    assert code == 2 and f"error: {scene}: {message}" in line


def test_at_still_builds_its_own_table(capsys):
    code, out, err = run(capsys, "plan", "nut", "--at", "0.2", "0.08", "-0.45", "--config",
                         LIGHT, "--json")
    assert code == 0, err
    assert json.loads(out)["ok"] is True


def test_a_food_with_no_clear_way_to_it_is_one_line_with_a_next_step(capsys, tmp_path):
    # High up: the implicit table is 21 cm below the root; the keyframes planner refuses it
    # (its fixed keyframes pass through that table).
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, _out, err = run(capsys, "plan", "nut", "--at", "0.3", "0", "-0.2",
                             "--load-check", "off", "--planner", "keyframes")
    assert code == 3
    assert len(err.strip().splitlines()) == 1
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]  # no 1/0 in IK
    assert "inside the table" in err and "try it lower or farther out" in err
    # The example (#9): the keyframes needed --mouth ik to plan it; the default
    # planner plans it as it is.
    code, _out, err = run(capsys, "plan", "nut", "--at", "0.30", "0.05", "-0.55",
                          "--load-check", "off", "--planner", "keyframes")
    assert code == 3
    code, _out, err = run(capsys, "plan", "nut", "--at", "0.30", "0.05", "-0.55",
                          "--load-check", "off")
    assert code == 0, err
    # With 4 cm of clearance asked for, there is no clear grasp: one line, a reason, what
    # was tried, and a next step.
    text = (Path("trunkbot") / "data" / "trunk.yaml").read_text()
    assert "  clearance_m: 0.010" in text
    wide = tmp_path / "wide.yaml"
    wide.write_text(text.replace("  clearance_m: 0.010", "  clearance_m: 0.040"))
    code, out, err = run(capsys, "plan", "nut", "--at", "0.3", "0", "-0.2", "--load-check",
                         "off", "--config", str(wide), "--json")
    assert code == 3 and len(err.strip().splitlines()) == 1
    d = json.loads(out)
    assert d["ok"] is False and d["reason"] == "out_of_reach" and d["tried"]
    assert "40 mm" in err and "tried the thesis's pinch goals by IK from rest" in err
    assert "the least-squares grasp-pose search" in err


def test_a_servo_range_narrower_than_the_plan_needs_is_refused_before_moving(capsys,
                                                                            tmp_path):
    # servo 1 (joint 0 head) turns only ±13°: the planner must respect that, not leave it
    # to the bus to clip the goals silently
    text = (Path(__file__).resolve().parents[1] / "trunkbot" / "data" / "trunk.yaml").read_text()
    old = "  - {joint:  0, role: head,  id:  1, model: XM540-W270}"
    assert old in text
    tight = tmp_path / "tight.yaml"
    tight.write_text(text.replace(old, old[:-1] + ", min_ticks: 1900, max_ticks: 2200}"))
    code, _out, err = run(capsys, "plan", "nut", "--scene", "table", "--config", str(tight),
                          "--load-check", "off")
    assert code == 3, err
    code, _out, _err = run(capsys, "plan", "nut", "--scene", "table", "--load-check", "off")
    assert code == 0  # the same plan with the servo's full range


@pytest.mark.parametrize(("argv", "says"), [
    # another solver failed: the next step is the default one, not where the trunk reaches
    (("nut", "--at", "0.80", "0.10", "-0.14", "--method", "thesis"),
     "try --method dls (this used --method thesis)"),
    # with --at the table is the food's own: moving its edge is not something a user can do
    (("nut", "--at", "0", "0", "-0.3"), "give a position with x beyond"),
    # a wrap's reach is shorter than the trunk's
    (("apple", "--at", "2", "0", "0"), "wrapped food within about 0.64 m of P0"),
    (("nut", "--scene", "/etc/passwd"), "not a trunkbot scene file"),
])
def test_refusals_name_a_next_step_that_applies(capsys, argv, says):
    code, _out, err = run(capsys, "plan", *argv, "--load-check", "off")
    assert code in (2, 3)
    assert says in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", ["nut", "banana", "carrot", "apple", "cabbage"])
def test_every_table_food_plans_with_the_default_load_check(capsys, kind):
    # the shipped trunk is sized to hold itself: with the default (refusing) load check every
    # food of the table scene plans, each servo at most mass.max_load_fraction (80 %) loaded
    code, out, err = run(capsys, "plan", kind, "--scene", "table", "--json")
    assert code == 0, err
    res = json.loads(out)
    assert res["ok"] and res["worst_load_margin"] <= 0.8
