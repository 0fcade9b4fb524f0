"""Bad files an audit got through (issue 11, finding 5), each refused in one line with the file
and key path, a non-zero exit and no traceback — through the command line where a flag takes
the file, through the loader otherwise."""

from __future__ import annotations

import os
import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from _helpers import deadline

from trunkbot.behaviors.foods import load_foods, load_scene
from trunkbot.cli import main
from trunkbot.config import load_config
from trunkbot.errors import ConfigError
from trunkbot.motion.keyframes import load_keyframes
from trunkbot.motion.motion_file import MAX_DURATION_S, read_motion

REPO = Path(__file__).resolve().parents[1]
TRUNK = (REPO / "trunkbot" / "data" / "trunk.yaml").read_text()


def refused(capsys: pytest.CaptureFixture[str], *argv: str, code: int = 2) -> str:
    """Run the CLI in-process: it must exit ``code`` with one error line on stderr."""
    assert main(list(argv)) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def loader_refuses(load, path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load(path)
    text = str(info.value)
    assert "\n" not in text and text.startswith(str(path))
    return text


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- trunk config


@pytest.mark.parametrize("value", ["1e308", "1.0e+308", "2.0"])
def test_a_huge_root_radius_is_refused_before_planning(tmp_path, capsys, value):
    cfg = write(tmp_path, "big.yaml", TRUNK.replace("root_radius_m: 0.16",
                                                    f"root_radius_m: {value}"))
    for argv in (("reach", "0.3", "0", "-0.5"), ("plan", "nut", "--scene", "table")):
        line = refused(capsys, *argv, "--config", str(cfg))
        assert f"{cfg}: geometry.root_radius_m: must be <= 1, got" in line


def test_a_mouth_out_of_the_trunks_reach_in_a_config_is_refused(tmp_path, capsys):
    cfg = write(tmp_path, "m.yaml", TRUNK.replace("mouth_m: [-0.06, 0.0, -0.26]",
                                                  "mouth_m: [3.0, 0.0, 0.0]"))
    line = refused(capsys, "reach", "0.3", "0", "-0.5", "--config", str(cfg))
    assert f"{cfg}: mouth_m: 3 m from the base, but the trunk is 0.828 m long" in line
    # just out of reach: the config loads (a test rig), a feed's scene is refused
    near = write(tmp_path, "n.yaml", TRUNK.replace("mouth_m: [-0.06, 0.0, -0.26]",
                                                   "mouth_m: [-0.9, 0.0, 0.0]"))
    assert load_config(near).mouth_m[0] == -0.9
    line = refused(capsys, "plan", "nut", "--scene", "table", "--config", str(near))
    assert f"{near}: mouth_m: 0.9 m from the trunk's base, but thesis-trunk is 0.828 m" in line


def test_a_duplicate_servo_id_names_both(tmp_path, capsys):
    cfg = write(tmp_path, "d.yaml", TRUNK.replace("role: pitch, id:  8,", "role: pitch, id:  7,"))
    line = refused(capsys, "reach", "0.3", "0", "-0.5", "--config", str(cfg))
    assert line.endswith(f"{cfg}: servos[7].id: 7 is used twice (also servos[6])")


def with_calibration(tmp_path: Path, calibration: str) -> Path:
    return write(tmp_path, "trunk.yaml", TRUNK + f"\ncalibration: {calibration}\n")


def test_a_calibration_listing_one_id_twice_is_refused(tmp_path, capsys):
    write(tmp_path, "calib.yaml", "trunk: thesis-trunk\nservos:\n"
          "  - {id: 3, joint: 1, role: head, offset_ticks: 12}\n"
          "  - {id: 4, joint: 1, role: pitch, offset_ticks: 0}\n"
          "  - {id: 3, joint: 1, role: head, offset_ticks: -40}\n")
    cfg = with_calibration(tmp_path, "calib.yaml")
    line = refused(capsys, "reach", "0.3", "0", "-0.5", "--config", str(cfg))
    assert f"{tmp_path / 'calib.yaml'}: servos[2].id: servo 3 is listed twice (also " \
           f"servos[0])" in line


def test_a_calibration_file_that_is_a_fifo_is_refused_not_waited_on(tmp_path, capsys):
    os.mkfifo(tmp_path / "calib.yaml")
    cfg = with_calibration(tmp_path, "calib.yaml")
    with deadline(10):
        line = refused(capsys, "reach", "0.3", "0", "-0.5", "--config", str(cfg))
    assert "calib.yaml: is not a regular file" in line


# --------------------------------------------------------------------------- scenes


@pytest.mark.parametrize(("mouth", "words"), [
    ("[100, 0, 0]", "mouth_m[0]: must be <= 10, got 100"),
    ("[1.5, 0, 0]", "mouth_m: 1.5 m from the trunk's base, but thesis-trunk is 0.828 m long"),
])
def test_a_scene_mouth_no_plan_can_reach_is_refused(tmp_path, capsys, mouth, words):
    table = (REPO / "trunkbot" / "data" / "scenes" / "table.yaml").read_text()
    scene = write(tmp_path, "far.yaml", table + f"mouth_m: {mouth}\n")
    line = refused(capsys, "plan", "nut", "--scene", str(scene))
    assert f"{scene}: {words}" in line


# --------------------------------------------------------------------------- foods


FOODS = (REPO / "trunkbot" / "data" / "foods.yaml").read_text()


@pytest.mark.parametrize(("text", "words"), [
    ("[[1, 2]]", "not a trunkbot foods file: expected a YAML mapping with the keys defaults, "
                 "foods, got a list of 1"),
    ("foods: {}\n", "foods: must not be empty"),
    ("foods:\n", "foods: expected a mapping, got nothing"),
    ("foods: [[1, 2]]\n", "foods: expected a mapping, got a list of 1"),
    (FOODS.replace("mass_kg: 0.005", "mass_kg: -0.005"),
     "foods.nut.mass_kg: must be >= 0, got -0.005"),
    (FOODS.replace("approach_m: 0.10", "approach_m: -0.10"),
     "defaults.approach_m: must be >= 0, got -0.1"),
    (FOODS.replace("grasp: wrap", "grasp: [wrap]"), "foods.apple.grasp: a list of 1 is not one "
                                                    "of pinch, wrap"),
    (FOODS.replace("radius_m: 0.012", "radius_m: 12"), "foods.nut.radius_m: must be <= 0.3"),
    (FOODS + "  7: {radius_m: 0.01, grasp: pinch, sequence: pinch_small}\n",
     "foods: 7 is not a name (names are text)"),
    (FOODS.replace("lift_m:", "lift:"), "defaults.lift: unknown key (allowed here: "
                                        "approach_m, lift_m, wrap_gap_m, squeeze_m)"),
])
def test_bad_foods_files(tmp_path, text, words):
    assert words in loader_refuses(load_foods, write(tmp_path, "foods.yaml", text))


def test_a_key_with_a_line_break_is_named_on_one_line(tmp_path):
    # found by the fuzz test: the key's own line break split the error in two
    path = write(tmp_path, "foods.yaml", 'defaults: {"lift\\nm": 0.1}\nfoods: {}\n')
    message = loader_refuses(load_foods, path)
    assert "\n" not in message and "lift\\nm" in message and "unknown key" in message


# --------------------------------------------------------------------------- keyframes


KEYS = (REPO / "trunkbot" / "data" / "keyframes" / "thesis.yaml").read_text()


@pytest.mark.parametrize(("text", "words"), [
    ("shapes: [a, b]\n", "shapes: expected a mapping, got a list of 2"),
    (KEYS + "\nsequences: [1]\n", "key 'sequences' is given twice"),
    ("shapes: {rest: {}}\nsequences: [1]\n", "sequences: expected a mapping, got a list of 1"),
    ("shapes: {rest: {}}\nsequences: {x: {to_mouth: [1], to_rest: [rest]}}\n",
     "sequences.x.to_mouth[0]: expected text, got 1"),
    ("shapes: {rest: {head: {total_deg: 1e9}}}\n",
     "shapes.rest.head.total_deg: must be <= 3600, got 1e+09"),
    ("shapes: {rest: {head: {profile: [[0, 1], [1]]}}}\n",
     "shapes.rest.head.profile[1]: expected [s, weight]"),
    ("shapes: {}\n", "shapes: must not be empty"),
])
def test_bad_keyframe_files(tmp_path, text, words):
    assert words in loader_refuses(load_keyframes, write(tmp_path, "keys.yaml", text))


# --------------------------------------------------------------------------- YAML itself


def test_an_alias_bomb_is_refused_without_walking_it(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    p = write(tmp_path, "bomb.yaml", "\n".join(lines) + "\n")  # 10^9 values when expanded
    tracemalloc.start()
    try:
        with deadline(20):
            assert "more than 200000 values" in loader_refuses(load_scene, p)
        assert tracemalloc.get_traced_memory()[1] < 100e6
    finally:
        tracemalloc.stop()


def test_deep_nesting_and_big_yaml_are_refused(tmp_path):
    deep = write(tmp_path, "deep.yaml", "a: " + "[" * 5000 + "]" * 5000 + "\n")
    assert "nested too deeply" in loader_refuses(load_foods, deep)
    big = write(tmp_path, "big.yaml", "# " + "x" * (2 * 1024 * 1024) + "\n")
    assert "too big for a foods file" in loader_refuses(load_foods, big)


def test_yaml_1_2_exponents_are_numbers(tmp_path):
    cfg = write(tmp_path, "t.yaml", TRUNK.replace("root_radius_m: 0.16", "root_radius_m: 16e-2"))
    assert load_config(cfg).radii_m[0] == pytest.approx(0.16)


# --------------------------------------------------------------------------- motion files


HEAD = ["# trunkbot motion v1", '# {"joints": 1}', "t_s,j0_head_deg,j0_pitch_deg"]


def motion(tmp_path: Path, lines: list[str], end: str = "\n", name: str = "m.csv") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(lines) + end)
    return p


def test_units_that_are_not_a_mapping_are_one_line_on_the_cli(tmp_path, capsys):
    p = motion(tmp_path, ["# trunkbot motion v1", '# {"joints": 20, "units": [1, 2]}'])
    line = refused(capsys, "replay", str(p), "--dry-run")
    assert line.endswith(f"{p}: line 2: units: expected a mapping, got a list of 2")
    p = motion(tmp_path, ["# trunkbot motion v1", '# {"joints": 1, "units": {"angles": "rad"}}',
                          *HEAD[2:], "0,0,0"])
    assert "line 2: units.angles: 'rad' is not read: a motion file is in deg" in \
        loader_refuses(read_motion, p)


def test_a_billion_joints_are_refused_before_anything_is_allocated(tmp_path, capsys):
    p = motion(tmp_path, ["# trunkbot motion v1", '# {"joints": 1000000000}', "t_s", "0"])
    line = refused(capsys, "replay", str(p), "--dry-run")
    assert line.endswith(f"{p}: line 2: joints: must be <= 100, got 1000000000")
    tracemalloc.start()
    try:
        loader_refuses(read_motion, p)
        assert tracemalloc.get_traced_memory()[1] < 10e6  # it grew to 5 GB
    finally:
        tracemalloc.stop()


def test_times_scaled_a_million_are_refused_not_played_for_days(tmp_path, capsys):
    plan = tmp_path / "nut.csv"
    assert main(["plan", "nut", "--scene", "table", "--load-check", "off", "--out",
                 str(plan)]) == 0
    capsys.readouterr()
    lines = plan.read_text().splitlines()
    scaled = lines[:3]
    for row in lines[3:]:
        t, rest = row.split(",", 1)
        scaled.append(f"{float(t) * 1e6:.6f},{rest}")
    p = motion(tmp_path, scaled, name="slow.csv")
    line = refused(capsys, "replay", str(p), "--dry-run")
    assert re.search(rf"slow\.csv: line \d+, column 1 \(t_s\): time [0-9.e+]+ s: a motion lasts "
                     rf"at most {MAX_DURATION_S:g} s", line)


def test_a_complete_last_row_without_a_newline_is_kept(tmp_path):
    meta, traj = read_motion(motion(tmp_path, [*HEAD, "0,1,2", "0.1,3,4"], end=""))
    assert not meta.truncated and traj.times.tolist() == [0.0, 0.1]
    assert np.allclose(np.degrees(traj.angles[-1]), [[3, 4]])


def test_a_one_row_file_without_a_newline_is_accepted(tmp_path):
    meta, traj = read_motion(motion(tmp_path, [*HEAD, "0,1.5,-2"], end=""))
    assert not meta.truncated and traj.times.tolist() == [0.0]
    assert np.allclose(np.degrees(traj.angles[0]), [[1.5, -2]])


@pytest.mark.parametrize("cut", ["0.2,57.295779", "0.2,57.295779,-1", "0.2,57.295779,-12.3"])
def test_a_row_cut_short_by_an_interrupted_write_is_dropped(tmp_path, cut):
    rows = ["0.000000000,0.000000,0.000000", "0.100000000,1.000000,-1.000000"]
    meta, traj = read_motion(motion(tmp_path, [*HEAD, *rows, cut], end=""))
    assert meta.truncated and traj.times.tolist() == [0.0, 0.1]


def test_a_complete_last_row_with_a_bad_value_is_still_an_error(tmp_path):
    p = motion(tmp_path, [*HEAD, "0,1,2", "0.1,3,x"], end="")
    assert "line 5, column 3 (j0_pitch_deg): 'x' is not a number" in loader_refuses(
        read_motion, p)


def test_too_many_rows_are_refused_before_they_are_parsed(tmp_path, monkeypatch):
    from trunkbot.motion import motion_file

    monkeypatch.setattr(motion_file, "MAX_ROWS", 10)
    p = motion(tmp_path, [*HEAD, *(f"{k / 10},0,0" for k in range(20))])
    assert "more than 10 rows" in loader_refuses(read_motion, p)
    monkeypatch.setattr(motion_file, "MAX_VALUES", 29)
    p = motion(tmp_path, [*HEAD, *(f"{k / 10},0,0" for k in range(10))], name="v.csv")
    assert "10 rows of 3 values is more than 29 values" in loader_refuses(read_motion, p)


# --------------------------------------------------------------------------- the seam keys


GRIPPER = {"id": 41, "model": "XL330-M288-T", "open_deg": 60, "closed_deg": -10,
           "goal_current_ma": 300}


def test_planning_head_and_gripper_keys_are_read():
    import yaml

    from trunkbot.config import parse_config

    base = {k: v for k, v in yaml.safe_load(TRUNK).items()
            if k not in ("gripper", "head", "planning")}  # the shipped trunk has them
    cfg = parse_config({**base, "gripper": GRIPPER, "planning": {"clearance_m": 0.02},
                        "head": {"spheres": [{"center_m": [-0.1, 0, -0.1], "radius_m": 0.1}]}},
                       "t.yaml")
    assert cfg.gripper.model == "XL330-M288" and cfg.gripper.id == 41  # the canonical name
    assert cfg.planning.clearance_m == 0.02
    assert cfg.head[0].center_m.tolist() == [-0.1, 0, -0.1] and cfg.head[0].radius_m == 0.1
    plain = parse_config(base, "t.yaml")
    assert plain.gripper is None and plain.head == () and plain.planning.clearance_m == 0.010


@pytest.mark.parametrize(("key", "value", "words"), [
    ("gripper", {**GRIPPER, "id": 3}, "gripper.id: 3 is also joint 1's head servo"),
    ("gripper", {**GRIPPER, "model": "XL430-W250"}, "gripper.model: XL430-W250 has no current"),
    ("gripper", {**GRIPPER, "goal_current_ma": 1e5}, "gripper.goal_current_ma: must be <= 1750"),
    ("gripper", {**GRIPPER, "closed_deg": 60}, "gripper: open_deg and closed_deg are the same"),
    ("planning", {"clearance_m": 1.0}, "planning.clearance_m: must be <= 0.1, got 1"),
    ("head", {"spheres": [{"center_m": [0, 0], "radius_m": 1}]},
     "head.spheres[0].center_m: expected [x, y, z] in metres, got a list of 2"),
    ("head", {"spheres": [{"center_m": [0, 0, 0], "radius_m": -1}]},
     "head.spheres[0].radius_m: must be > 0, got -1"),
])
def test_bad_planning_head_and_gripper_keys(key, value, words):
    import yaml

    from trunkbot.config import parse_config

    with pytest.raises(ConfigError, match=re.escape(f"t.yaml: {words}")):
        parse_config({**yaml.safe_load(TRUNK), key: value}, "t.yaml")


def test_a_blank_line_before_an_unterminated_last_row_is_still_an_error(tmp_path):
    p = motion(tmp_path, [*HEAD, "0,1,2", "", "0.1,3,4"], end="")
    assert "line 5: empty line" in loader_refuses(read_motion, p)
