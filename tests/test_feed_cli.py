"""`trunkbot feed` end to end: the command line, the planner, the controller, the real SDK, the
emulated chain on a pseudo-terminal, and the kinematic simulator watching what the servos did.
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from trunkbot.motion.motion_file import read_motion

REPO = Path(__file__).resolve().parents[1]
KINDS = ("nut", "banana", "carrot", "apple", "cabbage")
SCENES = ("table", "table-mirrored")  # every kind once on each side of the midline


def feed(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "trunkbot", "feed", *args, "--dry-run",
                           "--json", "--no-progress"], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def feeds() -> dict[tuple[str, str], subprocess.CompletedProcess]:
    cases = [(k, s) for s in SCENES for k in KINDS]
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = pool.map(lambda c: feed(c[0], "--scene", c[1]), cases)
        return dict(zip(cases, runs, strict=True))


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("kind", KINDS)
def test_every_food_on_both_sides_is_grasped_and_reaches_the_mouth(feeds, kind, scene):
    res = feeds[(kind, scene)]
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)  # exactly one JSON object on stdout
    ex = out["executed"]
    assert out["ok"] and ex["completed"] and ex["stopped"] is None
    assert ex["grasped"], ex
    assert ex["reached_mouth"], ex
    assert ex["table_contact"] is None and ex["through_food"] is None
    assert ex["limit_violations"] == 0 and ex["speed_clamps"] == 0
    # in virtual time a cycle misses its deadline only when a reply had to be fetched again
    # (a loaded machine can make the SDK's wall-clock packet timeout expire)
    assert ex["loop"]["missed"] <= ex["bus"]["retries"]
    expected_grasp = "wrap" if kind in ("apple", "cabbage") else "pinch"
    assert out["grasp"] == expected_grasp
    assert out["side"] == ("left" if out["food_m"][1] > 0 else "right")
    assert "Traceback" not in res.stderr


def test_sides_mirror(feeds):
    for kind in KINDS:
        a = json.loads(feeds[(kind, "table")].stdout)
        b = json.loads(feeds[(kind, "table-mirrored")].stdout)
        assert {a["side"], b["side"]} == {"left", "right"}


def test_feed_renders_and_records_what_the_servos_did(tmp_path):
    gif, rec = tmp_path / "nut.gif", tmp_path / "nut.csv"
    res = feed("nut", "--scene", "table", "--render", str(gif), "--record", str(rec))
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    meta, did = read_motion(rec)
    assert meta.source == "feed nut"
    # the recording is the executed run: ease-in (if any), then the three scenes
    names = [p.name for p in did.phases]
    assert names[-3:] == ["rest->food", "food->mouth", "mouth->rest"]
    assert did.duration_s == pytest.approx(out["executed"]["duration_s"], abs=0.02)


def test_dropped_replies_mid_run_are_retried(tmp_path):
    res = feed("nut", "--scene", "table", "--fault", "drop-rate:0.02", "--fault", "seed:3")
    assert res.returncode == 0, res.stderr
    ex = json.loads(res.stdout)["executed"]
    assert ex["completed"] and ex["bus"]["retries"] > 0 and ex["reached_mouth"]


def test_an_unplugged_servo_stops_the_run_naming_it():
    res = feed("nut", "--scene", "table", "--fault", "unplug:7@3")
    assert res.returncode == 5
    ex = json.loads(res.stdout)["executed"]
    assert not ex["completed"]
    assert "servo 7 (joint 3 head)" in ex["stopped"]
    assert "servo 7 (joint 3 head)" in res.stderr and "Traceback" not in res.stderr


def test_food_out_of_reach_is_refused_before_anything_moves():
    res = feed("nut", "--at", "0.9", "0", "-0.5")
    assert res.returncode == 3
    assert "out of reach" in res.stderr and "reachable" in res.stderr
    assert json.loads(res.stdout)["ok"] is False


def test_a_servo_rebooted_by_the_reboot_policy_is_reported(tmp_path):
    # bus.on_hardware_error: reboot recovers the run, but an overheated servo must be heard of
    text = (REPO / "trunkbot" / "data" / "trunk.yaml").read_text()
    assert "\nbus:\n" in text
    cfg = tmp_path / "reboot.yaml"
    cfg.write_text(text.replace("\nbus:\n", "\nbus:\n  on_hardware_error: reboot\n", 1))
    res = feed("apple", "--scene", "table", "--config", str(cfg), "--fault", "overheat:9@3.0")
    assert res.returncode == 0, res.stderr
    ex = json.loads(res.stdout)["executed"]
    assert ex["completed"] and ex["bus"]["reboots"] == 1
    said = [w for w in ex["warnings"] if w.startswith("servo 9 (joint 4 head)")]
    assert said and "Overheating Error latched; rebooted" in said[0]
    assert "trunkbot: warning: servo 9 (joint 4 head): Overheating Error" in res.stderr


def test_the_stall_threshold_comes_from_the_config(tmp_path):
    # motion_limits.tracking_error_deg: a user with a springy trunk may need more, a careful
    # one less; here so little that the normal lag of the servos counts as a stall
    cfg = tmp_path / "strict.yaml"
    doc = yaml.safe_load((REPO / "trunkbot" / "data" / "trunk.yaml").read_text())
    doc.setdefault("motion_limits", {}).update(tracking_error_deg=0.01, tracking_window_s=0.05)
    cfg.write_text(yaml.safe_dump(doc))
    res = feed("nut", "--scene", "table", "--config", str(cfg))
    assert res.returncode == 5, res.stderr
    assert "tracking error" in json.loads(res.stdout)["executed"]["stopped"]
