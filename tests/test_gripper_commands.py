"""The tip gripper in scan, check, calibrate, record and replay: each command through
``trunkbot.cli.main`` on the emulator's pty, with the default trunk's gripper (id 41,
XL330-M288, Operating Mode 5), and each with the gripper unplugged (not on the bus)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from _helpers import ScriptedPerson

from trunkbot.cli import main
from trunkbot.config import default_config_path, load_config
from trunkbot.motion.motion_file import MotionMeta, read_motion, write_motion
from trunkbot.motion.trajectory import Trajectory
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import RealClock, VirtualClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.ports import open_virtual_bus

pytestmark = pytest.mark.usefixtures("patient_sdk", "quick_thread_switches")

CFG = load_config()
GRIP = CFG.gripper
HOMING_OFFSET = 20  # register address (4 bytes)


def ticks(deg: float) -> int:
    return round(2048 + deg * 4096 / 360)


def degrees(t: float) -> float:
    return (t - 2048) * 360 / 4096


def chain(with_gripper: bool = True, clock=None) -> Chain:
    c = emulated_chain(CFG, clock or VirtualClock())
    if with_gripper:
        return c
    return Chain.from_servo_map([(s.id, s.model) for s in CFG.servos], baud=CFG.bus.baud,
                                clock=clock or VirtualClock())


PATIENT: list[str] = []  # the patient config's path (set by the fixture below)


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> SimpleNamespace:
    """``trunkbot ARGV`` with the patient config (unless ARGV gives one)."""
    extra = [] if "--config" in argv else ["--config", *PATIENT]
    code = main([*argv, *extra])
    out, err = capsys.readouterr()
    return SimpleNamespace(code=code, out=out, err=err)


@pytest.fixture(scope="module", autouse=True)
def patient_config(tmp_path_factory) -> Path:
    """The default trunk with 10 retries, a 2 s Bus Watchdog and a 3 s communication timeout:
    the pty server is a thread that a loaded machine can starve for longer than the SDK waits
    for a reply, or than a cycle may take (what is tested here is the gripper, not the bus)."""
    doc = yaml.safe_load(default_config_path().read_text())
    doc["bus"].update(retries=10, watchdog_ms=2000, comm_timeout_ms=3000)
    path = tmp_path_factory.mktemp("config") / "patient.yaml"
    path.write_text(yaml.safe_dump(doc))
    PATIENT[:] = [str(path)]
    return path


def test_the_default_trunk_has_the_gripper_these_tests_assume() -> None:
    assert GRIP is not None and GRIP.id == 41 and GRIP.model == "XL330-M288"


# ------------------------------------------------------------------ scan


@pytest.mark.parametrize("with_gripper", [True, False])
def test_scan_names_the_gripper_or_says_it_is_missing(with_gripper, capsys) -> None:
    with open_virtual_bus(chain(with_gripper)) as vb:
        r = cli(capsys, "scan", "--port", vb.port, "--json")
    assert r.code == 0, r.err
    out = json.loads(r.out)
    parts = {row["id"]: (row["part"], row["model"]) for row in out["servos"]}
    assert parts[1] == ("joint 0 head", "XM540-W270")
    if with_gripper:
        assert parts[41] == ("gripper", "XL330-M288")
        assert out["missing"] == []
    else:
        assert 41 not in parts
        assert out["missing"] == [{"id": 41, "part": "gripper", "model": "XL330-M288"}]
        assert "41 (gripper)" in r.err


# ------------------------------------------------------------------ check


def test_check_sets_the_grippers_frame_and_says_when_it_differs(capsys) -> None:
    c = chain()
    with open_virtual_bus(c) as vb:
        assert cli(capsys, "check", "--port", vb.port, "--apply").code == 0
        # Dynamixel Wizard left a Homing Offset on the gripper: its angles would be shifted
        assert c.servo(41).write(HOMING_OFFSET, (300).to_bytes(4, "little")) == 0
        r = cli(capsys, "check", "--port", vb.port, "--json")
        assert r.code == 1
        out = json.loads(r.out)
        assert out["gripper"]["settings_differ"] == {"Homing Offset": {"servo": 300,
                                                                       "config": 0}}
        assert any("the gripper" in p and "Homing Offset is 300" in p for p in out["problems"])
        assert cli(capsys, "check", "--port", vb.port, "--apply").code == 0
        assert c.servo(41).get("Homing Offset") == 0
        r = cli(capsys, "check", "--port", vb.port, "--json")
    out = json.loads(r.out)
    assert r.code == 0 and out["gripper"]["status"] == "ok", out["problems"]


def test_check_is_not_ready_without_the_gripper(capsys) -> None:
    with open_virtual_bus(chain(with_gripper=False)) as vb:
        assert cli(capsys, "check", "--port", vb.port, "--apply").code == 1
        r = cli(capsys, "check", "--port", vb.port, "--json")
    out = json.loads(r.out)
    assert r.code == 1 and out["gripper"]["status"] == "missing"
    assert any("the gripper" in p and "does not answer" in p for p in out["problems"])


# ------------------------------------------------------------------ calibrate


def test_calibrate_teaches_the_grippers_closed_and_open_angles(tmp_path, monkeypatch,
                                                               capsys) -> None:
    c = chain()
    assert c.servo(41).write(HOMING_OFFSET, (300).to_bytes(4, "little")) == 0
    c.servo(41).write(64, bytes([1]))  # torque on: calibrate must turn it off

    def fingers(deg: float) -> Callable[[], None]:
        def move() -> None:
            assert not c.servo(41).torque_on
            c.push_to(41, ticks(deg))
        return move

    monkeypatch.setattr(sys, "stdin", ScriptedPerson(
        (None, ""), (fingers(-33.0), ""), (fingers(57.0), ""), (None, "y")))
    out = tmp_path / "trunk.calibration.yaml"
    with open_virtual_bus(c) as vb:
        r = cli(capsys, "calibrate", "--port", vb.port, "--out", str(out))
    assert r.code == 0, r.err
    assert "Close the gripper's fingers" in r.err and "Open them fully" in r.err
    assert "servo 41 (the gripper): had Homing Offset 300, now 0" in r.err
    assert "Write these 40 servos and the gripper" in r.err
    written = yaml.safe_load(out.read_text())
    assert written["gripper"] == {"id": 41, "closed_deg": -33.0, "open_deg": 57.0}
    # a config that refers to the file takes the taught angles
    doc = yaml.safe_load(default_config_path().read_text())
    doc["calibration"] = str(out)
    cfg_file = tmp_path / "mytrunk.yaml"
    cfg_file.write_text(yaml.safe_dump(doc))
    taught = load_config(cfg_file).gripper
    assert (taught.closed_deg, taught.open_deg) == (-33.0, 57.0)
    assert taught.goal_current_ma == GRIP.goal_current_ma


def test_calibrate_with_yes_keeps_the_grippers_angles(tmp_path, capsys) -> None:
    out = tmp_path / "c.yaml"
    with open_virtual_bus(chain()) as vb:
        r = cli(capsys, "calibrate", "--port", vb.port, "--out", str(out), "--yes", "--json")
    assert r.code == 0, r.err
    report = json.loads(r.out)
    assert report["gripper"]["id"] == 41 and report["gripper"]["taught"] is False
    assert "gripper" not in yaml.safe_load(out.read_text())
    assert "the gripper): its open and closed angles stay as configured" in r.err
    assert "--yes skips the prompts that teach them" in r.err


def test_calibrate_when_stdin_ends_before_the_gripper_is_taught(tmp_path, monkeypatch,
                                                                capsys) -> None:
    monkeypatch.setattr(sys, "stdin", ScriptedPerson((None, "")))  # straight, then EOF
    out = tmp_path / "c.yaml"
    with open_virtual_bus(chain()) as vb:
        r = cli(capsys, "calibrate", "--port", vb.port, "--out", str(out))
    assert r.code == 1 and not out.exists()  # the write prompt got no "y" either
    assert "nothing written" in r.err
    assert "stdin ended before they were taught" in r.err
    assert "--yes" not in r.err  # the person did not give it


def test_calibrate_refuses_without_the_gripper(tmp_path, capsys) -> None:
    out = tmp_path / "c.yaml"
    c = chain(with_gripper=False)
    with open_virtual_bus(c) as vb:
        r = cli(capsys, "calibrate", "--port", vb.port, "--out", str(out), "--yes")
    assert r.code == 4 and not out.exists()
    assert "the gripper (servo 41, XL330-M288) does not answer" in r.err
    assert "Traceback" not in r.err


# ------------------------------------------------------------------ record


def test_record_writes_the_grippers_horn_angle(tmp_path, capsys) -> None:
    c = chain()
    assert c.servo(41).write(HOMING_OFFSET, (300).to_bytes(4, "little")) == 0
    c.push_to(41, ticks(20.0))  # the hand opened the fingers to 20°
    path = tmp_path / "taught.csv"
    with open_virtual_bus(c) as vb:
        r = cli(capsys, "record", str(path), "--port", vb.port, "--duration", "0.3",
                "--json")
    assert r.code == 0, r.err
    _, traj = read_motion(path)
    assert traj.gripper is not None
    assert math.degrees(traj.gripper[0]) == pytest.approx(20.0, abs=0.1)
    assert not c.servo(41).torque_on


def test_record_refuses_without_the_gripper(tmp_path, capsys) -> None:
    path = tmp_path / "taught.csv"
    with open_virtual_bus(chain(with_gripper=False)) as vb:
        r = cli(capsys, "record", str(path), "--port", vb.port, "--duration", "0.3")
    assert r.code == 4 and not path.exists()
    assert "the gripper (servo 41, XL330-M288) does not answer" in r.err


# ------------------------------------------------------------------ replay


@pytest.fixture
def closing_file(tmp_path, patient_config) -> Path:
    """2 s of the straight trunk while the gripper closes from 0° to closed_deg."""
    cfg = load_config(patient_config)
    t = np.linspace(0.0, 2.0, 201)
    s = np.clip(t / 1.0, 0.0, 1.0)
    grip = math.radians(GRIP.closed_deg) * (3 * s**2 - 2 * s**3)
    traj = Trajectory(t, np.zeros((t.size, cfg.n_joints, 2)), (), grip)
    return write_motion(tmp_path / "close.csv",
                        MotionMeta.for_trunk(cfg, "test", rate_hz=cfg.bus.rate_hz), traj)


def test_replay_drives_the_gripper_in_current_based_position_mode(closing_file, patient_config
                                                                  ) -> None:
    c = chain(clock=RealClock())
    assert c.servo(41).write(HOMING_OFFSET, (300).to_bytes(4, "little")) == 0
    with open_virtual_bus(c) as vb:  # the command in its own process, as a user runs it
        r = subprocess.run([sys.executable, "-m", "trunkbot", "replay", str(closing_file),
                            "--config", str(patient_config), "--port", vb.port,
                            "--no-progress", "--json"], capture_output=True, text=True,
                           timeout=300)
    assert r.returncode == 0, r.stderr
    grip = c.servo(41)
    assert grip.get("Operating Mode") == 5
    assert grip.get("Goal Current") == round(GRIP.goal_current_ma)  # XL330: 1 mA per unit
    assert grip.get("Homing Offset") == 0
    assert degrees(grip.get("Goal Position")) == pytest.approx(GRIP.closed_deg, abs=0.1)


def test_replay_refuses_before_torque_without_the_gripper(closing_file, patient_config,
                                                         capsys) -> None:
    c = chain(with_gripper=False, clock=RealClock())
    with open_virtual_bus(c) as vb:
        r = cli(capsys, "replay", str(closing_file), "--port", vb.port, "--no-progress")
    assert r.code == 4
    assert "the gripper (servo 41, XL330-M288) does not answer" in r.err
    assert not any(s.torque_on for s in c.servos)  # it refused before anything took torque
