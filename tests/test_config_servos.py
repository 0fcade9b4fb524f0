"""Servo map, bus keys and calibration files: every error names the file and the key path."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from trunkbot.config import default_config_path, load_config, parse_config
from trunkbot.errors import ConfigError

BASE = yaml.safe_load(default_config_path().read_text())


def raw() -> dict:
    return copy.deepcopy(BASE)


def error_of(doc: dict, source: str = "trunk.yaml") -> str:
    with pytest.raises(ConfigError) as info:
        parse_config(doc, source)
    return str(info.value)


def test_duplicate_id_names_the_key_path() -> None:
    doc = raw()
    doc["servos"][11]["id"] = 1
    assert error_of(doc) == "trunk.yaml: servos[11].id: 1 is used twice (also servos[0])"


def test_unknown_model_names_the_key_path_and_the_known_models() -> None:
    doc = raw()
    doc["servos"][4]["model"] = "MX-28"
    msg = error_of(doc)
    assert msg.startswith("trunk.yaml: servos[4].model: unknown model 'MX-28'")
    assert "XL430-W250" in msg and "XM430-W350" in msg


def test_unknown_model_in_servo_defaults() -> None:
    doc = raw()
    del doc["servos"]
    doc["servo_defaults"] = {"model": "AX-12"}
    assert "trunk.yaml: servo_defaults.model: unknown model 'AX-12'" in error_of(doc)


@pytest.mark.parametrize(("key", "value", "expected"), [
    ("min_ticks", -1, "servos[3].min_ticks: must be >= 0, got -1"),
    ("max_ticks", 4096, "servos[3].max_ticks: must be <= 4095, got 4096"),
    ("min_ticks", 3000, "servos[3]: min_ticks 3000 >= max_ticks 2000"),
])
def test_limits_outside_0_4095_or_crossed(key: str, value: int, expected: str) -> None:
    doc = raw()
    doc["servos"][3]["max_ticks"] = 2000
    doc["servos"][3][key] = value
    assert expected in error_of(doc)


def test_joint_without_its_pitch_servo() -> None:
    doc = raw()
    del doc["servos"][9]  # joint 4 pitch
    assert error_of(doc) == ("trunk.yaml: servos: joint 4 has no pitch servo: every joint "
                             "needs two (head and pitch)")


def test_joint_with_two_head_servos() -> None:
    doc = raw()
    doc["servos"][1]["role"] = "head"  # joint 0 now has two heads (and no pitch)
    assert "servos[1]: joint 0 has two head servos (also servos[0])" in error_of(doc)


def test_bad_direction() -> None:
    doc = raw()
    doc["servos"][0]["direction"] = 0
    assert "servos[0].direction: must be 1 or -1, got 0" in error_of(doc)


# ------------------------------------------------------------------ bus keys


def test_bus_defaults() -> None:
    bus = load_config().bus
    # the shipped trunk arms a 200 ms Bus Watchdog; the rest are the schema's defaults
    assert (bus.watchdog_ms, bus.on_hardware_error, bus.on_close, bus.retries) == (
        200, "stop", "hold", 2)


@pytest.mark.parametrize(("key", "value", "expected"), [
    ("watchdog_ms", 30, "bus.watchdog_ms: 30 is not a multiple of 20 ms"),
    ("on_hardware_error", "ignore", "bus.on_hardware_error: 'ignore' is not one of stop, reboot"),
    ("on_close", "drop", "bus.on_close: 'drop' is not one of hold, torque_off"),
    ("retries", 11, "bus.retries: must be <= 10"),
    ("profile_velocity", -1, "bus.profile_velocity: must be >= 0"),
    ("health_rate_hz", 500, "bus.health_rate_hz: must be <= 100"),
    ("baud", 4_500_001, "bus.baud: 4500001 is not a Dynamixel X baud rate"),
    ("comm_timeout_ms", 15, "bus.comm_timeout_ms: must be >= 20"),  # two cycles at 100 Hz
])
def test_bus_key_errors(key: str, value: object, expected: str) -> None:
    doc = raw()
    doc["bus"][key] = value
    assert expected in error_of(doc)


# ------------------------------------------------------------------ calibration files


def write_trunk(tmp_path: Path, calibration: str, body: str) -> Path:
    doc = raw()
    doc["calibration"] = calibration
    (tmp_path / "calib").mkdir(exist_ok=True)
    (tmp_path / "calib" / "c.yaml").write_text(body)
    path = tmp_path / "trunk.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_calibration_offsets_and_ranges_are_applied(tmp_path: Path) -> None:
    path = write_trunk(tmp_path, "calib/c.yaml", (
        "trunk: thesis-trunk\nservos:\n"
        "  - {id: 1, joint: 0, role: head, offset_ticks: 12}\n"
        "  - {id: 4, offset_ticks: -31, min_ticks: 1200, max_ticks: 2900}\n"))
    cfg = load_config(path)
    assert cfg.calibration == str(tmp_path / "calib" / "c.yaml")
    s = {x.id: x for x in cfg.servos}
    assert (s[1].offset_ticks, s[1].min_ticks, s[1].max_ticks) == (12, 0, 4095)
    assert (s[4].offset_ticks, s[4].min_ticks, s[4].max_ticks) == (-31, 1200, 2900)
    assert s[2].offset_ticks == 0  # not in the file: unchanged
    assert [x.id for x in cfg.servos] == list(range(1, 41))  # order kept


def test_calibration_with_an_unknown_id(tmp_path: Path) -> None:
    path = write_trunk(tmp_path, "calib/c.yaml", "servos:\n  - {id: 77, offset_ticks: 3}\n")
    with pytest.raises(ConfigError, match=r"c\.yaml: servos\[0\]\.id: servo 77 is not in"):
        load_config(path)


def test_calibration_made_for_another_servo_map(tmp_path: Path) -> None:
    path = write_trunk(tmp_path, "calib/c.yaml",
                       "servos:\n  - {id: 3, joint: 5, role: head, offset_ticks: 3}\n")
    with pytest.raises(ConfigError, match=r"servo 3 is joint 1 head .* not joint 5 head"):
        load_config(path)


def test_calibration_file_missing_says_what_to_run(tmp_path: Path) -> None:
    path = write_trunk(tmp_path, "nowhere.yaml", "servos: []\n")
    with pytest.raises(ConfigError, match=r"nowhere\.yaml: no such calibration file .*"
                                          r"trunkbot calibrate"):
        load_config(path)


def test_calibration_offset_out_of_range(tmp_path: Path) -> None:
    path = write_trunk(tmp_path, "calib/c.yaml", "servos:\n  - {id: 3, offset_ticks: 5000}\n")
    with pytest.raises(ConfigError, match=r"servos\[0\]\.offset_ticks: must be <= 4095, got 5000"):
        load_config(path)


def test_a_servos_own_tick_range_narrows_the_joint_limits_the_planner_sees(tmp_path: Path
                                                                            ) -> None:
    # servo 1 (joint 0 head) may turn only 1900..2200; servo 4 (joint 1 pitch) runs reversed
    path = write_trunk(tmp_path, "calib/c.yaml", (
        "trunk: thesis-trunk\nservos:\n"
        "  - {id: 1, offset_ticks: 0, min_ticks: 1900, max_ticks: 2200}\n"
        "  - {id: 4, offset_ticks: 0, min_ticks: 2000, max_ticks: 4095}\n"))
    doc = yaml.safe_load(path.read_text())
    doc["servos"][3]["direction"] = -1
    path.write_text(yaml.safe_dump(doc))
    cfg = load_config(path)
    tick = 2 * math.pi / 4096
    np.testing.assert_allclose(cfg.limits_rad[0, 0], [-148 * tick, 152 * tick])
    # reversed: ticks 2000..4095 are angles -(4095-2048)..+48 ticks; the joint's -60° wins
    np.testing.assert_allclose(cfg.limits_rad[1, 1], [math.radians(-60), 48 * tick])
    assert cfg.limits_rad[2, 0, 1] == math.radians(60)  # untouched servos keep their limits
