"""Teach by hand and play back, end to end through the command line and the real SDK.

The emulated chain is served on a pseudo-terminal from this test process; the `trunkbot`
command runs as a subprocess and opens the pty path like a USB adapter.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import trunkbot
from trunkbot.hardware.joint_map import JointMap
from trunkbot.motion.motion_file import read_motion
from trunkbot.sim.clock import RealClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.ports import open_virtual_bus

REPO = Path(__file__).resolve().parents[1]
CFG = trunkbot.load().config
N = CFG.n_joints


def trunkbot_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "trunkbot", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


def start_cli(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "trunkbot", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)


def hand_pose(s: float) -> np.ndarray:
    """Where the scripted hand holds the trunk at s in [0, 1]: a gentle curl."""
    q = np.zeros((N, 2))
    q[:, 0] = math.radians(30) * s * np.linspace(0.2, 1.0, N)
    q[:, 1] = math.radians(-10) * s
    return q


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A 2 s recording made by moving the emulated servos by hand, ended with Ctrl-C."""
    path = tmp_path_factory.mktemp("rec") / "taught.csv"
    chain = emulated_chain(CFG, RealClock())
    # a Homing Offset left by Dynamixel Wizard must not shift what is recorded (record sets
    # it to 0, as every motion does, so the file is in the config's frame)
    assert chain.servo(1).write(20, (300).to_bytes(4, "little")) == 0  # reads 2348 now
    jm = JointMap.from_config(CFG)
    with open_virtual_bus(chain) as vbus:
        proc = start_cli("record", str(path), "--port", vbus.port, "--rate", "50")
        # wait until the recorder has turned torque off and started writing
        deadline = time.monotonic() + 20
        while not (path.exists() and path.read_text().count("\n") > 4):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "the recorder did not start"
            time.sleep(0.02)
        # 150 small steps, at least 10 ms apart: however the machine's load stalls this loop
        # or the recorder, the hand never moves faster than 1/150 of the curl per 10 ms
        steps = 150
        for k in range(1, steps + 1):
            for sid, ticks in zip(jm.ids, jm.to_ticks(hand_pose(k / steps)), strict=True):
                chain.push_to(int(sid), float(ticks))
            time.sleep(0.01)
        chain.push_to(CFG.gripper.id, 2048 + 20 * 4096 / 360)  # the fingers, opened by hand
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    return path


def test_recording_keeps_every_sample_of_the_hand_motion(recording):
    meta, traj = read_motion(recording)
    assert meta.joints == N and meta.fingerprint == CFG.fingerprint()
    assert not meta.truncated
    assert traj.times.size >= 50  # about 2 s at 50 Hz
    # ends where the hand left it, within a tick
    assert np.degrees(np.abs(traj.angles[-1] - hand_pose(1.0))).max() < 0.2
    head_tip = traj.angles[:, -1, 0]
    assert np.all(np.diff(head_tip) >= -math.radians(0.1))  # the hand only curled it
    # the tip gripper is recorded too (its column, in degrees)
    assert traj.gripper is not None
    assert math.degrees(traj.gripper[-1]) == pytest.approx(20.0, abs=0.2)


def test_a_recording_replays_to_the_same_motion(recording, tmp_path):
    played = tmp_path / "played.csv"
    res = trunkbot_cli("replay", str(recording), "--dry-run", "--json", "--record", str(played))
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    ex = report["executed"]
    assert ex["completed"] and ex["limit_violations"] == 0
    assert ex["final_error_deg"] < 0.3
    _, taught = read_motion(recording)
    _, did = read_motion(played)
    # what the servos did, after the ease-in, follows the recording
    ease = ex["ease_in_s"]
    t = did.times[did.times >= ease + 0.05]
    err = np.abs(did.sample(t) - taught.sample(t - ease))
    assert np.degrees(err).max() < 2.0
    # executed is reported as feed reports it; with no food, the food fields are null
    assert ex["grasped"] is None and ex["tip_to_food_min_m"] is None
    model = trunkbot.load().model
    closest = min(float(np.linalg.norm(model.fk(q)[-1] - model.mouth)) for q in did.angles)
    assert ex["tip_to_mouth_min_m"] == pytest.approx(closest, abs=0.002)
    assert ex["reached_mouth"] is (closest <= 0.04)


def test_a_file_for_another_trunk_is_refused(recording, tmp_path):
    other = tmp_path / "other.csv"
    lines = recording.read_text().splitlines(keepends=True)
    meta = json.loads(lines[1][2:])
    meta["fingerprint"] = "0000000000000000"
    meta["segment_lengths_mm"][3] = 61.0
    other.write_text(lines[0] + "# " + json.dumps(meta) + "\n" + "".join(lines[2:]))
    res = trunkbot_cli("replay", str(other), "--dry-run")
    assert res.returncode == 2
    assert "made for another trunk" in res.stderr and "segment 3 is 61 mm" in res.stderr
    assert "Traceback" not in res.stderr

    res = trunkbot_cli("replay", str(recording), "--dry-run", "--config",
                       str(REPO / "trunkbot" / "data" / "prototype8.yaml"))
    assert res.returncode == 2
    assert f"{N} joints" in res.stderr and "has 8" in res.stderr


