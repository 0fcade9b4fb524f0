"""The shared servo data: the e-manual's figures, the load model reading them, and the
dual-axis servos (2XL430-W250, 2XC430-W250) served by the emulator and driven by the real SDK.

Expected values are typed in from the ROBOTIS e-manual pages (emanual.robotis.com/docs/en/dxl/x/
<model>/, Specifications and Control Table), never computed by the code under test.
"""

from __future__ import annotations

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from trunkbot.behaviors import load
from trunkbot.config import parse_config
from trunkbot.errors import ConfigError
from trunkbot.hardware.control_table import MODELS, model
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.ports import open_virtual_bus

pytestmark = pytest.mark.usefixtures("patient_sdk")

# model -> (Weight kg, stall torque N·m and current A at the recommended voltage V,
#           no-load speed rpm there, input voltage range V, model number)
EMANUAL = {
    "XL430-W250": (0.0572, 1.4, 1.3, 11.1, 57, (6.5, 12.0), 1060),
    "2XL430-W250": (0.0982, 1.4, 1.3, 11.1, 57, (6.5, 12.0), 1090),
    "2XC430-W250": (0.102, 1.8, 1.4, 12.0, 64, (6.5, 14.8), 1160),
    "XM430-W350": (0.082, 4.1, 2.3, 12.0, 46, (10.0, 14.8), 1020),
    "XM430-W210": (0.082, 3.0, 2.3, 12.0, 77, (10.0, 14.8), 1030),
    "XM540-W150": (0.165, 7.3, 4.4, 12.0, 53, (10.0, 14.8), 1130),
    "XM540-W270": (0.165, 10.6, 4.4, 12.0, 30, (10.0, 14.8), 1120),
    "XL330-M288": (0.018, 0.52, 1.47, 5.0, 103, (3.7, 6.0), 1200),
    "XC330-M288": (0.023, 0.93, 1.80, 5.0, 81, (3.7, 6.0), 1240),
}


@pytest.mark.parametrize("name", sorted(EMANUAL))
def test_figures_are_the_emanuals(name: str) -> None:
    mass, stall, current, volts, speed, vrange, number = EMANUAL[name]
    spec = model(name)
    assert spec.mass_kg == pytest.approx(mass)
    assert spec.stall_torque_nm == pytest.approx(stall)
    assert spec.stall_current_a == pytest.approx(current)
    assert spec.rated_voltage_v == pytest.approx(volts)
    assert spec.no_load_speed_rpm == pytest.approx(speed)
    assert spec.input_voltage_v == pytest.approx(vrange)
    assert spec.model_number == number
    assert spec.emanual.startswith("https://emanual.robotis.com/docs/en/dxl/x/")
    assert name.lower() in spec.emanual


def test_every_model_is_in_the_test() -> None:
    assert set(MODELS) == set(EMANUAL)


def _config(models: list[tuple[str, str]], structure: float = 0.0) -> object:
    servos = []
    for j, (head, pitch) in enumerate(models):
        servos += [{"joint": j, "role": "head", "id": 2 * j + 1, "model": head},
                   {"joint": j, "role": "pitch", "id": 2 * j + 2, "model": pitch}]
    raw = {"geometry": {"segments": [{"length_m": 0.1, "radius_m": 0.03}] * len(models),
                        "tip_radius_m": 0.02},
           "servos": servos, "mass": {"structure_kg_per_m": structure}}
    return parse_config(raw, "test.yaml")


def test_load_model_masses_are_the_emanuals() -> None:
    pairs = [("XM540-W270", "XM540-W150"), ("XM430-W350", "XL430-W250"),
             ("2XL430-W250", "2XL430-W250"), ("2XC430-W250", "2XC430-W250"),
             ("XC330-M288", "XL330-M288")]
    masses = load.segment_masses(_config(pairs))
    # a dual-axis body is one joint's two axes: its Weight once, not twice
    assert masses == pytest.approx([0.165 + 0.165, 0.082 + 0.0572, 0.0982, 0.102, 0.023 + 0.018])
    stall = load.stall_torques(_config(pairs))
    assert stall[0].tolist() == pytest.approx([10.6, 7.3])
    assert stall[4].tolist() == pytest.approx([0.93, 0.52])


def test_a_dual_axis_body_drives_one_joint() -> None:
    with pytest.raises(ConfigError, match=r"servos\[0\]\.model.*2XL430-W250.*both"):
        _config([("2XL430-W250", "XL430-W250")])


# addresses from the e-manual's X-series control table
ID, BAUD_RATE, GOAL_CURRENT, GOAL_POSITION, PRESENT_LOAD = 7, 8, 102, 116, 126
ERR_LIMIT, ERR_ACCESS = 6, 7
PH = PacketHandler(2.0)
DUAL = [(1, "2XL430-W250"), (2, "2XL430-W250"), (3, "2XC430-W250"), (4, "2XC430-W250"),
        (5, "XM540-W270"), (6, "XM540-W150")]


@pytest.fixture
def port():
    chain = Chain.from_servo_map(DUAL, baud=1_000_000, clock=VirtualClock())
    with open_virtual_bus(chain) as bus:
        port = PortHandler(bus.port)
        assert port.openPort()
        assert port.setBaudRate(1_000_000)
        yield port
        port.closePort()


def _ping(port, servo_id: int) -> tuple[int, int, int]:
    """A ping, tried again after a timeout (what the bus does: a loaded machine can delay the
    emulator's thread past the SDK's wall-clock timeout)."""
    for _ in range(3):
        number, result, error = PH.ping(port, servo_id)
        if result == COMM_SUCCESS:
            break
    return number, result, error


def test_each_axis_answers_with_its_model_number(port) -> None:
    numbers = {}
    for servo_id, _ in DUAL:
        number, result, error = _ping(port, servo_id)
        assert result == COMM_SUCCESS and error == 0
        numbers[servo_id] = number
    assert numbers == {1: 1090, 2: 1090, 3: 1160, 4: 1160, 5: 1120, 6: 1130}


def test_each_axis_has_its_own_goal(port) -> None:
    assert PH.write4ByteTxRx(port, 1, GOAL_POSITION, 1000)[0] == COMM_SUCCESS
    assert PH.write4ByteTxRx(port, 2, GOAL_POSITION, 3000)[0] == COMM_SUCCESS
    assert PH.read4ByteTxRx(port, 1, GOAL_POSITION)[0] == 1000
    assert PH.read4ByteTxRx(port, 2, GOAL_POSITION)[0] == 3000
    # no current sensor: Present Load, and no Goal Current to write
    assert PH.read2ByteTxRx(port, 1, PRESENT_LOAD)[1] == COMM_SUCCESS
    assert PH.write2ByteTxRx(port, 1, GOAL_CURRENT, 10)[1] == ERR_ACCESS


def test_one_baud_rate_for_both_axes(port) -> None:
    assert PH.write1ByteTxRx(port, 3, BAUD_RATE, 1)[0] == COMM_SUCCESS  # 57,600 bps
    assert port.setBaudRate(57_600)
    number, result, _ = _ping(port, 4)  # the other axis of the same body moved with it
    assert result == COMM_SUCCESS and number == 1160
    assert PH.ping(port, 1)[1] != COMM_SUCCESS  # another body stays at 1 Mbps


def test_both_axes_cannot_share_an_id(port) -> None:
    result, error = PH.write1ByteTxRx(port, 1, ID, 2)
    assert result == COMM_SUCCESS and error == ERR_LIMIT
    assert PH.write1ByteTxRx(port, 1, ID, 9) == (COMM_SUCCESS, 0)  # any other id is fine
    assert _ping(port, 9)[0] == 1090
