"""``trunkbot virtual-bus`` as a user runs it: a subprocess, its first stdout line, the SDK."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS, PacketHandler, PortHandler

from trunkbot.config import load_config

pytestmark = pytest.mark.usefixtures("patient_sdk")

REPO = Path(__file__).resolve().parents[1]
PH = PacketHandler(2.0)


# e-manual model numbers
MODEL_NUMBERS = {"XL430-W250": 1060, "XM430-W350": 1020, "XM430-W210": 1030,
                 "XL330-M288": 1200, "XC330-M288": 1240, "XM540-W270": 1120,
                 "XM540-W150": 1130, "2XL430-W250": 1090, "2XC430-W250": 1160}


def start(*args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen([sys.executable, "-m", "trunkbot", "virtual-bus", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=REPO, env=env)


def first_line(proc: subprocess.Popen, timeout: float = 15.0) -> str:
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    if not ready:
        proc.kill()
        pytest.fail(f"no first line from virtual-bus; stderr: {proc.stderr.read()}")
    return proc.stdout.readline().strip()


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM) -> tuple[int, str, str]:
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=10)
    return proc.returncode, out, err


def open_port(path: str, baud: int) -> PortHandler:
    port = PortHandler(path)
    assert port.openPort()
    assert port.setBaudRate(baud)
    return port


def test_serves_the_configured_trunk_and_exits_0_on_sigterm():
    proc = start("--json")
    try:
        info = json.loads(first_line(proc))
        assert set(info) == {"port", "baud", "ids"}
        cfg = load_config(None)  # the thesis trunk shipped with trunkbot
        assert info["ids"] == sorted([s.id for s in cfg.servos] + [cfg.gripper.id])
        assert info["baud"] == cfg.bus.baud
        port = open_port(info["port"], info["baud"])
        for servo in (cfg.servos[0], cfg.servos[-1]):
            model, result, error = PH.ping(port, servo.id)
            assert (model, result, error) == (MODEL_NUMBERS[servo.model], COMM_SUCCESS, 0)
        assert PH.write1ByteTxRx(port, 7, 64, 1) == (COMM_SUCCESS, 0)
        assert PH.read1ByteTxRx(port, 7, 64) == (1, COMM_SUCCESS, 0)
        port.closePort()
    finally:
        code, out, _ = stop(proc)
    assert code == 0
    assert out == ""  # nothing on stdout after the one JSON line


def test_ids_baud_and_faults_from_the_command_line():
    proc = start("--ids", "3-5", "--model", "XL330-M288", "--baud", "57600",
                 "--fault", "drop:1", "--fault", "unplug:5")
    try:
        path = first_line(proc)
        assert path.startswith("/dev/")
        port = open_port(path, 57_600)
        assert PH.ping(port, 3)[1] == COMM_RX_TIMEOUT  # the dropped reply
        assert PH.ping(port, 3) == (1200, COMM_SUCCESS, 0)
        assert PH.ping(port, 4)[1] == COMM_SUCCESS
        assert PH.ping(port, 5)[1] == COMM_RX_TIMEOUT  # unplugged
        port.setBaudRate(1_000_000)
        assert PH.ping(port, 3)[1] == COMM_RX_TIMEOUT  # wrong baud: silence
        port.closePort()
    finally:
        code, _, _ = stop(proc, signal.SIGINT)
    assert code == 0


def test_bad_fault_spec_is_one_line_on_stderr():
    proc = start("--fault", "explode:3")
    out, err = proc.communicate(timeout=15)
    assert proc.returncode == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--fault" in lines[0] and "drop:N" in lines[0]


@pytest.mark.parametrize(("args", "words"), [
    (["--firmware", "-3"], ["--firmware -3", "0..255"]),
    (["--firmware", "256"], ["--firmware 256", "0..255"]),
    (["--model", "XL430-W250"], ["--model XL430-W250", "--ids"]),
    (["--ids", "5-1"], ["--ids '5-1'", "reversed", "1-5"]),
    (["--fault", "unplug:99"], ["--fault unplug:99", "servo 99 is not on the chain",
                                "1-41"]),
    (["--ids", "1-4", "--fault", "overload:3-6"], ["servos 5-6 are not on the chain",
                                                   "its ids are 1-4"]),
    (["--fault", "drop-rate:2"], ["--fault drop-rate:2", "probability from 0 to 1"]),
])
def test_bad_input_is_refused_in_one_line_before_serving(args, words, capsys):
    from trunkbot.cli import main

    code = main(["virtual-bus", *args])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""  # no port was served
    assert err.count("\n") == 1 and "Traceback" not in err
    for w in words:
        assert w in err
