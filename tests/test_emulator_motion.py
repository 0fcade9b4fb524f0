"""The emulated servos move like the e-manual says: profiles, limits, torque, watchdog, errors.

The SDK talks to the chain through the in-process port (virtual time, no pty). Expected
timings come from the e-manual's profile formulas, computed here: with Profile Velocity Vp
and Profile Acceleration Ap (register units) and a move of D pulses, the acceleration time is
t1 = 64 * Vp / Ap ms and the constant-velocity time t2 = 64 * D / Vp ms; a trapezoid
(t1 < t2) ends at t1 + t2, a triangle at 128 * sqrt(D / Ap) ms.
"""

from __future__ import annotations

import math
import time

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler
from hypothesis import given, settings
from hypothesis import strategies as st

from trunkbot.hardware.control_table import model
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import RealClock, VirtualClock
from trunkbot.sim.ports import InProcessPort, open_virtual_bus
from trunkbot.sim.servo import EmulatedServo

pytestmark = pytest.mark.usefixtures("patient_sdk")

PH = PacketHandler(2.0)


BAUD = 1_000_000
DRIVE_MODE, OPERATING_MODE, SHUTDOWN = 10, 11, 63
TORQUE_ENABLE, HARDWARE_ERROR_STATUS, BUS_WATCHDOG = 64, 70, 98
GOAL_VELOCITY, PROFILE_ACCELERATION, PROFILE_VELOCITY, GOAL_POSITION = 104, 108, 112, 116
MOVING, MOVING_STATUS, PRESENT_CURRENT, PRESENT_VELOCITY, PRESENT_POSITION = (
    122, 123, 126, 128, 132)
MIN_POSITION_LIMIT, MAX_POSITION_LIMIT = 52, 48
ERR_RESULT_FAIL, ERR_RANGE, ERR_LIMIT, ALERT = 1, 4, 6, 0x80
OVERLOAD, INPUT_VOLTAGE = 0x20, 0x01


def signed32(value: int) -> int:
    return value - (1 << 32) if value & 0x80000000 else value


def signed16(value: int) -> int:
    return value - (1 << 16) if value & 0x8000 else value


@pytest.fixture
def clock():
    return VirtualClock(wire_time=False)  # time moves only when a test says so


@pytest.fixture
def chain(clock):
    return Chain.from_servo_map([(1, "XM430-W350"), (2, "XL430-W250"), (3, "XL330-M288")],
                                baud=BAUD, clock=clock)


@pytest.fixture
def port(chain):
    port = InProcessPort(chain)
    assert port.openPort() and port.setBaudRate(BAUD)
    return port


def write(port, servo_id, address, size, value, expect_error=0):
    fn = {1: PH.write1ByteTxRx, 2: PH.write2ByteTxRx, 4: PH.write4ByteTxRx}[size]
    result, error = fn(port, servo_id, address, value & ((1 << (8 * size)) - 1))
    assert result == COMM_SUCCESS
    assert error == expect_error, PH.getRxPacketError(error)


def read(port, servo_id, address, size):
    fn = {1: PH.read1ByteTxRx, 2: PH.read2ByteTxRx, 4: PH.read4ByteTxRx}[size]
    value, result, _error = fn(port, servo_id, address)
    assert result == COMM_SUCCESS, PH.getTxRxResult(result)
    return value


def position(port, servo_id):
    return signed32(read(port, servo_id, PRESENT_POSITION, 4))


def velocity(port, servo_id):
    return signed32(read(port, servo_id, PRESENT_VELOCITY, 4))


def start_move(port, servo_id, vp, ap, goal):
    write(port, servo_id, TORQUE_ENABLE, 1, 1)
    write(port, servo_id, PROFILE_VELOCITY, 4, vp)
    write(port, servo_id, PROFILE_ACCELERATION, 4, ap)
    write(port, servo_id, GOAL_POSITION, 4, goal)


def at(clock, t0, t_ms):
    """Advance the clock to ``t_ms`` after ``t0``."""
    target = t0 + t_ms / 1000.0
    clock.advance(max(0.0, target - clock.now()))


