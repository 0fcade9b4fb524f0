"""Commissioning commands (scan, assign-id, calibrate, check) through ``trunkbot.cli.main``
against an emulated chain served on a pseudo-terminal in the test."""

from __future__ import annotations

import io
import json
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from _helpers import ScriptedPerson

from trunkbot.cli import main
from trunkbot.config import load_config
from trunkbot.hardware.control_table import baud_to_value
from trunkbot.hardware.joint_map import JointMap
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.faults import parse_fault_spec
from trunkbot.sim.ports import open_virtual_bus

pytestmark = pytest.mark.usefixtures("patient_sdk", "quick_thread_switches")


TRUNK = {
    "name": "two",
    "geometry": {"root_radius_m": 0.1},
    "joints": {"count": 2, "default_limits": {"head_deg": [-60, 60], "pitch_deg": [-45, 45]}},
    "servo_defaults": {"model": "XL430-W250"},
    "servos": [
        {"joint": 0, "role": "head", "id": 1, "model": "XM430-W350"},
        {"joint": 0, "role": "pitch", "id": 2, "model": "XM430-W350"},
        {"joint": 1, "role": "head", "id": 3},
        {"joint": 1, "role": "pitch", "id": 4, "direction": -1},
    ],
    "bus": {"baud": 1_000_000, "return_delay_us": 0, "rate_hz": 100},
}


@pytest.fixture
def trunk_file(tmp_path: Path) -> Path:
    path = tmp_path / "two.yaml"
    path.write_text(yaml.safe_dump(TRUNK))
    return path


def chain_of(servos: list[tuple[int, str, int]]) -> Chain:
    """Servos (id, model, baud); each keeps its own baud rate."""
    chain = Chain.from_servo_map([(i, m) for i, m, _ in servos], baud=57_600,
                                 clock=VirtualClock())
    for (_, _, baud), s in zip(servos, chain.servos, strict=True):
        s.set("Baud Rate", baud_to_value(baud))
    return chain


def trunk_chain() -> Chain:
    return chain_of([(1, "XM430-W350", 1_000_000), (2, "XM430-W350", 1_000_000),
                     (3, "XL430-W250", 1_000_000), (4, "XL430-W250", 1_000_000)])


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> SimpleNamespace:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return SimpleNamespace(code=code, out=out, err=err)


# ------------------------------------------------------------------ scan


def fake_ports(monkeypatch: pytest.MonkeyPatch, ports: list[tuple[str, int | None, int | None,
                                                                  str]]) -> None:
    from serial.tools import list_ports

    items = [SimpleNamespace(device=d, vid=v, pid=p, description=desc) for d, v, p, desc in ports]
    monkeypatch.setattr(list_ports, "comports", lambda: items)


def test_scan_without_port_lists_adapters_on_any_os(monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    fake_ports(monkeypatch, [("/dev/ttyS0", None, None, "n/a"),
                             ("COM3", 0x0403, 0x6014, "USB Serial Port (COM3)"),
                             ("/dev/cu.usbserial-FT1234", 0x0403, 0x6001, "FT232R"),
                             ("/dev/ttyACM0", 0x2F5D, 0x2202, "OpenRB-150")])
    r = cli(capsys, "scan", "--json")
    assert r.code == 0
    data = json.loads(r.out)
    assert data["adapters"] == ["/dev/cu.usbserial-FT1234", "/dev/ttyACM0", "COM3"]
    kinds = {p["device"]: p["adapter"] for p in data["ports"]}
    assert kinds["COM3"] == "FTDI FT232H (U2D2)" and kinds["/dev/ttyS0"] is None


def test_scan_without_port_and_no_adapter(monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    fake_ports(monkeypatch, [("/dev/ttyS0", None, None, "n/a")])
    r = cli(capsys, "scan")
    assert r.code == 1
    assert r.err.count("\n") == 1 and "no serial port looks like a Dynamixel adapter" in r.err


def test_scan_all_bauds(capsys: pytest.CaptureFixture[str]) -> None:
    chain = chain_of([(1, "XL430-W250", 57_600), (7, "XM430-W350", 1_000_000),
                      (9, "XL430-W250", 4_000_000), (12, "XL430-W250", 9_600),
                      (20, "XL430-W250", 4_500_000)])
    chain.servo(7).firmware = 44
    chain.servo(7).set("Firmware Version", 44)
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "scan", "--port", vb.port, "--all-bauds", "--json")
    assert r.code == 0, r.err
    data = json.loads(r.out)
    found = {(s["id"], s["model"], s["model_number"], s["firmware"], s["baud"])
             for s in data["servos"]}
    assert found == {(1, "XL430-W250", 1060, 46, 57_600), (7, "XM430-W350", 1020, 44, 1_000_000),
                     (9, "XL430-W250", 1060, 46, 4_000_000), (12, "XL430-W250", 1060, 46, 9_600)}
    # the SDK's PortHandler has no 4.5 Mbps: said, not silently missed
    assert data["skipped_bauds"] == [4_500_000]
    assert "4500000 baud skipped" in r.err


def test_scan_at_a_baud_the_sdk_cannot_set_is_a_usage_error(
        capsys: pytest.CaptureFixture[str]) -> None:
    with open_virtual_bus(trunk_chain()) as vb:
        r = cli(capsys, "scan", "--port", vb.port, "--baud", "4500000")
    assert r.code == 2
    assert "--baud 4500000: dynamixel-sdk cannot talk at this rate; choose 4000000" in r.err


def test_scan_shows_servos_sharing_an_id(capsys: pytest.CaptureFixture[str]) -> None:
    chain = chain_of([(1, "XL430-W250", 57_600), (2, "XL430-W250", 57_600)])
    chain.servo(2).set("ID", 1)  # two servos fresh out of the box
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "scan", "--port", vb.port, "--baud", "57600")
    assert r.code == 0
    assert r.out.count("XL430-W250") == 2
    assert "2 servos answer as id 1: connect them one at a time" in r.err