def test_a_damaged_file_names_the_line(recording, tmp_path):
    lines = recording.read_text().splitlines(keepends=True)
    bad = tmp_path / "bad.csv"
    cells = lines[9].split(",")
    cells[5] = "abc"
    bad.write_text("".join(lines[:9]) + ",".join(cells) + "".join(lines[10:]))
    res = trunkbot_cli("replay", str(bad), "--dry-run")
    assert res.returncode == 2
    assert "line 10" in res.stderr and "abc" in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1

    cut = tmp_path / "cut.csv"
    text = recording.read_text()
    cut.write_text(text[: len(text) - 40])  # cut in the middle of the last row
    res = trunkbot_cli("replay", str(cut), "--dry-run", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["truncated_file"] is True
    assert out["samples"] == text.count("\n") - 3 - 1  # every complete row, not the cut one
    assert f"{cut}: its last row is cut off" in res.stderr  # said in words, not only JSON


def test_a_sample_beyond_the_joint_limits_is_refused_before_moving(recording, tmp_path):
    lines = recording.read_text().splitlines(keepends=True)
    cells = lines[20].rstrip("\n").split(",")
    cells[1] = "75.0"  # j0_head_deg beyond +60
    bad = tmp_path / "beyond.csv"
    bad.write_text("".join(lines[:20]) + ",".join(cells) + "\n" + "".join(lines[21:]))
    res = trunkbot_cli("replay", str(bad), "--dry-run")
    assert res.returncode == 2
    assert "line 21" in res.stderr and "j0_head_deg" in res.stderr
    assert "nothing was moved" in res.stderr


def test_too_fast_a_speed_factor_is_refused(recording):
    res = trunkbot_cli("replay", str(recording), "--dry-run", "--speed", "10")
    assert res.returncode == 2
    assert "use --speed" in res.stderr


def test_a_jump_in_the_file_is_named_not_answered_with_an_impossible_speed(recording,
                                                                           tmp_path):
    lines = recording.read_text().splitlines(keepends=True)
    body = []
    previous_t, jumped = None, False
    for n, line in enumerate(lines):
        if not line.startswith("#") and line[0].isdigit():
            cells = line.rstrip("\n").split(",")
            if n >= 30:
                if not jumped and previous_t is not None:
                    # the jump takes 2 ms whatever the recording's sample interval (it was
                    # recorded in real time): no speed factor can play it
                    cells[0] = f"{previous_t + 0.002:.6f}"
                    jumped = True
                cells[1] = "59.5"  # j0_head_deg jumps to 59.5° (its limit is 60°) from here
                line = ",".join(cells) + "\n"
            previous_t = float(cells[0])
        body.append(line)
    jump = tmp_path / "jump.csv"
    jump.write_text("".join(body))
    res = trunkbot_cli("replay", str(jump), "--dry-run")
    assert res.returncode == 2
    assert "joint 0 head" in res.stderr and "the file jumps +" in res.stderr
    assert "use --speed" not in res.stderr  # no speed factor could play it
    assert "re-record that part of the file" in res.stderr


def test_ctrl_c_in_a_realtime_replay_holds_and_exits_130(recording, tmp_path):
    slow = tmp_path / "slow.csv"
    proc = start_cli("replay", str(recording), "--dry-run", "--realtime", "--speed", "0.25",
                     "--json", "--record", str(slow))
    deadline = time.monotonic() + 30
    while not (slow.exists() and slow.read_text().count("\n") > 60):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    report = json.loads(out)
    assert report["executed"]["interrupted"] is True
    assert "Ctrl-C" in report["executed"]["stopped"]
    assert "Traceback" not in err
    _, did = read_motion(slow)
    assert did.phase_at(did.end_s) == "stopping"


def test_a_recording_beyond_the_limits_keeps_the_samples_and_says_where(tmp_path):
    from trunkbot.controller import StopRequest
    from trunkbot.dry_run import dry_run_bus
    from trunkbot.motion.motion_file import MotionMeta, MotionWriter
    from trunkbot.recording import record_by_hand

    path = tmp_path / "far.csv"
    with dry_run_bus(CFG) as dr:
        dr.chain.push_to(5, 3500)  # joint 2 head pushed to +127.6°, its limit is 60°
        with MotionWriter(path, MotionMeta.for_trunk(CFG, "record", rate_hz=50)) as writer:
            rec = record_by_hand(dr.bus, dr.joint_map, dr.clock, writer, rate_hz=50,
                                 duration_s=0.1, stop=StopRequest(), limits_rad=CFG.limits_rad)
    assert rec.samples == 6
    assert len(rec.beyond_limits) == 1  # said once, not once per sample
    said = rec.beyond_limits[0]
    assert said.startswith("joint 2 head at 127.") and "(t=0.00 s)" in said
    assert "beyond its limits -60.0..60.0°: replay will refuse the file there" in said
    _, traj = read_motion(path)
    assert math.degrees(traj.angles[0, 2, 0]) > 127.0  # kept as taught


def test_a_recording_that_falls_behind_keeps_the_real_sample_times(tmp_path):
    # 500 Hz asked, but a 40-servo read takes longer than 2 ms at 1 Mbps: the samples must
    # carry when they were read, or a replay would play the taught motion too fast
    from trunkbot.controller import StopRequest
    from trunkbot.dry_run import dry_run_bus
    from trunkbot.motion.motion_file import MotionMeta, MotionWriter
    from trunkbot.recording import record_by_hand

    path = tmp_path / "fast.csv"
    with dry_run_bus(CFG) as dr:  # virtual time: the wire time is the clock
        t0 = dr.clock.now()
        with MotionWriter(path, MotionMeta.for_trunk(CFG, "record", rate_hz=500)) as writer:
            rec = record_by_hand(dr.bus, dr.joint_map, dr.clock, writer, rate_hz=500,
                                 duration_s=0.2, stop=StopRequest())
        elapsed = dr.clock.now() - t0
    assert rec.missed > 0 and rec.samples < 0.2 * 500  # it did fall behind
    _, traj = read_motion(path)
    assert traj.times[-1] - traj.times[0] == pytest.approx(rec.duration_s, abs=1e-3)
    assert rec.duration_s >= 0.9 * 0.2 and traj.times[-1] <= elapsed