# ---------------------------------------------------------------- profiles
def test_trapezoidal_profile_timing(port, clock):
    vp, ap, distance = 100, 10, 1952
    t1 = 64 * vp / ap  # 640 ms
    t2 = 64 * distance / vp  # 1249.28 ms
    assert t1 < t2  # trapezoid
    start_move(port, 1, vp, ap, 2048 + distance)
    t0 = clock.now()
    at(clock, t0, t1 / 2)
    assert velocity(port, 1) == pytest.approx(vp / 2, abs=2)
    at(clock, t0, t1)
    # distance covered while accelerating: v * t1 / 2, v = vp / 64 pulses per ms
    assert position(port, 1) - 2048 == pytest.approx(vp / 64 * t1 / 2, abs=3)
    at(clock, t0, (t1 + t2) / 2)
    assert velocity(port, 1) == vp
    assert read(port, 1, MOVING_STATUS, 1) >> 4 == 0b11  # trapezoidal profile
    at(clock, t0, t1 + t2 - 200)
    # still braking: 0.5 * a * (200 ms)^2 = 4.9 pulses to go, a = ap / 4096 pulses/ms^2
    assert 2048 + distance - position(port, 1) == pytest.approx(0.5 * ap / 4096 * 200**2,
                                                                  abs=1)
    at(clock, t0, t1 + t2 - 15)
    assert read(port, 1, MOVING, 1) == 1
    at(clock, t0, t1 + t2 + 15)
    assert read(port, 1, MOVING, 1) == 0
    assert position(port, 1) == 2048 + distance
    assert velocity(port, 1) == 0
    assert read(port, 1, MOVING_STATUS, 1) & 0x01  # in position


def test_triangular_profile_timing(port, clock):
    vp, ap, distance = 300, 5, 1000
    assert 64 * vp / ap >= 64 * distance / vp  # triangle: never reaches vp
    total = 128 * math.sqrt(distance / ap)  # ms
    start_move(port, 1, vp, ap, 2048 - distance)  # a move toward lower ticks
    t0 = clock.now()
    at(clock, t0, total / 2)
    peak = -velocity(port, 1)
    assert peak < vp
    # peak velocity of the triangle: a * total/2, a = ap / 4096 pulses/ms^2, in 0.229 rpm
    assert peak == pytest.approx(ap / 4096 * total / 2 * 64, rel=0.02)
    assert read(port, 1, MOVING_STATUS, 1) >> 4 == 0b10  # triangular profile
    at(clock, t0, total - 20)
    assert read(port, 1, MOVING, 1) == 1
    at(clock, t0, total + 20)
    assert read(port, 1, MOVING, 1) == 0
    assert position(port, 1) == 2048 - distance


def test_profile_velocity_zero_moves_at_the_velocity_limit(port, clock):
    velocity_limit = 200  # XM430-W350 factory Velocity Limit (44)
    distance = 1000
    start_move(port, 1, 0, 0, 2048 + distance)  # no profile at all: a step
    t0 = clock.now()
    total = 64 * distance / velocity_limit  # 320 ms
    at(clock, t0, total / 2)
    assert velocity(port, 1) == velocity_limit
    at(clock, t0, total - 10)
    assert read(port, 1, MOVING, 1) == 1
    at(clock, t0, total + 10)
    assert position(port, 1) == 2048 + distance


def test_profile_velocity_is_capped_by_the_velocity_limit(port, clock):
    start_move(port, 2, 1000, 0, 3048)  # XL430-W250: Velocity Limit 265
    clock.advance(0.05)
    assert velocity(port, 2) == 265


def test_time_based_profile(port, clock):
    write(port, 1, DRIVE_MODE, 1, 0x04)  # bit 2: time-based profile
    # Profile Velocity = total time, Profile Acceleration = acceleration time (ms)
    start_move(port, 1, 1000, 250, 3048)
    t0 = clock.now()
    at(clock, t0, 980)
    assert read(port, 1, MOVING, 1) == 1
    at(clock, t0, 1020)
    assert read(port, 1, MOVING, 1) == 0
    assert position(port, 1) == 3048


def test_new_goal_mid_move_replans_from_the_present_state(port, clock):
    start_move(port, 1, 100, 20, 4000)
    clock.advance(0.5)
    midway = position(port, 1)
    write(port, 1, GOAL_POSITION, 4, 1000)  # reverse while moving
    clock.advance(0.05)
    assert position(port, 1) > midway  # it cannot reverse at once: it brakes first
    clock.advance(10.0)
    assert position(port, 1) == 1000
    assert read(port, 1, MOVING, 1) == 0


def test_velocity_control_mode(port, clock):
    write(port, 1, OPERATING_MODE, 1, 1)
    write(port, 1, TORQUE_ENABLE, 1, 1)
    write(port, 1, GOAL_VELOCITY, 4, 100)
    t0 = clock.now()
    at(clock, t0, 1000)
    # 100 x 0.229 rpm for 1 s = 100 * 0.229 / 60 * 4096 pulses
    assert position(port, 1) - 2048 == pytest.approx(100 * 0.229 / 60 * 4096, abs=2)