def test_scan_finding_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    with open_virtual_bus(chain_of([(1, "XL430-W250", 57_600)])) as vb:
        r = cli(capsys, "scan", "--port", vb.port, "--baud", "1000000")
    assert r.code == 4 and r.out == ""
    assert r.err.count("\n") == 1
    assert "no servo answered on" in r.err and "try --all-bauds" in r.err


def test_scan_reports_a_bad_config_before_it_touches_the_port(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry: [\n")
    chain = chain_of([(1, "XL430-W250", 57_600)])
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "scan", "--port", vb.port, "--all-bauds", "--config", str(bad))
        assert chain.packets_received == 0  # not one broadcast went out
    assert r.code == 2 and r.out == ""
    assert r.err.count("\n") == 1 and str(bad) in r.err


# ------------------------------------------------------------------ assign-id


def test_assign_id_one_fresh_servo(trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chain = chain_of([(1, "XL430-W250", 57_600)])  # out of the box: id 1, 57600 baud
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "assign-id", "--config", str(trunk_file), "--port", vb.port,
                "--id", "3", "--json")
    assert r.code == 0, r.err
    servo = chain.servos[0]
    assert servo.id == 3 and servo.baud == 1_000_000  # the config's baud
    data = json.loads(r.out)
    assert (data["old_id"], data["old_baud"], data["id"], data["baud"]) == (1, 57_600, 3,
                                                                            1_000_000)
    assert (data["joint"], data["role"], data["config_model"]) == (1, "head", "XL430-W250")


def test_assign_id_with_explicit_baud_and_model_warning(trunk_file: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    chain = chain_of([(1, "XL430-W250", 57_600)])
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "assign-id", "--config", str(trunk_file), "--port", vb.port,
                "--id", "2", "--baud", "2000000")
    assert r.code == 0
    assert chain.servos[0].id == 2 and chain.servos[0].baud == 2_000_000
    assert "id 1 -> 2, 57600 -> 2000000 baud (joint 0 pitch in two)" in r.out
    assert "the config wants a XM430-W350 as id 2, this servo is a XL430-W250" in r.err
    assert "this servo now talks at 2000000 baud, but" in r.err  # the config says 1 Mbps
    assert "says bus.baud 1000000" in r.err


def test_assign_id_refuses_two_servos_with_the_same_id(trunk_file: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    chain = chain_of([(1, "XL430-W250", 57_600), (2, "XL430-W250", 57_600)])
    chain.servo(2).set("ID", 1)
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "assign-id", "--config", str(trunk_file), "--port", vb.port,
                "--id", "4")
    assert r.code == 4 and r.err.count("\n") == 1
    assert "more than one servo answers" in r.err and "id 1 at 57600, id 1 at 57600" in r.err
    assert [s.id for s in chain.servos] == [1, 1] and all(s.baud == 57_600 for s in chain.servos)


def test_assign_id_refuses_a_second_servo_at_the_chain_baud(trunk_file: Path,
                                                            capsys: pytest.CaptureFixture[str]
                                                            ) -> None:
    # the first servo was assigned already (id 1 at 1 Mbps) and is still connected
    chain = chain_of([(1, "XM430-W350", 1_000_000), (5, "XL430-W250", 57_600)])
    chain.servo(5).set("ID", 1)
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "assign-id", "--config", str(trunk_file), "--port", vb.port,
                "--id", "2")
    assert r.code == 4
    assert "id 1 at 57600, id 1 at 1000000" in r.err
    assert [s.baud for s in chain.servos] == [1_000_000, 57_600]


