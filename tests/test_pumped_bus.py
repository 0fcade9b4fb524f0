"""A dry run's pty served from the client's thread (``pumped``) answers exactly as the server
thread does, and a Ctrl-C never lands in the middle of a packet.

Through the real dynamixel-sdk on the dry run's own port (`EmulatorPortHandler`): the same
packets give the same status packets byte for byte and the same virtual time either way.
"""

from __future__ import annotations

import os
import signal

import pytest
from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler

from trunkbot.dry_run import EmulatorPortHandler
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.ports import open_virtual_bus

BAUD = 1_000_000
IDS = (1, 2, 3, 4)
TORQUE_ENABLE, GOAL, PRESENT_BLOCK, PRESENT_LEN = 64, 116, 120, 27


def chain() -> Chain:
    return Chain.from_servo_map([(i, "XM430-W350") for i in IDS], baud=BAUD,
                                clock=VirtualClock())


def session(pumped: bool) -> tuple[list[object], float, dict[int, list[tuple[float, int]]]]:
    """A bring-up and a few control cycles through the SDK: (every reply, the virtual time
    afterwards, the goals each servo received)."""
    c = chain()
    ph = PacketHandler(2.0)
    seen: list[object] = []
    with open_virtual_bus(c, pumped=pumped) as vbus:
        port = EmulatorPortHandler(vbus.port, vbus, latency_timer_ms=50.0)
        assert port.openPort() and port.setBaudRate(BAUD)
        try:
            for i in IDS:
                seen.append(ph.ping(port, i))
                seen.append(ph.write1ByteTxRx(port, i, TORQUE_ENABLE, 1))
            write = GroupSyncWrite(port, ph, GOAL, 4)
            read = GroupSyncRead(port, ph, PRESENT_BLOCK, PRESENT_LEN)
            for i in IDS:
                read.addParam(i)
            for cycle in range(5):
                write.clearParam()
                for i in IDS:
                    write.addParam(i, list((2048 + 40 * cycle * i).to_bytes(4, "little")))
                assert write.txPacket() == COMM_SUCCESS
                assert read.fastSyncRead() == COMM_SUCCESS
                seen.append([bytes(read.getData(i, PRESENT_BLOCK, PRESENT_LEN).to_bytes(
                    PRESENT_LEN, "little")) for i in IDS])
                c.clock.advance(0.01)  # the controller's sleep to its next cycle
            seen.append(ph.read4ByteTxRx(port, 3, GOAL))
        finally:
            port.closePort()
    return seen, c.clock.now(), c.received_goals


def test_the_pumped_pty_answers_as_the_server_thread_does():
    pumped = session(pumped=True)
    threaded = session(pumped=False)
    assert pumped == threaded
    replies, _, goals = pumped
    assert replies[-1] == (2048 + 40 * 4 * 3, COMM_SUCCESS, 0)  # the last goal, read back
    assert all(len(goals[i]) == 5 for i in IDS)


def test_a_ctrl_c_while_the_emulator_answers_waits_for_the_whole_packet():
    c = chain()
    ph = PacketHandler(2.0)
    first = c.servo(IDS[0])
    original = type(first).write

    def write_then_ctrl_c(servo, address, data):  # the key press, mid-Sync Write
        error = original(servo, address, data)
        if servo is first and address == GOAL:
            os.kill(os.getpid(), signal.SIGINT)
        return error

    with open_virtual_bus(c, pumped=True) as vbus:
        port = EmulatorPortHandler(vbus.port, vbus, latency_timer_ms=50.0)
        assert port.openPort() and port.setBaudRate(BAUD)
        try:
            for i in IDS:
                assert ph.write1ByteTxRx(port, i, TORQUE_ENABLE, 1)[1] == COMM_SUCCESS
            write = GroupSyncWrite(port, ph, GOAL, 4)
            for i in IDS:
                write.addParam(i, list((2100).to_bytes(4, "little")))
            type(first).write = write_then_ctrl_c
            try:
                with pytest.raises(KeyboardInterrupt):
                    write.txPacket()
            finally:
                type(first).write = original
        finally:
            port.closePort()
    # every servo heard the whole packet before the interrupt was taken
    assert [c.received_goals[i][-1][1] for i in IDS] == [2100] * len(IDS)
