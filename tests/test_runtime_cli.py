"""The running side of the command line, with real processes and the emulator's pty as a port:
one process per port, bring-up on a port (and on a chain left holding), signals, a closed
stdout, and `reach` when it succeeds."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import trunkbot
from trunkbot.controller import StopRequest, stop_on_signals
from trunkbot.errors import BusError
from trunkbot.execute import Target, open_servos
from trunkbot.hardware.port_lock import PortBusy, PortLock
from trunkbot.motion.motion_file import MotionMeta, write_motion
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.sim.clock import RealClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.ports import open_virtual_bus

REPO = Path(__file__).resolve().parents[1]
PROTO = REPO / "trunkbot" / "data" / "prototype8.yaml"
CFG = trunkbot.load(PROTO).config
N = CFG.n_joints
TORQUE_ENABLE = 64  # X-series control table address


def cli(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "trunkbot", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO, **kw)


def motion_file(path: Path, duration: float = 2.0) -> Path:
    t = np.linspace(0.0, duration, int(duration * 100) + 1)
    s = t / duration
    s = s * s * s * (10 - 15 * s + 6 * s * s)
    end = np.zeros((N, 2))
    end[:, 0] = math.radians(25)
    write_motion(path, MotionMeta.for_trunk(CFG, "test", rate_hz=100),
                 Trajectory(t, s[:, None, None] * end[None], (Phase("move", 0.0, duration),)))
    return path


def rows(path: Path) -> int:
    return path.read_text().count("\n") - 3 if path.exists() else 0


def wait_until(proc: subprocess.Popen, done, what: str, seconds: float = 120) -> None:
    deadline = time.monotonic() + seconds
    while not done():
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, f"never {what}"
        time.sleep(0.05)


def torque_offs(chain) -> list[int]:
    """Record every Torque Enable = 0 the servos receive (ids, in order)."""
    seen: list[int] = []
    for servo in chain.servos:
        write = servo.write

        def spy(address: int, data: bytes, _write=write, _id=servo.id) -> int:
            if address == TORQUE_ENABLE and data[:1] == b"\x00":
                seen.append(_id)
            return _write(address, data)

        servo.write = spy
    return seen


# -- one process per port ------------------------------------------------------------------


def patient_config(tmp_path: Path) -> Path:
    """prototype8 without a Bus Watchdog and with a long comm timeout: the first process runs
    in real time against an emulator thread of this (busy) test process, and must not stop
    by itself while the second one tries the port."""
    text = PROTO.read_text().replace("watchdog_ms: 200", "watchdog_ms: 0")
    assert "watchdog_ms: 0" in text
    text = text.replace("bus:\n", "bus:\n  comm_timeout_ms: 5000\n", 1)
    path = tmp_path / "patient.yaml"
    path.write_text(text)
    return path


def test_a_second_process_on_the_port_is_refused_at_once_naming_the_first(tmp_path):
    motion = motion_file(tmp_path / "m.csv", duration=4.0)
    chain = emulated_chain(CFG, RealClock())
    env = {**os.environ, "TRUNKBOT_LOCK_DIR": str(tmp_path)}
    config = str(patient_config(tmp_path))
    with open_virtual_bus(chain) as vbus:
        rec = tmp_path / "first.csv"
        # slow (40 s): however long the second takes to start, the first is still moving
        first = cli("replay", str(motion), "--config", config, "--port", vbus.port,
                    "--speed", "0.1", "--json", "--no-progress", "--record", str(rec), env=env)
        wait_until(first, lambda: rows(rec) > 20, "started moving")
        offs = torque_offs(chain)
        second = subprocess.run(
            [sys.executable, "-m", "trunkbot", "replay", str(motion), "--config", str(PROTO),
             "--port", vbus.port], capture_output=True, text=True, cwd=REPO, env=env,
            timeout=120)
        still_moving = first.poll() is None
        first.send_signal(signal.SIGINT)
        out, err = first.communicate(timeout=120)
    assert second.returncode == 4, (second.stderr, err)
    assert f"PID {first.pid}" in second.stderr and "in use" in second.stderr
    assert len(second.stderr.strip().splitlines()) == 1 and "Traceback" not in second.stderr
    assert still_moving and offs == []  # the second never reached the servos
    assert first.returncode == 130, err  # the first braked and holds, undisturbed
    executed = json.loads(out)["executed"]
    assert executed["interrupted"] and "Ctrl-C" in executed["stopped"]


def test_the_lock_names_the_holder_and_is_free_again_after_release(tmp_path, monkeypatch):
    monkeypatch.setenv("TRUNKBOT_LOCK_DIR", str(tmp_path))
    a, b = PortLock("/dev/ttyFAKE0"), PortLock("/dev/ttyFAKE0")
    a.acquire()
    with pytest.raises(PortBusy, match=rf"PID {os.getpid()}\)") as refused:
        b.acquire()
    assert refused.value.exit_code == 4 and refused.value.holder_pid == os.getpid()
    a.release()
    b.acquire()  # free again
    b.release()


# -- bring-up on a port --------------------------------------------------------------------


def test_bring_up_on_a_port_verifies_configures_holds_and_closes_holding(tmp_path,
                                                                        monkeypatch):
    monkeypatch.setenv("TRUNKBOT_LOCK_DIR", str(tmp_path))
    chain = emulated_chain(CFG, RealClock())
    chain.servo(3).set("Return Delay Time", 50)  # an EEPROM setting to put right
    chain.push_to(5, 2300)  # the trunk sags somewhere: torque on must hold it there
    with open_virtual_bus(chain) as vbus:
        with open_servos(CFG, Target(dry_run=False, port=vbus.port)) as (bus, clock, emu, _):
            assert emu is None and isinstance(clock, RealClock)
            assert bus.torque_enabled
            chain.update()
            assert all(s.torque_on for s in chain.servos)
            assert chain.servo(3).get("Return Delay Time") == CFG.bus.return_delay_us // 2
            assert chain.servo(5).get("Goal Position") == 2300  # held where it was
            with pytest.raises(PortBusy):  # while open, the port is ours alone
                PortLock(vbus.port).acquire()
        chain.update()
        assert all(s.torque_on for s in chain.servos)  # on_close: hold
        PortLock(vbus.port).acquire()  # and released


def test_bring_up_never_lets_a_holding_chain_go_unless_asked(tmp_path, monkeypatch):
    monkeypatch.setenv("TRUNKBOT_LOCK_DIR", str(tmp_path))
    chain = emulated_chain(CFG, RealClock())
    with open_virtual_bus(chain) as vbus:
        target = Target(dry_run=False, port=vbus.port)
        with open_servos(CFG, target):
            pass  # the last run: it leaves the trunk holding
        offs = torque_offs(chain)
        with open_servos(CFG, target):  # the next run: nothing to rewrite, keeps holding
            pass
        assert offs == []
        with chain.lock:  # someone changed an EEPROM setting (Dynamixel Wizard, say)
            chain.servo(9).set("Return Delay Time", 77)
        with pytest.raises(BusError, match=r"servo 9 .*holds the trunk.*--release-torque"), \
                open_servos(CFG, target):
            pass
        assert offs == [] and all(s.torque_on for s in chain.servos)
        with open_servos(CFG, Target(dry_run=False, port=vbus.port, release_torque=True)):
            pass  # asked: torque off to write the EEPROM, then on again
        assert set(offs) == {s.id for s in chain.servos}
        chain.update()
        assert all(s.torque_on for s in chain.servos)


def test_check_apply_keeps_a_holding_chain_holding_unless_asked(tmp_path, monkeypatch):
    monkeypatch.setenv("TRUNKBOT_LOCK_DIR", str(tmp_path))
    chain = emulated_chain(CFG, RealClock())
    with open_virtual_bus(chain) as vbus:
        with open_servos(CFG, Target(dry_run=False, port=vbus.port)):
            pass  # a motion ended: the trunk holds
        offs = torque_offs(chain)
        with chain.lock:
            chain.servo(9).set("Return Delay Time", 77)

        def check(*extra: str) -> subprocess.CompletedProcess:
            return subprocess.run([sys.executable, "-m", "trunkbot", "check", "--port",
                                   vbus.port, "--config", str(PROTO), "--apply", *extra],
                                  capture_output=True, text=True, timeout=120)

        refused = check()
        assert refused.returncode == 4, refused.stderr
        assert "--release-torque" in refused.stderr and "Traceback" not in refused.stderr
        assert offs == [] and all(s.torque_on for s in chain.servos)
        assert "[--release-torque]" in subprocess.run(  # the flag the advice names exists
            [sys.executable, "-m", "trunkbot", "check", "--help"], capture_output=True,
            text=True, timeout=60).stdout
        done = check("--release-torque")
        assert done.returncode in (0, 1), done.stderr
        with chain.lock:
            assert chain.servo(9).get("Return Delay Time") == CFG.bus.return_delay_us // 2


# -- signals -------------------------------------------------------------------------------


def test_two_sigints_at_once_are_one_ctrl_c_that_brakes_and_holds(tmp_path):
    motion = motion_file(tmp_path / "m.csv", duration=3.0)
    rec = tmp_path / "played.csv"
    proc = cli("replay", str(motion), "--config", str(PROTO), "--dry-run", "--realtime",
               "--speed", "0.25", "--json", "--no-progress", "--record", str(rec))
    wait_until(proc, lambda: rows(rec) > 60, "started moving")
    proc.send_signal(signal.SIGINT)  # GNU timeout -s INT: the child, then its group
    time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    report = json.loads(out)["executed"]  # the brake's report, not the abort's
    assert report["interrupted"] and "Ctrl-C" in report["stopped"]
    assert "Traceback" not in err
    from trunkbot.motion.motion_file import read_motion

    _, did = read_motion(rec)
    assert did.phase_at(did.end_s) == "stopping"


def test_a_later_second_ctrl_c_aborts_as_before():
    stop = StopRequest()
    with stop_on_signals(stop):
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.is_set() and "Ctrl-C" in stop.reason
        os.kill(os.getpid(), signal.SIGINT)  # the same key press, delivered twice: ignored
        stop.set_at = time.monotonic() - 1.0  # a second later
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)  # the handler runs between bytecodes of this thread


def test_a_second_ctrl_c_on_the_command_line_exits_130_without_a_traceback(tmp_path):
    motion = motion_file(tmp_path / "m.csv", duration=3.0)
    rec = tmp_path / "played.csv"
    # a slow brake: the second Ctrl-C comes while the first is still braking
    proc = cli("replay", str(motion), "--config", str(PROTO), "--dry-run", "--realtime",
               "--speed", "0.25", "--no-progress", "--record", str(rec))
    wait_until(proc, lambda: rows(rec) > 60, "started moving")
    proc.send_signal(signal.SIGINT)
    time.sleep(0.6)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    # 130 from trunkbot, or killed by SIGINT if it came while the interpreter was exiting
    # after the brake (the shell shows 130 for both)
    assert proc.returncode in (130, -signal.SIGINT), err
    assert "Traceback" not in err


# -- output --------------------------------------------------------------------------------


def test_reach_succeeds_with_the_tip_at_the_target():
    target = [0.30, 0.10, -0.50]
    res = subprocess.run([sys.executable, "-m", "trunkbot", "reach", *map(str, target),
                          "--json"], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["converged"] and out["error_m"] <= 0.001
    model = trunkbot.load().model
    angles = np.radians(np.array(out["angles_deg"]))
    assert np.linalg.norm(model.fk(angles)[-1] - target) <= 0.001  # the angles, not a claim
    lim = np.degrees(np.asarray(trunkbot.load().config.limits_rad))
    assert (np.array(out["angles_deg"]) >= lim[..., 0] - 1e-6).all()
    assert (np.array(out["angles_deg"]) <= lim[..., 1] + 1e-6).all()


def test_a_closed_stdout_is_not_a_traceback():
    read, write = os.pipe()
    os.close(read)  # nobody will read: the first write gets EPIPE
    try:
        res = subprocess.run([sys.executable, "-m", "trunkbot", "reach", "0.3", "0.1", "-0.5",
                              "--json"], stdout=write, stderr=subprocess.PIPE, text=True,
                             cwd=REPO, timeout=120)
    finally:
        os.close(write)
    assert res.returncode == 141
    assert "Traceback" not in res.stderr and "BrokenPipe" not in res.stderr
