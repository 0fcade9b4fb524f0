"""The real dynamixel-sdk talks to the emulated chain over a pseudo-terminal.

Every request here is built by the SDK's own PacketHandler and group classes (or, for the
malformed packets the SDK cannot build, by hand with the SDK's CRC). Expected values are the
e-manual's: model numbers, factory defaults, error numbers.
"""

from __future__ import annotations

import time

import pytest
from dynamixel_sdk import (
    BROADCAST_ID,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import RealClock, VirtualClock
from trunkbot.sim.ports import open_virtual_bus

pytestmark = pytest.mark.usefixtures("patient_sdk")

BAUD = 1_000_000
# id -> (model, model number from the e-manual)
CHAIN = {
    1: ("XL430-W250", 1060),
    2: ("XM430-W350", 1020),
    3: ("XM430-W210", 1030),
    4: ("XL330-M288", 1200),
    5: ("XC330-M288", 1240),
}
# addresses from the e-manual's X-series control table
ID, BAUD_RATE, RETURN_DELAY, OPERATING_MODE = 7, 8, 9, 11
MAX_POSITION_LIMIT, SHUTDOWN = 48, 63
TORQUE_ENABLE, LED, STATUS_RETURN_LEVEL, REGISTERED_INSTRUCTION = 64, 65, 68, 69
HARDWARE_ERROR_STATUS, POSITION_P_GAIN = 70, 84
GOAL_VELOCITY, PROFILE_ACCELERATION, PROFILE_VELOCITY, GOAL_POSITION = 104, 108, 112, 116
MOVING, PRESENT_TEMPERATURE, PRESENT_POSITION, VELOCITY_LIMIT = 122, 146, 132, 44
ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC, ERR_RANGE = 1, 2, 3, 4
ERR_LENGTH, ERR_LIMIT, ERR_ACCESS, ALERT = 5, 6, 7, 0x80

PH = PacketHandler(2.0)


@pytest.fixture
def chain():
    return Chain.from_servo_map([(i, m) for i, (m, _) in CHAIN.items()], baud=BAUD,
                                clock=VirtualClock())


@pytest.fixture
def bus(chain):
    with open_virtual_bus(chain) as bus:
        yield bus


@pytest.fixture
def port(bus):
    port = PortHandler(bus.port)
    assert port.openPort()
    assert port.setBaudRate(BAUD)
    yield port
    port.closePort()


def sdk_packet(packet_id: int, instruction: int, params: list[int]) -> list[int]:
    """A packet built by hand, CRC from the SDK's table (for what the SDK cannot build)."""
    length = len(params) + 3
    pkt = [0xFF, 0xFF, 0xFD, 0x00, packet_id, length & 0xFF, length >> 8, instruction, *params]
    crc = PH.updateCRC(0, pkt, len(pkt))
    return [*pkt, crc & 0xFF, crc >> 8]


def raw_exchange(port: PortHandler, packet: list[int], expect: int,
                 timeout: float = 0.2) -> bytes:
    """Write raw bytes, read back up to ``expect`` bytes (less if the line stays quiet)."""
    port.clearPort()
    port.writePort(packet)
    data = b""
    deadline = time.monotonic() + timeout
    while len(data) < expect and time.monotonic() < deadline:
        data += port.readPort(expect - len(data))
    return data


def split_status_packets(data: bytes) -> list[bytes]:
    """Cut a reply stream into packets by their length fields (no unstuffing)."""
    out = []
    while len(data) >= 7:
        assert data[:4] == b"\xff\xff\xfd\x00", data.hex(" ")
        total = 7 + (data[5] | (data[6] << 8))
        out.append(data[:total])
        data = data[total:]
    return out


# ---------------------------------------------------------------- ping
def test_ping_every_model(port, chain):
    for servo_id, (_, number) in CHAIN.items():
        model, result, error = PH.ping(port, servo_id)
        assert (model, result, error) == (number, COMM_SUCCESS, 0)


def test_ping_missing_id_times_out(port):
    _, result, _ = PH.ping(port, 99)
    assert result == COMM_RX_TIMEOUT


def test_broadcast_ping_finds_the_whole_chain(port, chain):
    found, result = PH.broadcastPing(port)
    assert result == COMM_SUCCESS
    assert {i: m for i, (m, _) in found.items()} == {i: n for i, (_, n) in CHAIN.items()}
    assert {fw for _, fw in found.values()} == {chain[1].firmware, chain[4].firmware}


def test_ping_reports_the_configured_firmware():
    chain = Chain.from_servo_map([(1, "XL430-W250")], baud=BAUD, firmware=41)
    with open_virtual_bus(chain) as bus:
        port = PortHandler(bus.port)
        port.openPort()
        port.setBaudRate(BAUD)
        found, _ = PH.broadcastPing(port)
        port.closePort()
    assert found == {1: [1060, 41]}


# ---------------------------------------------------------------- read / write
def test_read_1_2_4_bytes_factory_values(port):
    assert PH.read1ByteTxRx(port, 3, ID) == (3, COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 3, RETURN_DELAY) == (250, COMM_SUCCESS, 0)
    assert PH.read2ByteTxRx(port, 4, 0) == (1200, COMM_SUCCESS, 0)
    assert PH.read4ByteTxRx(port, 1, VELOCITY_LIMIT) == (265, COMM_SUCCESS, 0)
    assert PH.read4ByteTxRx(port, 4, VELOCITY_LIMIT) == (445, COMM_SUCCESS, 0)
    assert PH.read4ByteTxRx(port, 2, MAX_POSITION_LIMIT) == (4095, COMM_SUCCESS, 0)
    assert PH.read4ByteTxRx(port, 2, PRESENT_POSITION) == (2048, COMM_SUCCESS, 0)


def test_write_then_read_1_2_4_bytes(port):
    assert PH.write1ByteTxRx(port, 2, LED, 1) == (COMM_SUCCESS, 0)
    assert PH.write2ByteTxRx(port, 2, POSITION_P_GAIN, 1234) == (COMM_SUCCESS, 0)
    assert PH.write4ByteTxRx(port, 2, PROFILE_VELOCITY, 77) == (COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 2, LED)[0] == 1
    assert PH.read2ByteTxRx(port, 2, POSITION_P_GAIN)[0] == 1234
    assert PH.read4ByteTxRx(port, 2, PROFILE_VELOCITY)[0] == 77


def test_negative_values_are_twos_complement(port):
    assert PH.write4ByteTxRx(port, 2, GOAL_VELOCITY, (-100) & 0xFFFFFFFF) == (COMM_SUCCESS, 0)
    assert PH.read4ByteTxRx(port, 2, GOAL_VELOCITY)[0] == (-100) & 0xFFFFFFFF


def test_write_to_broadcast_gets_no_reply_but_reaches_every_servo(port):
    result = PH.write1ByteTxOnly(port, BROADCAST_ID, LED, 1)
    assert result == COMM_SUCCESS
    time.sleep(0.01)
    assert port.getBytesAvailable() == 0  # silence for broadcast writes
    for servo_id in CHAIN:
        assert PH.read1ByteTxRx(port, servo_id, LED)[0] == 1


# ---------------------------------------------------------------- group instructions
def test_sync_write_goal_positions(port, chain):
    torque = GroupSyncWrite(port, PH, TORQUE_ENABLE, 1)
    goals = GroupSyncWrite(port, PH, GOAL_POSITION, 4)
    for servo_id in CHAIN:
        torque.addParam(servo_id, [1])
        goals.addParam(servo_id, list((2000 + servo_id * 10).to_bytes(4, "little")))
    assert torque.txPacket() == COMM_SUCCESS
    assert goals.txPacket() == COMM_SUCCESS
    for servo_id in CHAIN:
        assert PH.read4ByteTxRx(port, servo_id, GOAL_POSITION)[0] == 2000 + servo_id * 10
    assert chain.received_goals[3][-1][1] == 2030


def test_sync_read_present_positions(port, chain):
    for servo_id in CHAIN:
        chain.push_to(servo_id, 1000 + 100 * servo_id)
    group = GroupSyncRead(port, PH, PRESENT_POSITION, 4)
    for servo_id in CHAIN:
        group.addParam(servo_id)
    assert group.txRxPacket() == COMM_SUCCESS
    for servo_id in CHAIN:
        assert group.getData(servo_id, PRESENT_POSITION, 4) == 1000 + 100 * servo_id


def test_sync_read_replies_in_the_order_the_request_names_the_ids(port):
    ids = [4, 1, 5, 2]
    params = [PRESENT_POSITION, 0, 4, 0, *ids]
    data = raw_exchange(port, sdk_packet(BROADCAST_ID, 0x82, params), expect=15 * len(ids))
    packets = split_status_packets(data)
    assert [p[4] for p in packets] == ids


def test_bulk_read_replies_in_request_order(port):
    ids = [5, 3, 1]
    params = []
    for servo_id in ids:
        params += [servo_id, PRESENT_TEMPERATURE, 0, 1, 0]
    data = raw_exchange(port, sdk_packet(BROADCAST_ID, 0x92, params), expect=12 * len(ids))
    assert [p[4] for p in split_status_packets(data)] == ids


def test_fast_sync_read(port, chain):
    for servo_id in CHAIN:
        chain.push_to(servo_id, 3000 - 7 * servo_id)
    group = GroupSyncRead(port, PH, PRESENT_POSITION, 4)
    for servo_id in CHAIN:
        group.addParam(servo_id)
    assert group.fastSyncRead() == COMM_SUCCESS
    for servo_id in CHAIN:
        assert group.getData(servo_id, PRESENT_POSITION, 4) == 3000 - 7 * servo_id


def test_fast_sync_read_layout_follows_the_e_manual(port, chain):
    chain.push_to(3, 166)
    chain.push_to(5, 2079)
    chain.push_to(4, 1023)
    ids = [3, 5, 4]
    data = raw_exchange(port, sdk_packet(BROADCAST_ID, 0x8A, [PRESENT_POSITION, 0, 4, 0, *ids]),
                        expect=8 + 8 * 3)
    assert data[4] == 0xFE and data[7] == 0x55
    assert data[5] | (data[6] << 8) == 1 + 3 * (1 + 1 + 4 + 2)
    blocks = [data[8 + 8 * k: 16 + 8 * k] for k in range(3)]
    assert [b[1] for b in blocks] == ids
    assert [int.from_bytes(b[2:6], "little") for b in blocks] == [166, 2079, 1023]
    # every block's CRC is the running CRC of the packet so far; the last is the packet's
    for k in range(3):
        end = 8 + 8 * k + 6
        assert PH.updateCRC(0, list(data[:end]), end) == data[end] | (data[end + 1] << 8)


def test_fast_sync_read_needs_new_enough_firmware():
    chain = Chain.from_servo_map([(1, "XM430-W350"), (2, "XM430-W350")], baud=BAUD,
                                 firmware={1: 44, 2: 46})
    with open_virtual_bus(chain) as bus:
        port = PortHandler(bus.port)
        port.openPort()
        port.setBaudRate(BAUD)
        group = GroupSyncRead(port, PH, PRESENT_POSITION, 4)
        group.addParam(1)
        group.addParam(2)
        assert group.fastSyncRead() != COMM_SUCCESS
        assert group.txRxPacket() == COMM_SUCCESS  # plain Sync Read works on any firmware
        port.closePort()


def test_bulk_read_and_bulk_write(port):
    write = GroupBulkWrite(port, PH)
    write.addParam(1, LED, 1, [1])
    write.addParam(2, PROFILE_VELOCITY, 4, list((321).to_bytes(4, "little")))
    write.addParam(4, POSITION_P_GAIN, 2, list((555).to_bytes(2, "little")))
    assert write.txPacket() == COMM_SUCCESS
    read = GroupBulkRead(port, PH)
    read.addParam(1, LED, 1)
    read.addParam(2, PROFILE_VELOCITY, 4)
    read.addParam(4, POSITION_P_GAIN, 2)
    assert read.txRxPacket() == COMM_SUCCESS
    assert read.getData(1, LED, 1) == 1
    assert read.getData(2, PROFILE_VELOCITY, 4) == 321
    assert read.getData(4, POSITION_P_GAIN, 2) == 555


def test_fast_bulk_read(port):
    assert PH.write1ByteTxRx(port, 5, LED, 1)[0] == COMM_SUCCESS
    read = GroupBulkRead(port, PH)
    read.addParam(2, PRESENT_POSITION, 4)
    read.addParam(5, LED, 1)
    assert read.fastBulkRead() == COMM_SUCCESS
    assert read.getData(2, PRESENT_POSITION, 4) == 2048
    assert read.getData(5, LED, 1) == 1


def test_reg_write_waits_for_action(port):
    assert PH.regWriteTxRx(port, 2, LED, 1, [1]) == (COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 2, REGISTERED_INSTRUCTION)[0] == 1
    assert PH.read1ByteTxRx(port, 2, LED)[0] == 0
    assert PH.action(port, BROADCAST_ID) == COMM_SUCCESS
    assert PH.read1ByteTxRx(port, 2, LED)[0] == 1
    assert PH.read1ByteTxRx(port, 2, REGISTERED_INSTRUCTION)[0] == 0


def test_action_without_reg_write_is_an_instruction_error(port):
    data = raw_exchange(port, sdk_packet(2, 0x05, []), expect=11)
    assert data[4] == 2 and data[8] == ERR_INSTRUCTION


# ---------------------------------------------------------------- reboot, factory reset
def test_reboot_clears_ram_and_errors_keeps_eeprom(port, chain):
    assert PH.write1ByteTxRx(port, 2, RETURN_DELAY, 10)[0] == COMM_SUCCESS  # EEPROM
    assert PH.write1ByteTxRx(port, 2, LED, 1)[0] == COMM_SUCCESS  # RAM
    assert PH.write1ByteTxRx(port, 2, TORQUE_ENABLE, 1)[0] == COMM_SUCCESS
    chain.raise_hardware_error(2, 0x20)  # overload
    assert PH.reboot(port, 2) == (COMM_SUCCESS, ALERT)  # answered before rebooting
    assert PH.read1ByteTxRx(port, 2, HARDWARE_ERROR_STATUS) == (0, COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 2, TORQUE_ENABLE)[0] == 0
    assert PH.read1ByteTxRx(port, 2, LED)[0] == 0
    assert PH.read1ByteTxRx(port, 2, RETURN_DELAY)[0] == 10


@pytest.mark.parametrize(("option", "id_after", "baud_after"), [
    (0xFF, 1, 57_600),  # reset all
    (0x01, 4, 57_600),  # all but ID
    (0x02, 4, BAUD),  # all but ID and baud rate
])
def test_factory_reset_options(port, option, id_after, baud_after):
    assert PH.write1ByteTxRx(port, 4, RETURN_DELAY, 0)[0] == COMM_SUCCESS
    assert PH.factoryReset(port, 4, option) == (COMM_SUCCESS, 0)
    port.setBaudRate(baud_after)
    model, result, _ = PH.ping(port, id_after)
    assert (model, result) == (1200, COMM_SUCCESS)
    assert PH.read1ByteTxRx(port, id_after, RETURN_DELAY)[0] == 250
    assert PH.read1ByteTxRx(port, id_after, BAUD_RATE)[0] == (1 if baud_after == 57_600 else 3)


def test_broadcast_factory_reset_all_is_refused(port):
    assert PH.write1ByteTxRx(port, 3, RETURN_DELAY, 0)[0] == COMM_SUCCESS
    PH.factoryReset(port, BROADCAST_ID, 0xFF)
    assert PH.read1ByteTxRx(port, 3, RETURN_DELAY) == (0, COMM_SUCCESS, 0)


# ---------------------------------------------------------------- error byte
def test_error_result_fail_torque_on_after_shutdown(port, chain):
    chain.raise_hardware_error(1, 0x04)  # overheating: in Shutdown's default 0x34
    result, error = PH.write1ByteTxRx(port, 1, TORQUE_ENABLE, 1)
    assert result == COMM_SUCCESS and error == ALERT | ERR_RESULT_FAIL


def test_error_instruction_unknown(port):
    data = raw_exchange(port, sdk_packet(2, 0x30, []), expect=11)
    assert data[8] == ERR_INSTRUCTION


def test_error_crc(port):
    packet = sdk_packet(2, 0x02, [PRESENT_POSITION, 0, 4, 0])
    packet[-1] ^= 0x5A
    data = raw_exchange(port, packet, expect=11)
    assert data[4] == 2 and data[8] == ERR_CRC


def test_error_data_range(port):
    assert PH.write1ByteTxRx(port, 2, TORQUE_ENABLE, 2) == (COMM_SUCCESS, ERR_RANGE)
    assert PH.write1ByteTxRx(port, 2, OPERATING_MODE, 2) == (COMM_SUCCESS, ERR_RANGE)


def test_error_data_length(port):
    # Goal Position is 4 bytes; writing 2 of them is refused
    assert PH.write2ByteTxRx(port, 2, GOAL_POSITION, 100) == (COMM_SUCCESS, ERR_LENGTH)


def test_error_data_limit(port):
    assert PH.write4ByteTxRx(port, 2, MAX_POSITION_LIMIT, 3000) == (COMM_SUCCESS, 0)
    assert PH.write4ByteTxRx(port, 2, GOAL_POSITION, 3001) == (COMM_SUCCESS, ERR_LIMIT)
    assert PH.write4ByteTxRx(port, 2, GOAL_POSITION, 3000) == (COMM_SUCCESS, 0)
    assert PH.write4ByteTxRx(port, 1, GOAL_VELOCITY, 266) == (COMM_SUCCESS, ERR_LIMIT)


def test_error_access_read_only_and_outside_the_table(port):
    assert PH.write4ByteTxRx(port, 2, PRESENT_POSITION, 5) == (COMM_SUCCESS, ERR_ACCESS)
    assert PH.write2ByteTxRx(port, 2, 0, 1) == (COMM_SUCCESS, ERR_ACCESS)  # Model Number
    _, result, error = PH.read1ByteTxRx(port, 4, 300)  # X330 tables end at 227
    assert (result, error) == (COMM_SUCCESS, ERR_ACCESS)


def test_eeprom_lock_while_torque_is_on(port):
    assert PH.write1ByteTxRx(port, 2, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
    assert PH.write1ByteTxRx(port, 2, OPERATING_MODE, 4) == (COMM_SUCCESS, ERR_ACCESS)
    assert PH.write4ByteTxRx(port, 2, MAX_POSITION_LIMIT, 3000) == (COMM_SUCCESS, ERR_ACCESS)
    assert PH.write1ByteTxRx(port, 2, TORQUE_ENABLE, 0) == (COMM_SUCCESS, 0)
    assert PH.write1ByteTxRx(port, 2, OPERATING_MODE, 4) == (COMM_SUCCESS, 0)


def test_alert_bit_while_a_hardware_error_is_latched(port, chain):
    chain.raise_hardware_error(5, 0x01)  # input voltage: not in Shutdown, torque stays
    _, result, error = PH.read1ByteTxRx(port, 5, HARDWARE_ERROR_STATUS)
    assert result == COMM_SUCCESS and error == ALERT
    assert PH.getRxPacketError(error).startswith("[RxPacketError] Hardware error")
    assert PH.read1ByteTxRx(port, 5, HARDWARE_ERROR_STATUS)[0] == 0x01


# ---------------------------------------------------------------- status return level
def test_status_return_level_0_answers_ping_only(port):
    # the new level already applies to the status of the write that sets it
    assert PH.write1ByteTxRx(port, 2, STATUS_RETURN_LEVEL, 0)[0] == COMM_RX_TIMEOUT
    assert PH.ping(port, 2)[1] == COMM_SUCCESS
    assert PH.read1ByteTxRx(port, 2, LED)[1] == COMM_RX_TIMEOUT
    assert PH.write1ByteTxRx(port, 2, LED, 1)[0] == COMM_RX_TIMEOUT
    # back to level 2: that write is answered (a TxOnly here would leave its status packet
    # in flight, to be mistaken for the next reply, as on hardware)
    assert PH.write1ByteTxRx(port, 2, STATUS_RETURN_LEVEL, 2) == (COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 2, LED) == (1, COMM_SUCCESS, 0)  # the write did happen


def test_status_return_level_1_answers_reads(port):
    assert PH.write1ByteTxRx(port, 2, STATUS_RETURN_LEVEL, 1)[0] == COMM_RX_TIMEOUT
    assert PH.read1ByteTxRx(port, 2, STATUS_RETURN_LEVEL) == (1, COMM_SUCCESS, 0)
    assert PH.write1ByteTxRx(port, 2, LED, 1)[0] == COMM_RX_TIMEOUT


# ---------------------------------------------------------------- baud rate
def test_no_answer_at_another_baud(chain):
    # In process, on the chain's virtual clock: the SDK's timeout runs in virtual time, so a
    # loaded machine cannot make the answer at the right baud look like a timeout.
    from trunkbot.sim.ports import InProcessPort

    port = InProcessPort(chain)
    assert port.openPort()
    port.setBaudRate(57_600)
    assert PH.ping(port, 1)[1] == COMM_RX_TIMEOUT
    port.setBaudRate(BAUD)
    assert PH.ping(port, 1)[1] == COMM_SUCCESS


def test_the_pty_tells_the_chain_the_clients_baud(port, bus):
    port.setBaudRate(57_600)
    PH.ping(port, 1)  # silent at this baud
    assert bus.client_baud == 57_600  # the pty shows the client's baud
    port.setBaudRate(BAUD)
    # the answer needs the server thread to run within the SDK's timeout: on a loaded
    # machine that can fail once, so a few tries (still: no answer ever at 57,600)
    assert any(PH.ping(port, 1)[1] == COMM_SUCCESS for _ in range(10))
    assert bus.client_baud == BAUD


def test_changing_a_servos_baud_rate(port):
    assert PH.write1ByteTxRx(port, 3, BAUD_RATE, 4) == (COMM_SUCCESS, 0)  # 2 Mbps
    assert PH.ping(port, 3)[1] == COMM_RX_TIMEOUT
    port.setBaudRate(2_000_000)
    assert PH.ping(port, 3) == (1030, COMM_SUCCESS, 0)
    assert PH.ping(port, 2)[1] == COMM_RX_TIMEOUT  # the others are still at 1 Mbps


def test_changing_an_id(port, chain):
    assert PH.write1ByteTxRx(port, 2, ID, 17) == (COMM_SUCCESS, 0)
    assert PH.ping(port, 2)[1] == COMM_RX_TIMEOUT
    assert PH.ping(port, 17) == (1020, COMM_SUCCESS, 0)


# ---------------------------------------------------------------- byte stuffing
def test_status_packet_with_ff_ff_fd_is_stuffed_and_read_back(port):
    # Goal Velocity -1 (FF FF FF FF) followed by Profile Acceleration 253 (FD 00 00 00)
    assert PH.write4ByteTxRx(port, 2, GOAL_VELOCITY, 0xFFFFFFFF) == (COMM_SUCCESS, 0)
    assert PH.write4ByteTxRx(port, 2, PROFILE_ACCELERATION, 0xFD) == (COMM_SUCCESS, 0)
    raw = raw_exchange(port, sdk_packet(2, 0x02, [GOAL_VELOCITY, 0, 8, 0]), expect=20)
    assert len(raw) == 11 + 8 + 1  # one stuffing byte
    assert raw[9:18] == bytes([0xFF] * 4 + [0xFD, 0xFD, 0, 0, 0])
    data, result, _ = PH.readTxRx(port, 2, GOAL_VELOCITY, 8)
    assert result == COMM_SUCCESS
    assert data == [0xFF] * 4 + [0xFD, 0, 0, 0]


def test_stuffed_instruction_packet_is_unstuffed(port):
    # what a correct Protocol 2.0 master sends for Goal Velocity -1, Profile Accel 253:
    # the FD after FF FF FD is doubled and LEN counts it
    body = [0x03, GOAL_VELOCITY, 0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0xFD, 0xFD, 0x00, 0x00, 0x00]
    length = len(body) + 2
    pkt = [0xFF, 0xFF, 0xFD, 0x00, 2, length, 0, *body]
    crc = PH.updateCRC(0, pkt, len(pkt))
    reply = raw_exchange(port, [*pkt, crc & 0xFF, crc >> 8], expect=11)
    assert reply[8] == 0
    assert PH.read4ByteTxRx(port, 2, PROFILE_ACCELERATION)[0] == 0xFD
    assert PH.read4ByteTxRx(port, 2, GOAL_VELOCITY)[0] == 0xFFFFFFFF


def test_unstuffed_sdk_write_of_ff_ff_fd_still_lands(port):
    # the SDK (trap) does not stuff what it sends; FF FF FD 00 is not a stuffing pattern,
    # so the servo reads it as it was meant
    result, error = PH.writeTxRx(port, 2, GOAL_VELOCITY, 8, [0xFF] * 4 + [0xFD, 0, 0, 0])
    assert (result, error) == (COMM_SUCCESS, 0)
    assert PH.read4ByteTxRx(port, 2, PROFILE_ACCELERATION)[0] == 0xFD


# ---------------------------------------------------------------- an example program
def test_sdk_example_program_unchanged():
    """The ROBOTIS read_write example, as a user would run it, against the pty path."""
    chain = Chain.from_servo_map([(1, "XM430-W350")], baud=57_600, clock=RealClock())
    with open_virtual_bus(chain) as bus:
        DEVICENAME = bus.port
        ADDR_TORQUE_ENABLE, ADDR_GOAL_POSITION, ADDR_PRESENT_POSITION = 64, 116, 132
        DXL_ID, BAUDRATE, DXL_MOVING_STATUS_THRESHOLD = 1, 57600, 20
        portHandler = PortHandler(DEVICENAME)
        packetHandler = PacketHandler(2.0)
        assert portHandler.openPort()
        assert portHandler.setBaudRate(BAUDRATE)
        dxl_comm_result, dxl_error = packetHandler.write1ByteTxRx(
            portHandler, DXL_ID, ADDR_TORQUE_ENABLE, 1)
        assert (dxl_comm_result, dxl_error) == (COMM_SUCCESS, 0)
        for goal in (2348, 1748):
            dxl_comm_result, dxl_error = packetHandler.write4ByteTxRx(
                portHandler, DXL_ID, ADDR_GOAL_POSITION, goal)
            assert dxl_comm_result == COMM_SUCCESS
            deadline = time.monotonic() + 3.0
            while True:
                present, dxl_comm_result, dxl_error = packetHandler.read4ByteTxRx(
                    portHandler, DXL_ID, ADDR_PRESENT_POSITION)
                assert dxl_comm_result == COMM_SUCCESS, packetHandler.getTxRxResult(
                    dxl_comm_result)
                if abs(goal - present) <= DXL_MOVING_STATUS_THRESHOLD:
                    break
                assert time.monotonic() < deadline, "the servo never reached its goal"
        packetHandler.write1ByteTxRx(portHandler, DXL_ID, ADDR_TORQUE_ENABLE, 0)
        portHandler.closePort()


def test_moving_flag_over_the_wire(port, chain):
    PH.write1ByteTxRx(port, 2, TORQUE_ENABLE, 1)
    PH.write4ByteTxRx(port, 2, PROFILE_VELOCITY, 50)
    PH.write4ByteTxRx(port, 2, GOAL_POSITION, 3000)
    assert PH.read1ByteTxRx(port, 2, MOVING)[0] == 1
    chain.clock.advance(5.0)
    assert PH.read1ByteTxRx(port, 2, MOVING)[0] == 0
    assert PH.read4ByteTxRx(port, 2, PRESENT_POSITION)[0] == 3000
    assert PH.read1ByteTxRx(port, 2, SHUTDOWN)[0] == 52  # e-manual default


def test_fast_sync_read_is_not_stuffed(port):
    # e-manual: Fast Sync Read status packets skip byte stuffing (and the SDK's fast parser
    # does not unstuff): FF FF FD in the data must come through as it is
    for servo_id in (1, 2):
        assert PH.write4ByteTxRx(port, servo_id, GOAL_VELOCITY, 0xFFFFFFFF)[0] == COMM_SUCCESS
        assert PH.write4ByteTxRx(port, servo_id, PROFILE_ACCELERATION, 0xFD)[0] == COMM_SUCCESS
    group = GroupSyncRead(port, PH, GOAL_VELOCITY, 8)
    group.addParam(1)
    group.addParam(2)
    assert group.fastSyncRead() == COMM_SUCCESS
    for servo_id in (1, 2):
        assert group.getData(servo_id, GOAL_VELOCITY, 4) == 0xFFFFFFFF
        assert group.getData(servo_id, PROFILE_ACCELERATION, 4) == 0xFD


def test_secondary_id_is_obeyed_but_not_answered(port):
    SECONDARY_ID = 12
    for servo_id in (1, 3):
        assert PH.write1ByteTxRx(port, servo_id, SECONDARY_ID, 100) == (COMM_SUCCESS, 0)
    assert PH.write1ByteTxRx(port, 100, LED, 1)[0] == COMM_RX_TIMEOUT
    assert [PH.read1ByteTxRx(port, i, LED)[0] for i in (1, 2, 3)] == [1, 0, 1]


def test_indirect_address_maps_present_position(port, chain):
    INDIRECT_ADDRESS_1, INDIRECT_DATA_1 = 168, 224
    chain.push_to(2, 0x0304)
    for k in range(4):
        result = PH.write2ByteTxRx(port, 2, INDIRECT_ADDRESS_1 + 2 * k, PRESENT_POSITION + k)
        assert result == (COMM_SUCCESS, 0)
    assert PH.read4ByteTxRx(port, 2, INDIRECT_DATA_1) == (0x0304, COMM_SUCCESS, 0)


def test_clear_multi_turn(port, chain):
    assert PH.write1ByteTxRx(port, 2, OPERATING_MODE, 4) == (COMM_SUCCESS, 0)  # extended
    chain.push_to(2, 10_000)
    assert PH.clearMultiTurn(port, 2) == (COMM_SUCCESS, 0)
    assert PH.read4ByteTxRx(port, 2, PRESENT_POSITION)[0] == 10_000 % 4096
