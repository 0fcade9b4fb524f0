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
    """A 2 s recording made by moving the emulated servos by hand, in virtual time: the hand
    moves on the chain's clock, so the recording is the same on any machine, loaded or not
    (the command line's own `record` is tested below, without timing assumptions)."""
    from trunkbot.controller import StopRequest
    from trunkbot.dry_run import dry_run_bus
    from trunkbot.motion.motion_file import MotionMeta, MotionWriter
    from trunkbot.recording import record_by_hand

    path = tmp_path_factory.mktemp("rec") / "taught.csv"
    jm = JointMap.from_config(CFG)
    with dry_run_bus(CFG) as dr:
        t0 = dr.clock.now()

        def hand(_k: int, _stamp: float) -> None:  # the hand curls the trunk in 1.5 s
            s = min((dr.clock.now() - t0) / 1.5, 1.0)
            for sid, ticks in zip(jm.ids, jm.to_ticks(hand_pose(s)), strict=True):
                dr.chain.push_to(int(sid), float(ticks))
            dr.chain.push_to(CFG.gripper.id, 2048 + 20 * 4096 / 360 * s)  # fingers opened

        meta = MotionMeta.for_trunk(CFG, "record", rate_hz=50)
        with MotionWriter(path, meta, gripper_column=True) as writer:
            rec = record_by_hand(dr.bus, jm, dr.clock, writer, rate_hz=50, duration_s=2.0,
                                 stop=StopRequest(), on_sample=hand, gripper=CFG.gripper)
    assert rec.stopped is None and rec.samples >= 90
    return path


def test_record_on_a_port_takes_the_hand_motion_until_ctrl_c(tmp_path):
    """`trunkbot record` on the emulator's pty, as on an adapter: no assumption about how
    fast this machine is (each step waits for the file to show it, with a wide deadline)."""
    path = tmp_path / "taught.csv"
    chain = emulated_chain(CFG, RealClock())
    # a Homing Offset left by Dynamixel Wizard must not shift what is recorded (record sets
    # it to 0, as every motion does, so the file is in the config's frame)
    assert chain.servo(1).write(20, (300).to_bytes(4, "little")) == 0  # reads 2348 now
    jm = JointMap.from_config(CFG)

    def rows() -> list[str]:
        text = path.read_text() if path.exists() else ""
        return [r for r in text.splitlines()[3:] if r and r[0].isdigit()]

    def wait_for(what: str, done) -> None:
        deadline = time.monotonic() + 120
        while not done():
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, f"the recorder never {what}"
            time.sleep(0.05)

    with open_virtual_bus(chain) as vbus:
        proc = start_cli("record", str(path), "--port", vbus.port, "--rate", "50")
        wait_for("started writing", lambda: len(rows()) >= 3)
        for sid, ticks in zip(jm.ids, jm.to_ticks(hand_pose(1.0)), strict=True):
            chain.push_to(int(sid), float(ticks))
        tip = f"{math.degrees(hand_pose(1.0)[-1, 0]):.1f}"
        angle_index = 1 + 2 * (N - 1)  # the column of the tip joint's head angle
        wait_for("saw the hand", lambda: any(
            f"{float(r.split(',')[angle_index]):.1f}" == tip for r in rows()[-3:]))
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    meta, traj = read_motion(path)
    assert meta.joints == N and not meta.truncated
    assert np.degrees(np.abs(traj.angles[0])).max() < 0.2  # started straight (offset gone)
    assert np.degrees(np.abs(traj.angles[-1] - hand_pose(1.0))).max() < 0.2


def test_recording_keeps_every_sample_of_the_hand_motion(recording):
    meta, traj = read_motion(recording)
    assert meta.joints == N and meta.fingerprint == CFG.fingerprint()
    assert not meta.truncated
    assert traj.times.size >= 90  # 2 s at 50 Hz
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


def test_a_file_that_accelerates_too_hard_is_slowed_down_and_says_where(tmp_path):
    # j0 head flips ±a every 10 ms: 80 % of the root servo's speed limit (±0.22° on the
    # shipped trunk), but about 9,000°/s², far above the few hundred °/s² the config allows
    from trunkbot.motion.motion_file import MotionMeta, MotionWriter
    from trunkbot.motion.timing import joint_limits

    allowed = math.degrees(joint_limits(CFG).acceleration[0, 0])
    a = 0.8 * math.degrees(joint_limits(CFG).velocity[0, 0]) * 0.01 / 2

    path = tmp_path / "flip.csv"
    with MotionWriter(path, MotionMeta.for_trunk(CFG, "test", rate_hz=100)) as w:
        for k in range(101):
            q = np.zeros((N, 2))
            q[0, 0] = math.radians(10.0 + (a if k % 2 else -a) * (20 <= k <= 80))
            w.write(k * 0.01, q)
    res = trunkbot_cli("replay", str(path), "--dry-run", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["speed"] < 0.2  # slowed until the flips fit the acceleration limit
    warning = next(line for line in res.stderr.splitlines() if "warning" in line)
    assert "joint 0 head" in warning and "from t=0.19 s" in warning
    assert f"{allowed:.0f}°/s²" in warning
    assert f"--speed {out['speed']:g}" in warning
    assert out["executed"]["completed"]


def test_a_bus_lost_mid_recording_keeps_every_sample_so_far(tmp_path):
    from trunkbot.controller import StopRequest
    from trunkbot.dry_run import dry_run_bus
    from trunkbot.motion.motion_file import MotionMeta, MotionWriter
    from trunkbot.recording import record_by_hand

    path = tmp_path / "lost.csv"
    with dry_run_bus(CFG) as dr:

        def pull_the_adapter(k: int, _stamp: float) -> None:
            if k == 12:
                dr.virtual_bus.close()  # the pty's other end is gone, like a pulled adapter

        with MotionWriter(path, MotionMeta.for_trunk(CFG, "record", rate_hz=50)) as writer:
            rec = record_by_hand(dr.bus, dr.joint_map, dr.clock, writer, rate_hz=50,
                                 duration_s=5.0, stop=StopRequest(), on_sample=pull_the_adapter)
        synced = writer.fsyncs
    assert rec.samples == 12
    assert "serial port failed" in rec.stopped and "the 12 samples so far are kept" in rec.stopped
    meta, traj = read_motion(path)
    assert traj.times.size == 12 and not meta.truncated
    assert synced >= 2  # forced to the disk when opened, and when closed


def test_a_recording_is_forced_to_the_disk_every_half_second(tmp_path, monkeypatch):
    import os

    from trunkbot.motion import motion_file
    from trunkbot.motion.motion_file import MotionMeta, MotionWriter

    synced: list[float] = []
    now = [100.0]
    monkeypatch.setattr(motion_file.os, "fsync", lambda fd: synced.append(now[0]))
    monkeypatch.setattr(motion_file.time, "monotonic", lambda: now[0])
    path = tmp_path / "power.csv"
    with MotionWriter(path, MotionMeta.for_trunk(CFG, "record", rate_hz=50)) as w:
        for k in range(200):  # 4 s of samples at 50 Hz of wall time
            now[0] += 0.02
            w.write(k * 0.02, np.zeros((N, 2)))
            # whatever is written is in the OS's hands at once (a killed process loses none)
            assert os.path.getsize(path) == len(path.read_bytes())
    gaps = np.diff(synced)
    assert len(synced) >= 4 / 0.5 and gaps.max() <= 0.5 + 0.02 + 1e-9
    assert synced[-1] == now[0]  # and on close