def test_extended_position_mode_goes_past_one_turn(port, clock):
    write(port, 1, OPERATING_MODE, 1, 4)
    start_move(port, 1, 0, 0, 10_000)
    clock.advance(5.0)
    assert position(port, 1) == 10_000


# ---------------------------------------------------------------- limits
def test_goals_outside_the_position_limits_never_move_the_servo(port, clock, chain):
    write(port, 1, MIN_POSITION_LIMIT, 4, 1000)
    write(port, 1, MAX_POSITION_LIMIT, 4, 3000)
    write(port, 1, TORQUE_ENABLE, 1, 1)
    write(port, 1, GOAL_POSITION, 4, 3500, expect_error=ERR_LIMIT)
    write(port, 1, GOAL_POSITION, 4, 500, expect_error=ERR_LIMIT)
    write(port, 1, GOAL_POSITION, 4, 3000)
    seen = []
    for _ in range(50):
        clock.advance(0.02)
        seen.append(position(port, 1))
    assert max(seen) == 3000 and min(seen) >= 2048
    # the chain logged every goal that reached the bus, refused ones included
    assert [g for _, g in chain.received_goals[1]] == [3500, 500, 3000]
    assert [g for _, g in chain.rejected_goals[1]] == [3500, 500]


# ---------------------------------------------------------------- torque and hands
def test_torque_off_lets_a_hand_move_the_horn(port, chain, clock):
    chain.push_to(1, 1234)
    assert position(port, 1) == 1234
    clock.advance(1.0)
    assert position(port, 1) == 1234
    write(port, 1, TORQUE_ENABLE, 1, 1)
    # torque on holds where the hand left it: Goal Position <- Present Position
    assert read(port, 1, GOAL_POSITION, 4) == 1234
    clock.advance(1.0)
    assert position(port, 1) == 1234


def test_torque_on_fights_back_a_push(port, chain, clock):
    write(port, 1, TORQUE_ENABLE, 1, 1)
    chain.push_to(1, 1500)
    assert position(port, 1) == 1500
    clock.advance(2.0)
    assert position(port, 1) == 2048


def test_present_current_is_plausible(port, clock):
    assert signed16(read(port, 1, PRESENT_CURRENT, 2)) == 0  # torque off: no current
    start_move(port, 1, 200, 20, 4000)
    clock.advance(0.05)
    accelerating = signed16(read(port, 1, PRESENT_CURRENT, 2))
    clock.advance(10.0)
    holding = signed16(read(port, 1, PRESENT_CURRENT, 2))
    assert accelerating > holding >= 0
    # XM430-W350 stall current 2.3 A in 2.69 mA units: a plausible current stays below it
    assert accelerating < 2300 / 2.69


# ---------------------------------------------------------------- bus watchdog
def test_bus_watchdog_stops_the_servo_and_locks_goals(port, clock):
    write(port, 1, BUS_WATCHDOG, 1, 5)  # 5 x 20 ms = 100 ms
    start_move(port, 1, 20, 0, 4000)  # slow: ~3 s to go
    t0 = clock.now()
    for k in range(1, 6):  # traffic every 90 ms keeps it alive
        at(clock, t0, 90 * k)
        assert read(port, 1, BUS_WATCHDOG, 1) == 5
    clock.advance(0.3)  # silence longer than 100 ms
    assert read(port, 1, BUS_WATCHDOG, 1) == 0xFF  # -1: Bus Watchdog Error
    stopped = position(port, 1)
    clock.advance(0.5)
    assert position(port, 1) == stopped
    assert read(port, 1, MOVING, 1) == 0
    write(port, 1, GOAL_POSITION, 4, 3000, expect_error=ERR_RANGE)
    write(port, 1, BUS_WATCHDOG, 1, 0)  # clears the error
    write(port, 1, GOAL_POSITION, 4, 3000)
    clock.advance(0.2)
    assert position(port, 1) != stopped


def test_bus_watchdog_stops_at_its_deadline(port, clock, chain):
    write(port, 1, BUS_WATCHDOG, 1, 5)
    start_move(port, 1, 0, 0, 4000)  # Velocity Limit 200 -> 200/64 pulses per ms
    clock.advance(1.0)
    # the servo stopped 100 ms after the last packet: 100 ms of travel at 200 units
    assert position(port, 1) - 2048 == pytest.approx(100 * 200 / 64, abs=2)
    assert chain[1].get("Bus Watchdog") == -1


def test_bus_watchdog_is_idle_with_torque_off(port, clock):
    write(port, 1, BUS_WATCHDOG, 1, 1)
    clock.advance(1.0)
    assert read(port, 1, BUS_WATCHDOG, 1) == 1


