"""The trunk configuration: the thesis geometry, and errors that name the file and key path."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from trunkbot.config import load_config, parse_config
from trunkbot.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]


def test_default_trunk_is_the_thesis_trunk():
    cfg = load_config()
    assert cfg.n_joints == 20
    assert len(cfg.radii_m) == 21  # spheres at P0 … P20
    w0 = 0.16
    # THESIS (3.1), (3.2): w_i = w0 (1/5)^(i/20), l_i = w_i / 2 — a few by hand.
    assert cfg.radii_m[0] == pytest.approx(w0)
    assert cfg.radii_m[20] == pytest.approx(w0 / 5)
    assert cfg.radii_m[10] == pytest.approx(w0 / math.sqrt(5))
    assert cfg.lengths_m[0] == pytest.approx(w0 / 2)
    assert cfg.lengths_m[19] == pytest.approx(w0 / 2 * 5 ** (-19 / 20))
    assert math.degrees(cfg.base_tilt_rad) == pytest.approx(25.0)
    # default servo ids: joint i head 2i+1, pitch 2i+2
    assert [(s.joint, s.role, s.id) for s in cfg.servos[:4]] == [
        (0, "head", 1), (0, "pitch", 2), (1, "head", 3), (1, "pitch", 4)]
    assert cfg.servos[-1].id == 40


def test_shipped_configs_load():
    for path in sorted((REPO / "trunkbot" / "data").glob("*.yaml")):
        text = yaml.safe_load(path.read_text())
        if isinstance(text, dict) and "geometry" in text:
            assert load_config(path).n_joints >= 1


def test_built_in_configs_are_reachable_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # from any directory, as after a pip install
    by_name = load_config("prototype8")
    assert by_name.n_joints == 8 and by_name.source == "prototype8.yaml (built-in)"
    assert by_name.fingerprint() == load_config(REPO / "trunkbot" / "data" / "prototype8.yaml"
                                                ).fingerprint()
    # a file of that name in the working directory is the user's, and wins
    (tmp_path / "prototype8").write_text((REPO / "trunkbot" / "data" / "trunk.yaml").read_text())
    assert load_config("prototype8").n_joints == 20
    with pytest.raises(ConfigError, match=r"nosuch: no such file .*built-in configs: .*"
                                          r"prototype8"):
        load_config("nosuch")


def test_explicit_segments_any_joint_count():
    cfg = load_config(REPO / "trunkbot" / "data" / "prototype8.yaml")
    assert cfg.n_joints == 8
    assert cfg.lengths_m[0] == pytest.approx(0.090)
    assert cfg.radii_m[-1] == pytest.approx(0.020)
    assert len(cfg.servos) == 16


def _base() -> dict:
    return yaml.safe_load((REPO / "trunkbot" / "data" / "trunk.yaml").read_text())


def _error(raw: dict) -> str:
    with pytest.raises(ConfigError) as info:
        parse_config(raw, "my.yaml")
    return str(info.value)


def test_unknown_key_is_rejected_with_its_path():
    raw = _base()
    raw["geometry"]["root_radus_m"] = 0.1
    msg = _error(raw)
    assert msg.startswith("my.yaml: geometry.root_radus_m: unknown key")


def test_limit_min_above_max_names_the_joint():
    raw = _base()
    raw["joints"]["limits"] = [{"joint": 1, "head_deg": [-10, 10]},
                               {"joint": 3, "head_deg": [40, 30]}]
    assert _error(raw) == "my.yaml: joints.limits[1].head_deg: min 40 > max 30"


def test_duplicate_servo_id_names_both_entries():
    raw = _base()
    raw["servos"][7]["id"] = 3
    msg = _error(raw)
    assert "servos[7].id: 3 is used twice" in msg and "servos[2]" in msg


def test_joint_without_its_two_servos():
    raw = _base()
    del raw["servos"][5]  # joint 2 pitch
    assert "joint 2 has no pitch servo" in _error(raw)


def test_servo_ticks_outside_range():
    raw = _base()
    raw["servos"][0]["max_ticks"] = 5000
    assert "servos[0].max_ticks: must be <= 4095" in _error(raw)


@pytest.mark.parametrize("bad", [float("nan"), "x", None, True])
def test_bad_numbers(bad):
    raw = _base()
    raw["geometry"]["root_radius_m"] = bad
    assert _error(raw).startswith("my.yaml: geometry.root_radius_m:")


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.yaml: no such file"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: line \d+, column \d+"):
        load_config(bad)


def test_arrays_are_read_only():
    cfg = load_config()
    with pytest.raises(ValueError):
        cfg.lengths_m[0] = 1.0


def test_fingerprint_changes_with_geometry_and_servo_map():
    raw = _base()
    a = parse_config(raw, "a").fingerprint()
    raw["servos"][0]["direction"] = -1
    b = parse_config(raw, "b").fingerprint()
    raw = _base()
    raw["geometry"]["root_radius_m"] = 0.17
    c = parse_config(raw, "c").fingerprint()
    assert len({a, b, c}) == 3
    assert parse_config(_base(), "again").fingerprint() == a


def test_default_config_found_from_any_directory(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [sys.executable, "-c", "import trunkbot; print(trunkbot.load().n_joints)"],
        cwd=tmp_path, capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "20"


def test_limits_are_radians():
    raw = _base()
    raw["joints"]["default_limits"] = {"head_deg": [-30, 45], "pitch_deg": [-10, 10]}
    cfg = parse_config(raw, "r")
    assert np.allclose(cfg.limits_rad[4, 0], np.radians([-30, 45]))
    assert np.allclose(cfg.limits_rad[4, 1], np.radians([-10, 10]))
