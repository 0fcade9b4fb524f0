"""Injected faults, seen through the real SDK: dropped, corrupted and late replies, unplugged
servos, hardware errors, and the --fault SPEC syntax."""

from __future__ import annotations

import time

import pytest
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncRead,
    PacketHandler,
    PortHandler,
)

from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import RealClock, VirtualClock
from trunkbot.sim.faults import FaultPlan, FaultSpecError, parse_fault_spec
from trunkbot.sim.ports import InProcessPort, open_virtual_bus

PH = PacketHandler(2.0)
BAUD = 1_000_000
TORQUE_ENABLE, HARDWARE_ERROR_STATUS, PRESENT_POSITION = 64, 70, 132
ALERT, OVERLOAD = 0x80, 0x20
# the SDK's wait for a status packet: bytes x tx time + 2 x 16 ms latency timer + 2 ms
# (the in-process port runs it in virtual time, so no load can stretch it)
SDK_PING_TIMEOUT_MS = 11 * 10 * 1000 / BAUD + 2 * 16 + 2


def make(faults: str | list[str] = (), ids=(1, 2, 3), clock=None):
    plan = FaultPlan()
    for spec in [faults] if isinstance(faults, str) else faults:
        parse_fault_spec(spec, plan)
    chain = Chain.from_servo_map([(i, "XM430-W350") for i in ids], baud=BAUD,
                                 clock=clock or VirtualClock(), faults=plan)
    port = InProcessPort(chain)
    assert port.openPort() and port.setBaudRate(BAUD)
    return chain, port


def ping(port, servo_id=1):
    return PH.ping(port, servo_id)[1]


# ---------------------------------------------------------------- SPEC syntax
def test_fault_spec_syntax():
    plan = FaultPlan()
    for spec in ("drop:3", "drop-rate:0.05", "corrupt:2", "corrupt-rate:0.1", "latency-ms:2",
                 "seed:7", "unplug:7", "replug:7@4.5", "overload:3,5", "overheat:1-3@2",
                 "voltage:1", "shock:2", "encoder:4"):
        parse_fault_spec(spec, plan)
    assert (plan.drop_next, plan.drop_rate, plan.corrupt_next, plan.corrupt_rate) == (
        3, 0.05, 2, 0.1)
    assert plan.latency_s == pytest.approx(0.002)
    assert plan.seed == 7
    events = [(e.kind, e.ids, e.at_s) for e in plan.scheduled]
    assert events[:4] == [("unplug", (7,), 0.0), ("replug", (7,), 4.5),
                          ("overload", (3, 5), 0.0), ("overheat", (1, 2, 3), 2.0)]


@pytest.mark.parametrize("spec", ["drop", "drop:x", "drop-rate:1.5", "latency-ms:-1",
                                  "unplug:300", "melt:3", "overload:"])
def test_bad_fault_specs_name_the_syntax(spec):
    with pytest.raises(FaultSpecError, match="drop:N"):
        parse_fault_spec(spec)


# ---------------------------------------------------------------- dropped replies
def test_drop_next_n_replies():
    chain, port = make("drop:2")
    t0 = chain.clock.now()
    wall = time.perf_counter()
    assert ping(port) == COMM_RX_TIMEOUT
    # the SDK waited its full timeout, in virtual time, and almost no wall time
    assert (chain.clock.now() - t0) * 1000 == pytest.approx(SDK_PING_TIMEOUT_MS, abs=1.5)
    assert time.perf_counter() - wall < 0.5
    assert ping(port) == COMM_RX_TIMEOUT
    assert ping(port) == COMM_SUCCESS
    assert chain.faults.dropped == 2


def test_drop_rate_is_seeded_and_close_to_its_fraction():
    def pattern(seed):
        _, port = make([f"seed:{seed}", "drop-rate:0.2"])
        return [ping(port) == COMM_SUCCESS for _ in range(400)]

    first = pattern(1)
    assert pattern(1) == first  # the same seed drops the same replies
    assert pattern(2) != first
    assert 0.14 < first.count(False) / len(first) < 0.26


def test_a_dropped_write_reply_still_wrote():
    _, port = make("drop:1")
    assert PH.write1ByteTxRx(port, 2, TORQUE_ENABLE, 1)[0] == COMM_RX_TIMEOUT
    assert PH.read1ByteTxRx(port, 2, TORQUE_ENABLE) == (1, COMM_SUCCESS, 0)


# ---------------------------------------------------------------- corrupted replies
def test_corrupt_crc():
    chain, port = make("corrupt:1")
    assert ping(port) == COMM_RX_CORRUPT
    assert ping(port) == COMM_SUCCESS
    assert chain.faults.corrupted == 1


def test_corrupt_rate_spoils_group_reads():
    _, port = make(["seed:3", "corrupt-rate:0.5"])
    group = GroupSyncRead(port, PH, PRESENT_POSITION, 4)
    for i in (1, 2, 3):
        group.addParam(i)
    results = [group.txRxPacket() for _ in range(40)]
    assert COMM_SUCCESS in results and COMM_RX_CORRUPT in results


# ---------------------------------------------------------------- latency
def test_latency_delays_every_reply():
    chain, port = make("latency-ms:5")
    t0 = chain.clock.now()
    assert ping(port) == COMM_SUCCESS
    assert chain.clock.now() - t0 >= 0.005


def test_latency_beyond_the_sdk_timeout_is_a_timeout():
    _, port = make("latency-ms:50")
    assert ping(port) == COMM_RX_TIMEOUT


