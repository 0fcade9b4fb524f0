"""Virtual time is the same on every run: how the pty splits or joins the bytes a client
writes (a matter of thread scheduling) never changes when a packet meets the servos.

A Sync Write gets no answer, so a client sends its next packet at once; the pty server thread
reads the two in one piece or in two depending on when it is scheduled. Either way the second
packet must find the servos at the same virtual time.
"""

from __future__ import annotations

import time

import pytest
import serial

from trunkbot.sim.chain import Chain, wire_time
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.ports import open_virtual_bus
from trunkbot.sim.protocol import Instruction, build_packet, parse_status

BAUD = 57_600  # slow: a packet's wire time is milliseconds, visible in the Realtime Tick
LED, REALTIME_TICK = 65, 120

# Sync Write LED = 1 on servo 1 (no answer), then READ Realtime Tick (2 bytes) of servo 1.
SYNC_WRITE_LED = build_packet(0xFE, Instruction.SYNC_WRITE,
                              bytes([LED, 0, 1, 0, 1, 1]))
READ_TICK = build_packet(1, Instruction.READ, bytes([REALTIME_TICK, 0, 2, 0]))


def _tick_read_after_sync_write(split: bool) -> tuple[int, float]:
    """(Realtime Tick the servo answers in ms, virtual time afterwards)."""
    clock = VirtualClock()
    chain = Chain.from_servo_map([(1, "XM430-W350")], baud=BAUD, clock=clock)
    with open_virtual_bus(chain) as vbus, serial.Serial(vbus.port, BAUD, timeout=5.0) as ser:
        if split:
            ser.write(SYNC_WRITE_LED)
            until = time.monotonic() + 5.0  # the server has read the first packet alone
            while vbus.bytes_in < len(SYNC_WRITE_LED) and time.monotonic() < until:
                time.sleep(0.001)
            assert vbus.bytes_in == len(SYNC_WRITE_LED), "the emulator never read the Sync Write"
        ser.write(SYNC_WRITE_LED + READ_TICK if not split else READ_TICK)
        reply = ser.read(13)  # header 4, id, len 2, instr, error, 2 data, crc 2
        assert len(reply) == 13, f"no answer to the READ ({reply!r})"
        _, error, params = parse_status(reply)
        assert error == 0
        return int.from_bytes(params, "little"), clock.now()


@pytest.mark.parametrize("first", [True, False])
def test_a_packet_meets_the_servos_at_one_time_however_the_pty_delivers_it(first):
    # run the two orders both ways round: neither may depend on what ran before
    together = _tick_read_after_sync_write(split=not first)
    apart = _tick_read_after_sync_write(split=first)
    assert together == apart
    tick, t_end = together
    # the unanswered Sync Write and the READ after it meet the servo at one moment (the
    # start), and afterwards both packets' bus time and the answer's have passed
    assert tick == 0
    assert t_end >= wire_time(len(SYNC_WRITE_LED) + len(READ_TICK) + 13, BAUD)


def test_a_starved_emulator_thread_costs_no_retry():
    """A loaded machine delays the emulator's thread past the SDK's wall-clock timeout; in
    virtual time that must not count as a lost reply (a retry would change the run)."""
    from trunkbot.config import load_config
    from trunkbot.dry_run import dry_run_bus

    cfg = load_config(None)
    with dry_run_bus(cfg) as dr:
        chain = dr.virtual_bus.chain
        receive = chain.receive
        slow = {"left": 3}

        def starved(data, baud=None, **kw):
            if slow["left"] > 0:
                slow["left"] -= 1
                time.sleep(0.4)  # longer than the packet timeout (2 x 50 ms + bytes + 2 ms)
            return receive(data, baud, **kw)

        chain.receive = starved
        before = dict(dr.bus.stats.as_dict())
        for _ in range(3):
            dr.bus.read_present()
        after = dr.bus.stats.as_dict()
        assert slow["left"] == 0
        assert after.get("retries", 0) == before.get("retries", 0)
        assert after.get("timeouts", 0) == before.get("timeouts", 0)