# ------------------------------------------------------------------ calibrate


def calibrate_holding(chain: Chain, straight: dict[int, int], trunk_file: Path,
                      monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
                      ) -> SimpleNamespace:
    """``trunkbot calibrate`` with a person who, once torque is off, holds each horn at
    ``straight[id]`` ticks, presses Enter and answers yes."""

    def hold_straight() -> None:
        assert not any(s.torque_on for s in chain.servos)
        for sid, ticks in straight.items():
            chain.push_to(sid, ticks)

    monkeypatch.setattr(sys, "stdin", ScriptedPerson((hold_straight, ""), (None, "y")))
    with open_virtual_bus(chain) as vb:
        return cli(capsys, "calibrate", "--config", str(trunk_file), "--port", vb.port)


def test_calibrate_with_a_scripted_hand(trunk_file: Path, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    chain = trunk_chain()
    for s in chain.servos:
        s.write(64, bytes([1]))  # torque on: calibrate must turn it off
    straight = {1: 2060, 2: 2001, 3: 2048, 4: 2150}

    out = tmp_path / "two.calibration.yaml"
    r = calibrate_holding(chain, straight, trunk_file, monkeypatch, capsys)
    assert r.code == 0, r.err
    assert not any(s.torque_on for s in chain.servos)
    assert "Hold the trunk straight" in r.err and f"Write these 4 servos to {out}?" in r.err
    assert f"next: add 'calibration: {out}' to {trunk_file}" in r.err
    written = yaml.safe_load(out.read_text())
    assert {e["id"]: e["offset_ticks"] for e in written["servos"]} == {1: 12, 2: -47, 3: 0,
                                                                        4: 102}
    # the config that refers to it maps the straight pose to 0 rad
    doc = {**TRUNK, "calibration": out.name}
    trunk_file.write_text(yaml.safe_dump(doc))
    cfg = load_config(trunk_file)
    present = np.array([straight[s.id] for s in cfg.servos])
    np.testing.assert_array_equal(JointMap.from_config(cfg).to_angles(present), np.zeros((2, 2)))


def test_calibrate_measures_the_horn_not_a_homing_offset_left_on_the_servo(
        trunk_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # Dynamixel Wizard left Homing Offset 300 on servo 1: its Present Position reads 300 more
    # than its horn. Motions run with Homing Offset 0 (configure), so the calibration must too.
    chain = trunk_chain()
    chain.servo(1).set("Homing Offset", 300)
    out = tmp_path / "two.calibration.yaml"
    r = calibrate_holding(chain, {1: 2060, 2: 2048, 3: 2048, 4: 2048}, trunk_file, monkeypatch,
                          capsys)
    assert r.code == 0, r.err
    assert "servo 1 (joint 0 head): had Homing Offset 300, now 0" in r.err
    written = yaml.safe_load(out.read_text())
    assert {e["id"]: e["offset_ticks"] for e in written["servos"]}[1] == 12
    assert chain.servo(1).get("Homing Offset") == 0


def test_calibrate_answer_no_writes_nothing(trunk_file: Path, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(sys, "stdin", io.StringIO("\nn\n"))
    out = tmp_path / "c.yaml"
    with open_virtual_bus(trunk_chain()) as vb:
        r = cli(capsys, "calibrate", "--config", str(trunk_file), "--port", vb.port,
                "--out", str(out))
    assert r.code == 1 and not out.exists()
    assert "nothing written" in r.err


def test_calibrate_records_the_range_moved_through(trunk_file: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    chain = trunk_chain()
    for s in chain.servos:
        s.write(64, bytes([1]))  # the hand waits until calibrate has turned torque off
    out = tmp_path / "c.yaml"
    # the hand bends joint 0 head to 1700 and 2400, joint 1 pitch to 1800; the others stay
    path = [(1, 1700), (1, 2400), (4, 1800), (1, 2048), (4, 2048)]

    def hand() -> None:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(s.torque_on for s in chain.servos):
            time.sleep(0.005)
        time.sleep(0.05)  # calibrate is sampling by now
        for sid, ticks in path:
            chain.push_to(sid, ticks)
            time.sleep(0.08)  # held long enough for several samples (every 10 ms)

    with open_virtual_bus(chain) as vb:
        mover = threading.Thread(target=hand)
        mover.start()
        r = cli(capsys, "calibrate", "--config", str(trunk_file), "--port", vb.port,
                "--out", str(out), "--yes", "--range-seconds", "0.6", "--json")
        mover.join()
    assert r.code == 0, r.err
    entries = {e["id"]: e for e in yaml.safe_load(out.read_text())["servos"]}
    assert (entries[1]["min_ticks"], entries[1]["max_ticks"]) == (1700, 2400)
    assert (entries[4]["min_ticks"], entries[4]["max_ticks"]) == (1800, 2048)
    assert "min_ticks" not in entries[2]  # not moved: keeps the config's limits
    assert "servo 2 (joint 0 pitch) did not move" in r.err
    assert json.loads(r.out)["written"] is True


# ------------------------------------------------------------------ check


def test_check_ready_chain(trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with open_virtual_bus(trunk_chain()) as vb:
        first = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--apply")
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--json")
    assert first.code == 0 and "settings written" in first.out
    assert r.code == 0, r.out
    data = json.loads(r.out)
    assert data["ready"] and data["problems"] == [] and data["fast_sync_read"]
    assert [s["status"] for s in data["servos"]] == ["ok"] * 4
    # 4 servos: 10+4+4*5 = 34, 10+4+4 = 18, 8+4*8 = 40 bytes; 92 bytes at 1 Mbps = 0.92 ms
    assert data["budget"]["bytes_per_cycle"] == 92
    assert data["budget"]["max_rate_hz"] == pytest.approx(1e6 / 920)
    assert data["latency_timer_ms"] is None  # a pty has none


@pytest.mark.parametrize("level", [0, 1])
def test_a_servo_that_acknowledges_no_writes_is_set_back_to_answering(
        level: int, trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Status Return Level 1: the servo answers PING and READ only (0: PING only), so every
    # acknowledged write would time out and look like a cut cable
    chain = trunk_chain()
    chain.servo(3).set("Status Return Level", level)
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--apply")
    assert r.code == 0, r.err + r.out
    assert chain.servo(3).get("Status Return Level") == 2
    said = ("servo 3 (joint 1 head): had Status Return Level 1 (it acknowledged no write)"
            if level == 1 else
            "servo 3 (joint 1 head): answered no read until its Status Return Level was set")
    assert said in r.err + r.out and "set it to 2, the factory value" in r.err + r.out


def test_lost_replies_are_not_taken_for_a_silent_status_return_level(
        trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a noisy line (here 20 % of status packets lost) must not produce notes about settings
    chain = trunk_chain()
    parse_fault_spec("drop-rate:0.2", chain.faults)
    parse_fault_spec("seed:1", chain.faults)
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--json")
    assert "Status Return Level" not in r.out + r.err


def test_assign_id_sets_a_silent_status_return_level_back(
        trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chain = chain_of([(1, "XL430-W250", 57_600)])
    chain.servos[0].set("Status Return Level", 1)
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "assign-id", "--config", str(trunk_file), "--port", vb.port,
                "--id", "3")
    assert r.code == 0, r.err
    assert chain.servos[0].id == 3


def test_check_apply_on_a_chain_with_a_missing_servo_says_it_wrote_nothing(
        trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chain = trunk_chain()
    chain.unplug(4)
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--apply")
    assert r.code == 1
    assert "settings written" not in r.out
    assert "problem: settings not written: --apply writes only to a chain that matches" in r.out
    assert "--apply' to write the settings" not in r.err  # it would not help
    assert chain.servo(1).get("Max Position Limit") == 4095  # untouched


def test_check_names_a_servo_outside_its_limits_and_every_hint_can_be_copied(
        trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chain = trunk_chain()
    chain.push_to(3, 3500)  # joint 1 head at +127°, its limit is 60°
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port)
    assert r.code == 1
    assert "problem: servo 3 (joint 1 head): at 3500, outside its limits" in r.out
    assert "torque on would be refused" in r.out
    # the advice is a whole command: port and config included
    assert f"'trunkbot check --port {vb.port} --config {trunk_file} --apply'" in r.err


def test_check_names_an_expired_bus_watchdog_and_apply_clears_it(
        trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # after a motion the host stops talking: each servo's Bus Watchdog expires (255) and it
    # refuses goals until 0 is written, which a plain SDK script would not know
    chain = trunk_chain()
    with open_virtual_bus(chain) as vb:
        assert cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port,
                   "--apply").code == 0
        for servo in chain.servos:
            servo.set("Bus Watchdog", 255)
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port)
        assert r.code == 1
        assert "servo 1 (joint 0 head) and 3 more: Bus Watchdog expired" in r.out
        fixed = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--apply")
    assert fixed.code == 0, fixed.out
    assert [s.get("Bus Watchdog") for s in chain.servos] == [0] * 4  # TRUNK: watchdog off


def test_check_mis_set_chain(trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chain = chain_of([(1, "XM430-W350", 1_000_000), (2, "XL430-W250", 1_000_000),
                      (3, "XL430-W250", 1_000_000), (4, "XL430-W250", 1_000_000)])
    chain.unplug(3)
    chain.servo(4).set("Return Delay Time", 250)  # the factory 500 µs
    chain.servo(4).set("Min Position Limit", 1536)
    chain.servo(4).set("Max Position Limit", 2560)
    chain.servo(1).set("Min Position Limit", 1366)
    chain.servo(1).set("Max Position Limit", 2730)
    chain.servo(1).set("Return Delay Time", 0)  # servo 1 is set as configured
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--json")
    assert r.code == 1
    data = json.loads(r.out)
    assert not data["ready"]
    status = {s["id"]: s["status"] for s in data["servos"]}
    assert status == {1: "ok", 2: "wrong_model", 3: "missing", 4: "ok"}
    assert "missing: servo 3 (joint 1 head)" in data["problems"]
    assert any("servo 2 (joint 0 pitch) is XL430-W250" in p for p in data["problems"])
    assert data["servos"][3]["settings_differ"] == {"Return Delay Time": {"servo": 250,
                                                                          "config": 0}}
    assert data["servos"][0]["settings_differ"] == {}
    assert r.err.count("\n") == 1 and "not ready" in r.err


def test_check_budget_too_slow_for_the_rate(trunk_file: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    doc = {**TRUNK, "bus": {**TRUNK["bus"], "rate_hz": 2000}}
    trunk_file.write_text(yaml.safe_dump(doc))
    with open_virtual_bus(trunk_chain()) as vb:
        cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--apply")
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--json")
    assert r.code == 1
    assert json.loads(r.out)["problems"] == [
        "control rate 2000 Hz is above the bus budget of 1087 Hz (4 servos, 1000000 baud, "
        "return delay 0 µs, latency 0 ms): lower bus.rate_hz, raise bus.baud, or set the "
        "latency timer to 1 ms"]


def test_check_on_a_missing_port(trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    r = cli(capsys, "check", "--config", str(trunk_file), "--port", "/dev/ttyUSB-none")
    assert r.code == 4 and r.err.count("\n") == 1
    assert "/dev/ttyUSB-none: no such serial port" in r.err and "Traceback" not in r.err


def test_check_lists_a_latched_hardware_error_and_how_to_clear_it(
        trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chain = trunk_chain()
    with open_virtual_bus(chain) as vb:
        cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--apply")
        chain.raise_hardware_error(3, 0x20)  # bit 5: Overload Error (e-manual, address 70)
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--json")
        text = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port)
        cleared = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port,
                      "--reboot")
        after = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port)
    assert r.code == 1
    data = json.loads(r.out)
    assert not data["ready"]
    assert {s["id"]: s["status"] for s in data["servos"]} == {
        1: "ok", 2: "ok", 3: "hardware_error", 4: "ok"}
    [latched] = data["hardware_errors"]
    assert (latched["id"], latched["bits"], latched["errors"]) == (3, 0x20, ["Overload Error"])
    assert "power-cycle" in latched["next"] and "--reboot" in latched["next"]
    assert text.code == 1
    problems = [line for line in text.out.splitlines() if line.startswith("problem: ")]
    assert len(problems) == 1
    assert problems[0].startswith("problem: servo 3 (joint 1 head): Overload Error latched")
    assert "not ready: 1 problem" in text.out and text.err.count("\n") == 1
    assert "--reboot" in text.err
    # --reboot clears it (the servo's error register reads 0 again); torque stays off
    assert cleared.code == 0, cleared.out
    assert chain.servo(3).hardware_error_status == 0 and not chain.servo(3).torque_on
    assert after.code == 0 and after.out.rstrip().endswith("ready")


def test_check_counts_the_problems_it_lists(trunk_file: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    chain = trunk_chain()
    with open_virtual_bus(chain) as vb:
        cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--apply")
        for s in chain.servos:  # then each servo gets a 500 µs return delay, a homing offset
            s.set("Return Delay Time", 250)
            s.set("Homing Offset", 10)
        r = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port)
        j = cli(capsys, "check", "--config", str(trunk_file), "--port", vb.port, "--json")
    problems = [line for line in r.out.splitlines() if line.startswith("problem: ")]
    # two registers differ, each on the 4 servos: two lines, "2 problems", both places
    assert len(problems) == 2
    assert any("Return Delay Time differs on 4 servo(s)" in p for p in problems)
    assert any("Homing Offset differs on 4 servo(s)" in p for p in problems)
    assert r.out.rstrip().endswith("not ready: 2 problems")
    assert "not ready (2 problems)" in r.err
    data = json.loads(j.out)
    assert len(data["problem_summary"]) == 2 and len(data["settings_differences"]) == 8


def test_calibrate_refuses_an_unwritable_output_before_touching_the_trunk(
        trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chain = trunk_chain()
    for s in chain.servos:
        s.write(64, bytes([1]))  # holding: calibrate would turn torque off first
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "calibrate", "--config", str(trunk_file), "--port", vb.port, "--yes",
                "--out", "/proc/x.yaml")
    assert r.code == 2 and r.err.count("\n") == 1 and "Traceback" not in r.err
    assert "/proc/x.yaml" in r.err
    assert all(s.torque_on for s in chain.servos)  # refused before anything moved


@pytest.mark.parametrize("seconds", ["-1", "0", "nan", "inf"])
def test_calibrate_refuses_a_range_time_that_is_not_positive(
        seconds: str, trunk_file: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    r = cli(capsys, "calibrate", "--config", str(trunk_file), "--port", "/dev/ttyUSB-none",
            "--yes", "--range-seconds", seconds, "--out", str(tmp_path / "c.yaml"))
    assert r.code == 2 and r.err.count("\n") == 1
    assert f"--range-seconds {seconds}" in r.err and "more than 0" in r.err


def test_calibrate_warns_about_a_large_offset(trunk_file: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    chain = trunk_chain()
    chain.push_to(2, 2048 - 356)  # 31°: a horn a spline tooth or two off
    chain.push_to(3, 2048 + 40)  # 3.5°: a hand holding the trunk not quite straight
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "calibrate", "--config", str(trunk_file), "--port", vb.port, "--yes",
                "--out", str(tmp_path / "c.yaml"))
    assert r.code == 0, r.err
    warnings = [line for line in r.err.splitlines() if "warning:" in line]
    assert len(warnings) == 1
    assert "servo 2 (joint 0 pitch)" in warnings[0] and "-356 ticks (31°)" in warnings[0]
    assert "spline" in warnings[0]


def test_calibrate_with_the_built_in_config_says_how_to_copy_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from trunkbot.config import default_config_path

    cfg = load_config(None)
    chain = Chain.from_config(cfg, clock=VirtualClock())
    out = tmp_path / "mine.calibration.yaml"
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "calibrate", "--port", vb.port, "--yes", "--out", str(out))
    assert r.code == 0, r.err
    assert out.exists()
    assert f"cp {default_config_path()} " in r.err
    assert f"calibration: {out.resolve()}" in r.err and "your trunk config" not in r.err


@pytest.mark.parametrize("new_id", ["0", "200"])
def test_assign_id_refuses_an_id_the_servo_map_does_not_list(
        new_id: str, trunk_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chain = chain_of([(1, "XL430-W250", 57_600)])
    with open_virtual_bus(chain) as vb:
        r = cli(capsys, "assign-id", "--config", str(trunk_file), "--port", vb.port,
                "--id", new_id)
        assert r.code == 2 and r.err.count("\n") == 1
        assert f"--id {new_id}" in r.err and "its ids are 1-4" in r.err and "--force" in r.err
        assert chain.servos[0].id == 1 and chain.servos[0].baud == 57_600  # untouched
        forced = cli(capsys, "assign-id", "--config", str(trunk_file), "--port", vb.port,
                     "--id", new_id, "--force")
    assert forced.code == 0, forced.err
    assert chain.servos[0].id == int(new_id)