# ---------------------------------------------------------------- hardware errors
def test_overload_latches_shuts_down_and_reboot_clears(port, chain, clock):
    start_move(port, 1, 0, 0, 3000)
    clock.advance(0.05)
    chain.raise_hardware_error(1, OVERLOAD)
    here = position(port, 1)
    clock.advance(0.5)
    assert position(port, 1) == here  # shut down: the motor stopped driving
    value, _, error = PH.read1ByteTxRx(port, 1, TORQUE_ENABLE)
    assert value == 0 and error == ALERT
    assert read(port, 1, HARDWARE_ERROR_STATUS, 1) == OVERLOAD
    write(port, 1, TORQUE_ENABLE, 1, 1, expect_error=ALERT | ERR_RESULT_FAIL)
    clock.advance(5.0)
    assert read(port, 1, HARDWARE_ERROR_STATUS, 1) == OVERLOAD  # latched
    assert PH.reboot(port, 1)[0] == COMM_SUCCESS
    value, _, error = PH.read1ByteTxRx(port, 1, HARDWARE_ERROR_STATUS)
    assert (value, error) == (0, 0)
    assert read(port, 1, TORQUE_ENABLE, 1) == 0  # reboot leaves torque off
    write(port, 1, TORQUE_ENABLE, 1, 1)


def test_shutdown_register_selects_which_errors_turn_torque_off(port, chain):
    write(port, 1, SHUTDOWN, 1, 0)  # no shutdown on any error
    write(port, 1, TORQUE_ENABLE, 1, 1)
    chain.raise_hardware_error(1, OVERLOAD)
    value, _, error = PH.read1ByteTxRx(port, 1, TORQUE_ENABLE)
    assert value == 1 and error == ALERT


def test_input_voltage_error_alerts_without_shutdown_by_default(port, chain):
    write(port, 3, TORQUE_ENABLE, 1, 1)
    # XL330-M288's default Shutdown is 53 = input voltage + overheating + shock + overload
    chain.raise_hardware_error(3, INPUT_VOLTAGE)
    assert read(port, 3, TORQUE_ENABLE, 1) == 0
    write(port, 1, TORQUE_ENABLE, 1, 1)
    chain.raise_hardware_error(1, INPUT_VOLTAGE)  # XM430: Shutdown 52 has no voltage bit
    value, _, error = PH.read1ByteTxRx(port, 1, TORQUE_ENABLE)
    assert value == 1 and error == ALERT


# ---------------------------------------------------------------- virtual vs real time
def test_virtual_time_runs_ten_simulated_seconds_fast():
    clock = VirtualClock()  # advances by the wire time of every transaction
    chain = Chain.from_servo_map([(i, "XM430-W350") for i in range(1, 41)], baud=BAUD,
                                 clock=clock)
    port = InProcessPort(chain)
    port.openPort()
    port.setBaudRate(BAUD)
    wall = time.perf_counter()
    reads = 0
    while clock.now() < 10.0:
        clock.advance(0.01)  # a 100 Hz loop's sleep
        assert PH.read4ByteTxRx(port, 20, PRESENT_POSITION)[1] == COMM_SUCCESS
        reads += 1
    assert time.perf_counter() - wall < 10.0  # faster than the 10 s it simulated
    assert reads > 900


def test_real_time_with_wire_timing_takes_the_wire_time():
    chain = Chain.from_servo_map([(1, "XM430-W350")], baud=57_600, clock=RealClock())
    pings = 20
    # ping: 10 bytes out, 14 back at 10 bits per byte, plus the 500 us Return Delay Time
    per_ping = (10 + 14) * 10 / 57_600 + 250 * 2e-6
    with open_virtual_bus(chain, wire_timing=True) as bus:
        port = PortHandler(bus.port)
        port.openPort()
        port.setBaudRate(57_600)
        wall = time.perf_counter()
        for _ in range(pings):
            assert PH.ping(port, 1)[1] == COMM_SUCCESS
        elapsed = time.perf_counter() - wall
        port.closePort()
    assert elapsed >= 0.95 * pings * per_ping
    assert elapsed < pings * per_ping + 1.0