# ---------------------------------------------------------------- unplug / replug
def test_unplug_and_replug():
    chain, port = make()
    assert PH.write1ByteTxRx(port, 2, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
    chain.unplug(2)
    assert ping(port, 2) == COMM_RX_TIMEOUT
    assert ping(port, 1) == COMM_SUCCESS
    found, _ = PH.broadcastPing(port)
    assert sorted(found) == [1, 3]
    group = GroupSyncRead(port, PH, PRESENT_POSITION, 4)
    for i in (1, 2, 3):
        group.addParam(i)
    assert group.txRxPacket() == COMM_RX_TIMEOUT
    assert group.fastSyncRead() != COMM_SUCCESS  # the packet is cut at the missing servo
    chain.replug(2)
    assert ping(port, 2) == COMM_SUCCESS
    assert PH.read1ByteTxRx(port, 2, TORQUE_ENABLE)[0] == 0  # powered up again: torque off
    assert group.fastSyncRead() == COMM_SUCCESS


def test_unplug_from_the_spec_at_a_time():
    chain, port = make(["unplug:3@1.0", "replug:3@2.0"])
    assert ping(port, 3) == COMM_SUCCESS
    chain.clock.advance(1.0)
    assert ping(port, 3) == COMM_RX_TIMEOUT
    chain.clock.advance(1.0)
    assert ping(port, 3) == COMM_SUCCESS


# ---------------------------------------------------------------- hardware errors
def test_hardware_error_from_the_spec():
    chain, port = make(["overload:2@0.5"])
    assert PH.write1ByteTxRx(port, 2, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 2, HARDWARE_ERROR_STATUS) == (0, COMM_SUCCESS, 0)
    chain.clock.advance(0.5)
    value, result, error = PH.read1ByteTxRx(port, 2, HARDWARE_ERROR_STATUS)
    assert (value, result, error) == (OVERLOAD, COMM_SUCCESS, ALERT)
    assert PH.read1ByteTxRx(port, 2, TORQUE_ENABLE)[0] == 0  # overload is in Shutdown
    assert PH.read1ByteTxRx(port, 1, HARDWARE_ERROR_STATUS) == (0, COMM_SUCCESS, 0)


def test_group_reads_hide_the_alert_bit():
    """DESIGN.md trap: GroupSyncRead drops the error byte, so read Hardware Error Status."""
    chain, port = make()
    chain.raise_hardware_error(2, OVERLOAD)
    group = GroupSyncRead(port, PH, HARDWARE_ERROR_STATUS, 1)
    for i in (1, 2, 3):
        group.addParam(i)
    assert group.txRxPacket() == COMM_SUCCESS  # no sign of the alert here...
    assert group.getData(2, HARDWARE_ERROR_STATUS, 1) == OVERLOAD  # ...only in the register


# ---------------------------------------------------------------- over the pty, real time
def test_faults_over_the_pty_in_real_time(patient_sdk):
    plan = FaultPlan()
    for spec in ("drop:1", "latency-ms:10"):
        parse_fault_spec(spec, plan)
    chain = Chain.from_servo_map([(1, "XL430-W250")], baud=BAUD, clock=RealClock(),
                                 faults=plan)
    with open_virtual_bus(chain) as bus:
        port = PortHandler(bus.port)
        port.openPort()
        port.setBaudRate(BAUD)
        assert PH.ping(port, 1)[1] == COMM_RX_TIMEOUT
        time.sleep(0.02)  # let the late reply of nothing settle
        wall = time.perf_counter()
        assert PH.ping(port, 1)[1] == COMM_SUCCESS
        assert time.perf_counter() - wall >= 0.010
        port.closePort()


# e-manual, Hardware Error Status (70): the bit of each error
@pytest.mark.parametrize(("name", "bit"), [("voltage", 0x01), ("overheat", 0x04),
                                           ("encoder", 0x08), ("shock", 0x10),
                                           ("overload", 0x20)])
def test_each_hardware_error_name_sets_its_bit(name, bit):
    _, port = make(f"{name}:3")
    value, result, error = PH.read1ByteTxRx(port, 3, HARDWARE_ERROR_STATUS)
    assert (value, result, error) == (bit, COMM_SUCCESS, ALERT)


def test_a_fault_for_a_servo_not_on_the_chain_is_refused_by_the_chain():
    plan = parse_fault_spec("unplug:99")
    with pytest.raises(FaultSpecError, match=r"unplug:99: servo 99 is not on the chain "
                                             r"\(its ids are 1-3\)"):
        Chain.from_servo_map([(i, "XM430-W350") for i in (1, 2, 3)], faults=plan)
    with pytest.raises(FaultSpecError, match=r"servo 7 is not on the chain \(its ids are "
                                             r"1-3, 5\)"):
        parse_fault_spec("overload:3,7").check_ids([1, 2, 3, 5])
    parse_fault_spec("overload:3").check_ids([1, 2, 3])  # present: fine


@pytest.mark.parametrize(("spec", "words"), [
    ("drop-rate:2", "probability from 0 to 1"), ("corrupt-rate:-0.1", "probability from 0"),
    ("unplug:5-1", "reversed"), ("drop:-2", "0 or more"), ("overload:3@-1", "0 or more"),
])
def test_fault_spec_errors_say_what_is_wrong(spec, words):
    with pytest.raises(FaultSpecError, match=words):
        parse_fault_spec(spec)
