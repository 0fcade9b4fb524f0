"""DynamixelBus against the emulated chain, through the real SDK over a pseudo-terminal.

Expected values come from the config (computed by hand here) or from the emulated servos'
own memory, never from the bus under test.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import serial

from trunkbot.commands._output import describe
from trunkbot.config import TrunkConfig, load_config, parse_config
from trunkbot.errors import BusError, ConfigError
from trunkbot.hardware.bus import DynamixelBus, WaitingPortHandler
from trunkbot.hardware.control_table import HardwareError
from trunkbot.hardware.faults import ServoFault
from trunkbot.hardware.joint_map import JointMap
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.ports import InProcessPort, open_virtual_bus
from trunkbot.sim.servo import EmulatedServo

pytestmark = pytest.mark.usefixtures("patient_sdk", "quick_thread_switches")


def small_config(**bus: object) -> TrunkConfig:
    """Three joints (ids 1..6): XM430 at joint 0, XL430 beyond; ±60° head, ±45° pitch."""
    doc = {
        "name": "three",
        "geometry": {"root_radius_m": 0.1},
        "joints": {"count": 3, "default_limits": {"head_deg": [-60, 60], "pitch_deg": [-45, 45]}},
        "servo_defaults": {"model": "XL430-W250"},
        "servos": [
            {"joint": 0, "role": "head", "id": 1, "model": "XM430-W350"},
            {"joint": 0, "role": "pitch", "id": 2, "model": "XM430-W350"},
            {"joint": 1, "role": "head", "id": 3},
            {"joint": 1, "role": "pitch", "id": 4, "direction": -1},
            {"joint": 2, "role": "head", "id": 5, "offset_ticks": 100},
            {"joint": 2, "role": "pitch", "id": 6},
        ],
        "bus": {"baud": 1_000_000, "return_delay_us": 0, "profile_velocity": 100,
                "profile_acceleration": 20, "watchdog_ms": 0, **bus},
    }
    return parse_config(doc, "three.yaml")


# head ±60° -> 2048 ± 682.67 -> [1366, 2730]; pitch ±45° -> 2048 ± 512 -> [1536, 2560];
# id 5 has offset +100: [1466, 2830].
EXPECTED_LIMITS = {1: (1366, 2730), 2: (1536, 2560), 3: (1366, 2730), 4: (1536, 2560),
                   5: (1466, 2830), 6: (1536, 2560)}


def make_chain(cfg: TrunkConfig, **kw: object) -> Chain:
    return Chain.from_servo_map([(s.id, s.model) for s in cfg.servos], baud=cfg.bus.baud,
                                clock=VirtualClock(), **kw)


class Rig:
    """A chain served on a pty and a bus opened on it."""

    def __init__(self, cfg: TrunkConfig, chain: Chain, port: str, **bus_kw: object) -> None:
        self.cfg = cfg
        self.chain = chain
        self.bus = DynamixelBus.from_config(cfg, port=port, **bus_kw)
        self.bus.open()

    def servo(self, sid: int) -> EmulatedServo:
        return self.chain.servo(sid)


RigFactory = Callable[..., Rig]


@pytest.fixture
def rig_factory() -> Iterator[RigFactory]:
    opened: list = []

    def make(cfg: TrunkConfig | None = None, chain: Chain | None = None, **bus_kw: object
             ) -> Rig:
        cfg = cfg or small_config()
        chain = chain or make_chain(cfg)
        cm = open_virtual_bus(chain)
        vbus = cm.__enter__()
        opened.append(cm)
        rig = Rig(cfg, chain, vbus.port, **bus_kw)
        opened.append(rig)
        return rig

    yield make
    for item in reversed(opened):
        if isinstance(item, Rig):
            item.bus.close(hold=True)
        else:
            item.__exit__(None, None, None)


@pytest.fixture
def rig(rig_factory: RigFactory) -> Rig:
    return rig_factory()


def sync(rig: Rig) -> None:
    """A Sync Write has no reply: one acknowledged transaction makes sure the pty server has
    handled it before the test moves the virtual clock."""
    rig.bus.ping(rig.cfg.servos[0].id)


def ready(rig: Rig) -> np.ndarray:
    rig.bus.verify_chain()
    rig.bus.configure()
    return rig.bus.torque_on_safely()


# ------------------------------------------------------------------ opening


def test_missing_port_says_what_to_do() -> None:
    bus = DynamixelBus("/dev/ttyUSB-nonexistent", 1_000_000, small_config().servos)
    with pytest.raises(BusError, match=r"/dev/ttyUSB-nonexistent: no such serial port.*"
                                       r"trunkbot scan"):
        bus.open()


def test_permission_denied_names_the_dialout_group(monkeypatch: pytest.MonkeyPatch) -> None:
    # root can open anything, so the OS error is produced by pyserial's own exception type
    def refuse(*args: object, **kw: object) -> None:
        raise serial.SerialException(13, "could not open port /dev/ttyUSB0: [Errno 13] "
                                         "Permission denied: '/dev/ttyUSB0'")

    monkeypatch.setattr(serial, "Serial", refuse)
    bus = DynamixelBus("/dev/ttyUSB0", 1_000_000, small_config().servos)
    with pytest.raises(BusError, match=r"/dev/ttyUSB0: permission denied.*dialout"):
        bus.open()


def test_a_baud_the_sdk_cannot_set_is_refused_by_the_config() -> None:
    # 4.5 Mbps is an X-series rate, but dynamixel-sdk's PortHandler has no setting for it
    with pytest.raises(ConfigError, match=r"bus.baud: 4500000: dynamixel-sdk cannot set this "
                                          r"rate on a port; choose 4000000 or lower"):
        small_config(baud=4_500_000)


# ------------------------------------------------------------------ the chain


def test_verify_ready_chain(rig: Rig) -> None:
    report = rig.bus.verify_chain()
    assert report.ok and sorted(report.found) == [1, 2, 3, 4, 5, 6]
    assert report.found[1].model_name == "XM430-W350" and report.found[1].model_number == 1020
    assert report.found[3].model_number == 1060
    assert report.found[3].firmware == rig.servo(3).firmware
    assert report.fast_sync_read and rig.bus.fast_sync_read


def test_nothing_answering_points_at_scan(rig_factory: RigFactory) -> None:
    cfg = small_config()
    chain = Chain.from_servo_map([(s.id, s.model) for s in cfg.servos], baud=57_600,
                                 clock=VirtualClock())
    rig = rig_factory(cfg, chain)
    with pytest.raises(BusError, match=r"no servo answered on /dev/pts/\d+ at 1000000 baud"
                       ) as info:
        rig.bus.verify_chain()
    assert re.search(r"scan --port /dev/pts/\d+ --all-bauds", describe(info.value))


def test_every_missing_or_wrong_servo_in_one_message(rig_factory: RigFactory) -> None:
    cfg = small_config()
    models = [(s.id, "XM430-W350" if s.id == 4 else s.model) for s in cfg.servos]
    chain = Chain.from_servo_map(models, baud=1_000_000, clock=VirtualClock())
    chain.unplug(3, 6)
    rig = rig_factory(cfg, chain)
    with pytest.raises(BusError) as info:
        rig.bus.verify_chain()
    msg = str(info.value)
    assert "missing: servo 3 (joint 1 head), servo 6 (joint 2 pitch)" in msg
    assert ("servo 4 (joint 1 pitch) is XM430-W350 (model number 1020), the config says "
            "XL430-W250") in msg
    assert "\n" not in msg


def test_a_rate_above_the_budget_is_warned(rig_factory: RigFactory) -> None:
    # 6 servos at 1 Mbps: 44 + 20 + 56 = 120 bytes = 1.2 ms -> 833 Hz
    rig = rig_factory(small_config(rate_hz=1000))
    rig.bus.verify_chain()
    assert any("control rate 1000 Hz is above the bus budget of 833 Hz" in w
               for w in rig.bus.warnings)


def test_many_missing_servos_are_listed_as_id_ranges(rig_factory: RigFactory) -> None:
    cfg = small_config()
    chain = make_chain(cfg)
    chain.unplug(2, 3, 4, 6, 5)
    rig = rig_factory(cfg, chain)
    with pytest.raises(BusError, match=r"missing: 5 of 6 servos \(ids 2-6\)"):
        rig.bus.verify_chain()


def test_old_firmware_is_detected_and_sync_read_used(rig_factory: RigFactory) -> None:
    cfg = small_config()
    firmware = {s.id: (44 if s.id == 5 else 46) for s in cfg.servos}  # Fast Sync Read: v45+
    rig = rig_factory(cfg, make_chain(cfg, firmware=firmware))
    report = rig.bus.verify_chain()
    assert not report.fast_sync_read and not rig.bus.fast_sync_read
    assert any("servo 5 (joint 2 head) v44" in w for w in rig.bus.warnings)
    rig.servo(5).push_to(2222)
    ticks = rig.bus.read_present()
    assert ticks.tolist() == [2048, 2048, 2048, 2048, 2222, 2048]
    assert rig.bus.stats.fast_read_fallbacks == 0 and rig.bus.stats.timeouts == 0
    # the budget follows: six separate status packets of 15 bytes instead of one of 56
    assert rig.bus.budget().read_reply_bytes == 6 * 15


def test_fast_sync_read_forced_on_old_firmware_falls_back(rig_factory: RigFactory) -> None:
    cfg = small_config()
    rig = rig_factory(cfg, make_chain(cfg, firmware=44), fast_sync_read=True)
    rig.bus.verify_chain()
    assert rig.bus.fast_sync_read
    rig.servo(2).push_to(1900)
    assert rig.bus.read_present().tolist() == [2048, 1900, 2048, 2048, 2048, 2048]
    assert not rig.bus.fast_sync_read and rig.bus.stats.fast_read_fallbacks == 1


# ------------------------------------------------------------------ configuration


def test_configure_writes_the_config(rig: Rig) -> None:
    rig.bus.verify_chain()
    for s in rig.chain.servos:  # factory values (e-manual): 500 µs return delay, full range
        assert s.get("Return Delay Time") == 250 and s.get("Max Position Limit") == 4095
    s3 = rig.servo(3)
    s3.write(11, bytes([1]))  # someone left it in velocity mode
    s3.write(10, bytes([1]))  # ... and reversed (trunkbot's direction is in the config)
    writes = rig.bus.configure()
    # return delay and both limits on all six, plus operating mode and drive mode of servo 3
    assert writes == 6 * 3 + 2
    for sid, (lo, hi) in EXPECTED_LIMITS.items():
        s = rig.servo(sid)
        assert s.get("Return Delay Time") == 0
        assert s.get("Operating Mode") == 3 and s.get("Drive Mode") == 0
        assert (s.get("Min Position Limit"), s.get("Max Position Limit")) == (lo, hi)
        assert s.get("Profile Velocity") == 100 and s.get("Profile Acceleration") == 20
        assert s.get("Bus Watchdog") == 0 and not s.torque_on
    assert rig.bus.configure() == 0  # nothing differs any more: the EEPROM is not rewritten


def test_configure_turns_torque_off_before_the_eeprom(rig: Rig) -> None:
    rig.bus.verify_chain()
    for s in rig.chain.servos:
        assert s.write(64, bytes([1])) == 0  # torque on: the EEPROM is locked
    # the lock is real: a plain EEPROM write is refused with the e-manual's Access Error
    with pytest.raises(BusError, match=r"servo 3 \(joint 1 head\): a write of Return Delay Time "
                                       r"= 0 was refused with Access Error"):
        rig.bus.write_register(3, "Return Delay Time", 0)
    # a chain holding torque is holding a pose: bring-up lets it go only when asked
    with pytest.raises(BusError, match=r"holds the trunk \(torque on\).*--release-torque"):
        rig.bus.configure()
    assert all(s.torque_on for s in rig.chain.servos)
    rig.bus.configure(release_torque=True)
    for sid, (lo, hi) in EXPECTED_LIMITS.items():
        s = rig.servo(sid)
        assert not s.torque_on and s.get("Return Delay Time") == 0
        assert (s.get("Min Position Limit"), s.get("Max Position Limit")) == (lo, hi)


def test_watchdog_is_armed_and_an_expired_one_cleared(rig_factory: RigFactory) -> None:
    cfg = small_config(watchdog_ms=100)
    rig = rig_factory(cfg)
    rig.bus.verify_chain()
    rig.servo(2).set("Bus Watchdog", -1)  # expired in an earlier run: goals are refused
    rig.bus.configure()
    assert [s.get("Bus Watchdog") for s in rig.chain.servos] == [5] * 6  # 100 ms / 20 ms


# ------------------------------------------------------------------ torque on


def test_torque_on_safely_holds_where_the_trunk_is(rig: Rig) -> None:
    rig.bus.verify_chain()
    rig.bus.configure()
    where = {1: 1500, 2: 2500, 3: 2047, 4: 1600, 5: 2800, 6: 2100}
    for sid, ticks in where.items():
        rig.servo(sid).push_to(ticks)
    for goals in rig.chain.received_goals.values():
        goals.clear()
    present = rig.bus.torque_on_safely()
    assert present.tolist() == list(where.values())
    for sid, ticks in where.items():
        s = rig.servo(sid)
        assert s.torque_on
        # the only goal each servo received is where it already was
        assert [g for _, g in rig.chain.received_goals[sid]] == [ticks]
    rig.chain.clock.advance(2.0)  # type: ignore[attr-defined]
    assert rig.bus.read_present().tolist() == list(where.values())  # nothing moved


def test_torque_on_refuses_a_servo_outside_its_limits(rig: Rig) -> None:
    rig.bus.verify_chain()
    rig.bus.configure()
    rig.servo(4).push_to(3000)  # pitch limit is 1536..2560
    with pytest.raises(BusError, match=r"servo 4 \(joint 1 pitch\) at 3000 \(limits "
                                       r"1536\.\.2560\); move it by hand"):
        rig.bus.torque_on_safely()
    assert not any(s.torque_on for s in rig.chain.servos)


def test_torque_on_is_all_or_nothing(rig: Rig) -> None:
    rig.bus.verify_chain()
    rig.bus.configure()
    rig.chain.raise_hardware_error(4, HardwareError.OVERLOAD)  # shut down: torque refused
    with pytest.raises(BusError, match=r"servo 4 \(joint 1 pitch\): torque on was refused; "
                                       r"torque is off again on "
                                       r"every servo \(servo 4 \(joint 1 pitch\): Overload "
                                       r"Error latched; .*; then power-cycle it\)") as info:
        rig.bus.torque_on_safely()
    # the command line names the command that clears it
    assert describe(info.value).endswith(
        f", or clear it with 'trunkbot check --port {rig.bus.port_name} --reboot'")
    assert not any(s.torque_on for s in rig.chain.servos)
    assert not rig.bus.torque_enabled


# ------------------------------------------------------------------ the cycle


def test_write_and_read_cycles(rig: Rig) -> None:
    ready(rig)
    jm = JointMap.from_config(rig.cfg)
    clock = rig.chain.clock
    for step in range(1, 6):
        angles = np.radians(np.array([[10.0, -5.0], [20.0, 15.0], [-30.0, 40.0]]) * step / 5)
        goals = jm.to_ticks(angles)
        rig.bus.write_goals(goals)
        sync(rig)
        clock.advance(3.0)  # type: ignore[attr-defined]  # profile velocity 100 = 23 rpm
        present = rig.bus.read_present()
        assert present.tolist() == goals.tolist()
        assert [rig.servo(s.id).get("Goal Position") for s in rig.cfg.servos] == goals.tolist()
    # joint 1 pitch has direction -1: +15° is 2048 - 170.67 -> 1877
    assert goals[3] == 1877
    np.testing.assert_allclose(jm.to_angles(present), angles, atol=np.pi / 4096)
    assert rig.bus.stats.writes == 6 and rig.bus.stats.cycles == 6  # incl. torque_on_safely


def test_goals_beyond_the_limits_are_clipped_and_counted(rig: Rig) -> None:
    ready(rig)
    rig.bus.write_goals(np.array([4000, 2048, 2048, 100, 2048, 2048]))
    sync(rig)
    assert rig.servo(1).get("Goal Position") == 2730 and rig.servo(4).get("Goal Position") == 1536
    assert rig.bus.stats.clipped_goals == 2
    assert not any(rig.chain.rejected_goals.values())  # the servo took every goal


def test_dropped_and_corrupt_replies_are_retried_and_counted(rig: Rig) -> None:
    ready(rig)
    rig.servo(6).push_to(2100)
    rig.chain.faults.drop_next = 2
    assert rig.bus.read_present()[5] == 2100
    assert (rig.bus.stats.timeouts, rig.bus.stats.retries) == (2, 2)
    rig.chain.faults.corrupt_next = 1
    assert rig.bus.read_present()[5] == 2100
    assert (rig.bus.stats.crc_errors, rig.bus.stats.retries) == (1, 3)
    rig.chain.faults.drop_next = 1
    assert rig.bus.read_register(3, "Present Temperature") == 32  # single reads retry too
    assert rig.bus.stats.timeouts == 3


def test_persistent_unplug_names_the_servo(rig: Rig) -> None:
    ready(rig)
    rig.chain.unplug(5)
    with pytest.raises(ServoFault, match=r"servo 5 \(joint 2 head\): does not answer "
                                         r"\(Fast Sync Read of Present Position failed 3 "
                                         r"times\); check its cable and power") as info:
        rig.bus.read_present()
    assert info.value.servo_id == 5 and info.value.exit_code == 4
    # a servo missing mid-chain cuts the Fast Sync Read reply short: timeouts or bad CRCs
    assert rig.bus.stats.timeouts + rig.bus.stats.crc_errors >= 3


def test_waiting_for_a_reply_does_not_spin_the_cpu(rig: Rig) -> None:
    # The SDK's receive loop spins on an empty port; the bus's PortHandler sleeps in the
    # kernel until bytes come. 25 ms of reply latency must not cost 25 ms of CPU.
    rig.bus.verify_chain()
    rig.chain.faults.latency_s = 0.025  # within the SDK's packet timeout (~102 ms here)
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(4):
        rig.bus.read_register(1, "Present Position")
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    assert rig.bus.stats.timeouts == 0
    assert wall >= 4 * 0.025
    assert cpu < 0.04  # a spinning loop would burn ~0.1 s; includes the pty server's work


def test_packet_timeout_uses_the_real_latency_timer() -> None:
    # the SDK's formula: bytes x byte time + 2 x latency timer + 2 ms; 15 bytes at 1 Mbps
    port = WaitingPortHandler("/dev/null", latency_timer_ms=1)
    port.tx_time_per_byte = 10 * 1000.0 / 1_000_000  # ms per byte, as the SDK keeps it
    port.setPacketTimeout(15)
    assert port.packet_timeout == pytest.approx(0.15 + 2 + 2)
    stock = WaitingPortHandler("/dev/null")  # unknown latency: the SDK's LATENCY_TIMER
    stock.tx_time_per_byte = port.tx_time_per_byte
    stock.setPacketTimeout(15)
    assert stock.packet_timeout == pytest.approx(0.15 + 2 * 50 + 2)  # 50: _patient_sdk


def test_one_lock_around_every_transaction(rig: Rig) -> None:
    ready(rig)
    failures: list[BaseException] = []

    def hammer(work: Callable[[], object]) -> None:
        try:
            for _ in range(15):
                work()
        except BaseException as exc:
            failures.append(exc)

    present = rig.bus.read_present()
    threads = [threading.Thread(target=hammer, args=(rig.bus.read_present,)),
               threading.Thread(target=hammer, args=(rig.bus.read_health,)),
               threading.Thread(target=hammer, args=(lambda: rig.bus.write_goals(present),))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert failures == []
    assert rig.bus.stats.timeouts == 0 and rig.bus.stats.crc_errors == 0


# ------------------------------------------------------------------ health and faults


def test_health_reading_units(rig: Rig) -> None:
    ready(rig)
    rig.servo(1).temperature_c = 47.0
    readings = rig.bus.read_health()
    assert [r.id for r in readings] == [1, 2, 3, 4, 5, 6]
    r1, r3 = readings[0], readings[2]
    assert r1.ok and r1.temperature_c == 47.0
    # XM430 rated 12 V, XL430 11.1 V in the emulator; Present Input Voltage is 0.1 V units
    assert r1.voltage_v == pytest.approx(12.0) and r3.voltage_v == pytest.approx(11.1)
    raw_current = rig.servo(1).get("Present Current")
    assert r1.current_a == pytest.approx(raw_current * 2.69e-3) and r1.load_pct is None
    assert r3.current_a is None
    assert r3.load_pct == pytest.approx(rig.servo(3).get("Present Load") * 0.1)


HW_ERRORS = [
    (HardwareError.INPUT_VOLTAGE, "Input Voltage Error", "it still holds"),
    (HardwareError.OVERHEATING, "Overheating Error", "its torque is off"),
    (HardwareError.MOTOR_ENCODER, "Motor Encoder Error", "it still holds"),
    (HardwareError.ELECTRICAL_SHOCK, "Electrical Shock Error", "its torque is off"),
    (HardwareError.OVERLOAD, "Overload Error", "its torque is off"),
]


@pytest.mark.parametrize(("bit", "name", "torque"), HW_ERRORS)
def test_each_hardware_error_stops_under_the_stop_policy(rig: Rig, bit: int, name: str,
                                                         torque: str) -> None:
    ready(rig)
    rig.chain.raise_hardware_error(3, bit)
    with pytest.raises(ServoFault) as info:
        rig.bus.read_health()
    msg = str(info.value)
    # the default Shutdown (63) of an XL430 is 52 = Overheating | Electrical Shock | Overload
    assert msg.startswith(f"servo 3 (joint 1 head): {name} latched, {torque}; ")
    assert "bus.on_hardware_error: reboot" in msg
    # the command line says how to clear it
    assert f"'trunkbot check --port {rig.bus.port_name} --reboot'" in describe(info.value)
    assert info.value.servo_id == 3 and info.value.hardware_error == bit
    health = rig.bus.read_health(handle=False)
    assert health[2].errors == (name,) and all(r.ok for k, r in enumerate(health) if k != 2)


@pytest.mark.parametrize(("bit", "name", "torque"), HW_ERRORS)
def test_each_hardware_error_rebooted_and_resynced(rig_factory: RigFactory, bit: int, name: str,
                                                   torque: str) -> None:
    rig = rig_factory(small_config(on_hardware_error="reboot"))
    ready(rig)
    rig.servo(2).push_to(2300)  # the servo corrects this while torque holds it...
    rig.chain.raise_hardware_error(2, bit)
    rig.servo(2).push_to(2300)  # ... so put it there again: e.g. it sagged when it shut down
    readings = rig.bus.read_health()
    assert readings[1].rebooted and readings[1].errors == (name,)
    s = rig.servo(2)
    assert s.hardware_error_status == 0 and s.torque_on
    assert s.get("Goal Position") == 2300  # resynced where it is: no jump back
    assert s.get("Profile Velocity") == 100  # RAM settings restored after the reboot
    assert rig.bus.stats.reboots == 1
    assert all(r.ok for r in rig.bus.read_health())


def test_reboot_policy_gives_up_after_max_reboots(rig_factory: RigFactory) -> None:
    rig = rig_factory(small_config(on_hardware_error="reboot"), max_reboots=2)
    ready(rig)
    for _ in range(2):
        rig.chain.raise_hardware_error(6, HardwareError.OVERLOAD)
        rig.bus.read_health()
    rig.chain.raise_hardware_error(6, HardwareError.OVERLOAD)
    with pytest.raises(ServoFault, match=r"servo 6 \(joint 2 pitch\): Overload Error latched.*"
                                         r"came back 2 times"):
        rig.bus.read_health()


# ------------------------------------------------------------------ close


def test_close_holds_or_lets_go(rig_factory: RigFactory) -> None:
    hold = rig_factory(small_config(on_close="hold"))
    ready(hold)
    hold.bus.close()
    assert all(s.torque_on for s in hold.chain.servos)
    limp = rig_factory(small_config(on_close="torque_off"))
    ready(limp)
    limp.bus.close()
    assert not any(s.torque_on for s in limp.chain.servos)
    assert not limp.bus.is_open
    limp.bus.close()  # twice is harmless


def test_an_injected_port_handler_is_used_as_is() -> None:
    # the emulator's in-process PortHandler: no pty, no thread, the SDK's timeouts in
    # virtual time (a dropped reply costs no wall time)
    cfg = small_config()
    chain = make_chain(cfg)
    bus = DynamixelBus.from_config(cfg, port=InProcessPort(chain))
    bus.open()
    assert bus.port_name == "emulated-chain"
    bus.verify_chain()
    bus.configure()
    bus.torque_on_safely()
    chain.faults.drop_next = 1
    assert bus.read_present().tolist() == [2048] * 6
    assert bus.stats.timeouts == 1
    bus.close()


# ------------------------------------------------------------------ the full trunk


def test_default_trunk_forty_servos(rig_factory: RigFactory) -> None:
    cfg = load_config()
    rig = rig_factory(cfg, make_chain(cfg))
    present = ready(rig)
    assert present.shape == (40,) and (present == 2048).all()
    jm = JointMap.from_config(cfg)
    goals = jm.to_ticks(np.full((20, 2), np.radians(5.0)))  # 56.9 ticks -> 2105
    rig.bus.write_goals(goals)
    sync(rig)
    rig.chain.clock.advance(2.0)  # type: ignore[attr-defined]
    assert (rig.bus.read_present() == 2105).all()
    assert rig.bus.stats.bytes_per_cycle == 596  # 214 + 54 + 328, see test_budget


def test_late_replies_are_never_read_as_the_answer_to_the_next_request() -> None:
    # QA saw "Homing Offset ... id 3 has 5328896" once: a status packet arriving after the
    # SDK's timeout was taken as the reply to the next request. Replies here come 1.5 packet
    # timeouts late (timeout: 2 x 10 ms latency timer + 2 ms + the bytes), so every request
    # times out and the late reply lands in the next request's window. Whatever the bus says
    # must be the servo's value or an error, never another register's bytes.
    cfg = small_config()
    chain = make_chain(cfg)
    truth = {"Homing Offset": 1000, "Operating Mode": 3, "Return Delay Time": 7,
             "Min Position Limit": 1111, "Max Position Limit": 2999, "Drive Mode": 1}
    for name, value in truth.items():
        chain.servo(3).set(name, value)
    with open_virtual_bus(chain) as vb:
        bus = DynamixelBus.from_config(cfg, port=WaitingPortHandler(vb.port,
                                                                    latency_timer_ms=10))
        bus.open()
        try:
            chain.faults.latency_s = 0.035
            wrong = []
            for _ in range(3):
                for name, value in truth.items():
                    try:
                        got = bus.read_register(3, name)
                    except BusError:
                        continue
                    if got != value:
                        wrong.append((name, got))
            assert wrong == []
            assert bus.late_reply_ms >= 35.0  # the bus learned how late this line can be
            chain.faults.latency_s = 0.0  # once replies are in time again, reads are right
            assert {n: bus.read_register(3, n) for n in truth} == truth
        finally:
            bus.close(hold=True)


@pytest.mark.parametrize("kind", ["device", "file"])
def test_a_path_that_is_not_a_serial_port_says_so(kind: str, tmp_path) -> None:
    path = "/dev/null"
    if kind == "file":
        path = str(tmp_path / "notes.txt")
        (tmp_path / "notes.txt").write_text("x")
    bus = DynamixelBus(path, 1_000_000, small_config().servos)
    with pytest.raises(BusError) as info:
        bus.open()
    message = str(info.value)
    assert message.startswith(f"{path}: is not a serial port")
    assert "'trunkbot scan' lists" in message and "ioctl" not in message


def test_a_port_that_vanishes_mid_run_is_a_bus_error_naming_it() -> None:
    # an adapter pulled out (here: the pty's other end gone) fails inside the SDK's tcflush
    # with termios.error, which is not an OSError: it must still be one line, not a traceback
    cfg = small_config()
    from trunkbot.sim.ports import VirtualBus

    port = VirtualBus(make_chain(cfg)).start()
    bus = DynamixelBus.from_config(cfg, port=port.port)
    bus.open()
    bus.verify_chain()
    goals = bus.read_present()
    port.close()
    with pytest.raises(BusError) as info:
        for _ in range(3):
            bus.write_goals(goals)
            bus.read_present()
    assert str(info.value).startswith(f"{port.port}: the serial port failed")
    assert "check the USB cable" in str(info.value)
    bus.close(hold=False)  # never raises for a port that is gone


def test_only_register_reads_wait_out_the_lateness_the_line_has_shown() -> None:
    # A late reply to a register read could be another register's value: the next one waits
    # 3x the worst lateness seen. The control cycle's group reads must not (a late one is the
    # same registers a cycle old; a long wait would trip the servos' Bus Watchdog).
    from dynamixel_sdk import port_handler

    window_ms = 2 * port_handler.LATENCY_TIMER + 2  # the SDK's reply window, and the drain's
    cfg = small_config()
    chain = make_chain(cfg)
    bus = DynamixelBus.from_config(cfg, port=InProcessPort(chain))  # virtual time
    bus.open()
    bus.verify_chain()
    bus.late_reply_ms = 2 * window_ms  # as if a starved line had once been this late
    clock = chain.clock

    def ms_to(call) -> float:
        chain.faults.drop_next = 1  # one lost reply, then a retry
        t = clock.now()
        call()
        return (clock.now() - t) * 1000.0

    loop_ms = ms_to(bus.read_present)
    register_ms = ms_to(lambda: bus.read_register(3, "Present Position"))
    assert register_ms >= 3 * bus.late_reply_ms
    assert loop_ms < 3 * window_ms  # the timeout, one quiet window and the retry
    bus.close()