def test_real_time_motion_follows_the_wall_clock():
    chain = Chain.from_servo_map([(1, "XM430-W350")], baud=BAUD, clock=RealClock())
    port = InProcessPort(chain)
    port.openPort()
    port.setBaudRate(BAUD)
    # Velocity Limit 200 x 0.229 rpm = 3.125 ticks/ms. The move starts somewhere inside
    # start_move and is read somewhere inside position(): bound it by both, so a loaded
    # machine that stalls this thread makes the window wider, never the test wrong.
    ticks_per_ms = 200 * 0.229 / 60 * 4096 / 1000
    before_start = time.perf_counter()
    start_move(port, 1, 0, 0, 4000)
    after_start = time.perf_counter()
    time.sleep(0.1)
    before_read = time.perf_counter()
    moved = position(port, 1) - 2048
    after_read = time.perf_counter()
    shortest_ms = (before_read - after_start) * 1000
    longest_ms = (after_read - before_start) * 1000
    assert 0.98 * shortest_ms * ticks_per_ms - 1 <= moved <= 1.02 * longest_ms * ticks_per_ms + 1


def test_a_load_above_stall_torque_overloads_the_servo(port, chain, clock):
    write(port, 1, TORQUE_ENABLE, 1, 1)
    chain[1].external_torque_nm = 3.0  # below XM430-W350's 4.1 N.m stall torque
    clock.advance(3.0)
    assert read(port, 1, HARDWARE_ERROR_STATUS, 1) == 0
    chain[1].external_torque_nm = 5.0  # above it: held for seconds, Overload latches
    clock.advance(3.0)
    value, _, error = PH.read1ByteTxRx(port, 1, HARDWARE_ERROR_STATUS)
    assert (value, error) == (OVERLOAD, ALERT)
    assert read(port, 1, TORQUE_ENABLE, 1) == 0


def test_homing_offset_shifts_present_position(port, chain):
    HOMING_OFFSET = 20
    chain.push_to(1, 1000)
    write(port, 1, HOMING_OFFSET, 4, 500)
    assert position(port, 1) == 1500  # present = actual + offset
    write(port, 1, HOMING_OFFSET, 4, -200)
    assert position(port, 1) == 800


def test_chain_from_config_serves_the_configured_servos():
    from trunkbot.config import load_config

    cfg = load_config(None)
    chain = Chain.from_config(cfg)
    # the trunk's servos and the tip gripper on the same bus
    assert chain.ids == sorted([s.id for s in cfg.servos] + [cfg.gripper.id])
    assert chain[cfg.gripper.id].spec.name == cfg.gripper.model
    for s in cfg.servos:
        assert chain[s.id].spec.name == s.model
        assert chain[s.id].baud == cfg.bus.baud
        assert chain[s.id].return_delay_s == pytest.approx(cfg.bus.return_delay_us * 1e-6)


# ---------------------------------------------------------------- integrator properties
moves = st.lists(st.tuples(st.integers(0, 4095),  # goal
                           st.integers(0, 400),  # profile velocity
                           st.integers(0, 100),  # profile acceleration
                           st.floats(0.0, 1.5)),  # seconds until the next goal
                 min_size=1, max_size=5)


def run_moves(plan, step):
    clock = VirtualClock(wire_time=False)
    servo = EmulatedServo(model("XM430-W350"), 1, clock=clock)
    assert servo.write(TORQUE_ENABLE, b"\x01") == 0
    trace = []
    for goal, vp, ap, hold in plan:
        servo.write(PROFILE_VELOCITY, vp.to_bytes(4, "little"))
        servo.write(PROFILE_ACCELERATION, ap.to_bytes(4, "little"))
        servo.write(GOAL_POSITION, goal.to_bytes(4, "little"))
        t_end = clock.now() + hold
        while clock.now() < t_end - 1e-12:
            clock.advance(min(step, t_end - clock.now()))
            servo.update()
            trace.append((servo.position, servo.velocity))
    return servo, clock, trace


@settings(max_examples=60, deadline=None)
@given(moves)
def test_motion_does_not_depend_on_how_often_it_is_sampled(plan):
    coarse, _, _ = run_moves(plan, 0.25)
    fine, _, trace = run_moves(plan, 0.005)
    assert coarse.position == pytest.approx(fine.position, abs=1e-6)
    assert coarse.velocity == pytest.approx(fine.velocity, abs=1e-6)
    # never faster than the Velocity Limit (200 x 0.229 rpm in pulses/s)
    limit = 200 * 0.229 / 60 * 4096
    assert all(abs(v) <= limit * (1 + 1e-9) for _, v in trace)


@settings(max_examples=60, deadline=None)
@given(moves)
def test_every_move_ends_exactly_on_its_last_goal(plan):
    servo, clock, _ = run_moves(plan, 0.05)
    # the slowest profile (1 x 0.229 rpm = 15.6 pulse/s) needs 263 s for the whole turn
    clock.advance(300.0)
    assert servo.value("Present Position") == plan[-1][0]
    assert servo.value("Moving") == 0
    assert servo.value("Present Velocity") == 0
