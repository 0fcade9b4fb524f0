"""The physics emulator through the real dynamixel-sdk: servos that carry weight behave like
X-series servos carrying weight (current, steady-state error, Overload), and feeds that a real
trunk could not do fail with the reason (exit 5 or 6).

Expected values are physics, not the code: a horizontal segment loads its head servo with
m·g·l/2, a plumb one with nothing; the firmware's P loop leaves an error ∝ load / P gain.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from _helpers import one_joint
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from trunkbot.behaviors.foods import data_path
from trunkbot.config import load_config
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.ports import InProcessPort, open_virtual_bus

pytest.importorskip("mujoco")
from trunkbot.sim.physics import PhysicsWorld

pytestmark = pytest.mark.usefixtures("patient_sdk", "quick_thread_switches")

PH = PacketHandler(2.0)
TORQUE_ENABLE, HW_ERROR, P_GAIN, GOAL, PRESENT_CURRENT, PRESENT_POSITION = 64, 70, 84, 116, \
    126, 132
OVERLOAD = 0x20


class Rig:
    """A physics chain of ``config`` behind a pty, and the SDK's port on it."""

    def __init__(self, config: Path, in_process: bool = False) -> None:
        self.in_process = in_process  # the SDK on InProcessPort: no pty thread to starve
        self.cfg = load_config(config)
        self.clock = VirtualClock()
        self.chain = emulated_chain(self.cfg, self.clock)
        self.world = PhysicsWorld(self.cfg, self.chain)

    def __enter__(self) -> Rig:
        if self.in_process:
            self._ctx = None
            self.port = InProcessPort(self.chain)
            assert self.port.openPort() and self.port.setBaudRate(self.cfg.bus.baud)
            return self
        self._ctx = open_virtual_bus(self.chain)
        self._bus = self._ctx.__enter__()
        self.port = PortHandler(self._bus.port)
        assert self.port.openPort() and self.port.setBaudRate(self.cfg.bus.baud)
        return self

    def __exit__(self, *exc: object) -> None:
        self.port.closePort()
        if self._ctx is not None:
            self._ctx.__exit__(*exc)

    def write(self, sid: int, address: int, value: int, size: int) -> None:
        fn = {1: PH.write1ByteTxRx, 2: PH.write2ByteTxRx, 4: PH.write4ByteTxRx}[size]
        result, error = fn(self.port, sid, address, value)
        assert result == COMM_SUCCESS and error == 0, (result, error)

    def read(self, sid: int, address: int, size: int) -> int:
        fn = {1: PH.read1ByteTxRx, 2: PH.read2ByteTxRx, 4: PH.read4ByteTxRx}[size]
        for _ in range(3):  # a loaded machine can starve the pty thread past the SDK's timeout
            value, result, _ = fn(self.port, sid, address)
            if result == COMM_SUCCESS:
                break
        assert result == COMM_SUCCESS
        bits = 8 * size
        return value - (1 << bits) if value >= 1 << (bits - 1) else value  # signed

    def hold(self, seconds: float) -> None:
        """Let virtual time pass in 10 ms steps, reading as a controller would."""
        for _ in range(round(seconds / 0.01)):
            self.clock.advance(0.01)
            self.read(1, PRESENT_POSITION, 4)


def held_current(tmp_path: Path, tilt_deg: float) -> float:
    with Rig(one_joint(tmp_path, tilt_deg)) as rig:
        rig.write(1, TORQUE_ENABLE, 1, 1)
        rig.write(2, TORQUE_ENABLE, 1, 1)
        rig.hold(1.0)
        samples = []
        for _ in range(20):
            rig.hold(0.01)
            samples.append(rig.read(1, PRESENT_CURRENT, 2))
        return abs(float(np.mean(samples)))


def test_horizontal_segment_draws_more_current_than_plumb(tmp_path):
    horizontal = held_current(tmp_path, 90.0)  # the segment sticks out along +x
    plumb = held_current(tmp_path, 0.0)  # it hangs straight down
    # m·g·l/2 = 0.59 N·m on an XM430-W350 (4.1 N·m at 2.3 A): ~0.33 A = ~120 units of 2.69 mA
    assert horizontal > 60
    assert plumb < horizontal / 4


def steady_error(tmp_path: Path, p_gain: int) -> float:
    with Rig(one_joint(tmp_path, 90.0)) as rig:
        rig.write(1, P_GAIN, p_gain, 2)  # RAM: an SDK write with torque on or off
        rig.write(1, TORQUE_ENABLE, 1, 1)
        rig.write(2, TORQUE_ENABLE, 1, 1)
        rig.write(1, GOAL, 2048, 4)  # hold the segment horizontal against gravity
        rig.hold(2.0)
        return abs(rig.read(1, GOAL, 4) - rig.read(1, PRESENT_POSITION, 4))


def test_raising_position_p_gain_shrinks_steady_state_error(tmp_path):
    soft, stiff = steady_error(tmp_path, 400), steady_error(tmp_path, 3200)
    # the firmware's P loop: error ≈ load / (stall torque · P/128 / 885) pulses -> ~41 at
    # P=400, ~5 at P=3200 (friction blurs it by a few)
    assert soft > 20
    assert stiff < soft / 3


def test_a_load_beyond_stall_latches_overload_and_the_segment_drops(tmp_path):
    # 8 kg at 10 cm: 7.8 N·m, nearly twice the XM430-W350's stall torque
    with Rig(one_joint(tmp_path, 90.0, mass_kg=8.0)) as rig:
        rig.write(1, TORQUE_ENABLE, 1, 1)
        rig.write(2, TORQUE_ENABLE, 1, 1)
        rig.hold(0.5)
        assert rig.read(1, HW_ERROR, 1) == 0  # not yet: the output must stay saturated
        rig.hold(2.0)
        assert rig.read(1, HW_ERROR, 1) & OVERLOAD
        assert rig.read(1, TORQUE_ENABLE, 1) == 0  # Shutdown's default includes Overload
        assert abs(rig.read(1, PRESENT_POSITION, 4) - 2048) > 500  # limp: it fell


def test_identical_inputs_give_identical_results(tmp_path):
    def trace() -> list[int]:
        with Rig(one_joint(tmp_path, 60.0), in_process=True) as rig:
            rig.write(1, TORQUE_ENABLE, 1, 1)
            rig.write(2, TORQUE_ENABLE, 1, 1)
            out = []
            for k in range(30):
                rig.write(1, GOAL, 2048 + 10 * k, 4)
                rig.write(2, GOAL, 2048 - 5 * k, 4)
                rig.hold(0.02)
                out += [rig.read(1, PRESENT_POSITION, 4), rig.read(2, PRESENT_CURRENT, 2)]
            return out

    first = trace()
    assert first == trace()
    assert len(set(first[::2])) > 10  # it moved


def _feed(args: list[str], tmp_path: Path) -> tuple[int, dict, str]:
    res = subprocess.run([sys.executable, "-m", "trunkbot", "feed", *args, "--dry-run",
                          "--physics", "--json", "--no-progress"], capture_output=True,
                         text=True, timeout=600, cwd=tmp_path)
    return res.returncode, json.loads(res.stdout), res.stderr


def test_servos_too_weak_for_their_trunk_sag_and_stop(tmp_path):
    """prototype8 with XL330s (0.52 N·m) instead of its XM430/XL430s, reaching out high (the
    load-aware planner keeps nearer, lower feeds light enough that this trunk sags without
    stopping: the food is then missed, exit 6)."""
    weak = tmp_path / "weak.yaml"
    text = data_path("prototype8.yaml").read_text()
    weak.write_text(text.replace("XM430-W350", "XL330-M288").replace("XL430-W250",
                                                                     "XL330-M288"))
    code, out, err = _feed(["nut", "--at", "0.35", "0.0", "-0.30", "--config", str(weak)],
                           tmp_path)
    assert code == 5, err
    ex = out["executed"]
    assert not ex["completed"]
    assert "tracking error" in ex["stopped"] or "Overload" in ex["stopped"]
    assert ex["physics"]["tip_sag_max_m"] > 0.05
    assert "stopped:" in err


def test_a_ten_times_heavier_cabbage_is_not_eaten(tmp_path):
    scene = tmp_path / "heavy.yaml"
    spec = yaml.safe_load(data_path("scenes", "table.yaml").read_text())
    cabbage = next(item for item in spec["items"] if item["kind"] == "cabbage")
    cabbage["mass_kg"] = 4.0  # the book's cabbage is 0.4 kg
    scene.write_text(yaml.safe_dump(spec))
    z0 = cabbage["position_m"][2]
    code, out, err = _feed(["cabbage", "--scene", str(scene)], tmp_path)
    assert code in (5, 6), err
    food = out["executed"]["physics"]["food"]
    assert not food["eaten"]
    assert food["fate"] in ("slipped", "dropped", "untouched")
    assert not out["ok"]
    # moved only by contacts: a cabbage the trunk never lifted is on the table, or (pushed by
    # the sized default trunk's stronger servos) fell off it, never higher
    if food["fate"] == "untouched":
        assert food["final_m"][2] == pytest.approx(z0, abs=0.005)
    if food["fate"] == "slipped":
        assert food["final_m"][2] <= -0.58 + 0.005


def pushed_food(tmp_path: Path, pitch_goal_deg: float) -> float:
    """How far (m) a nut on a table moves while a horizontal segment swings sideways."""
    from trunkbot.export.bodies import scene_bodies
    from trunkbot.sim.physics import PhysicsScene

    cfg = load_config(one_joint(tmp_path, 90.0, mass_kg=0.2))
    clock = VirtualClock()
    chain = emulated_chain(cfg, clock)
    # the tip's sphere (r 2 cm) at (0.2, 0, 0); the nut (r 1.2 cm) on a table 2 cm lower, on
    # the elephant's right where pitch > 0 swings the tip
    start = np.array([0.2, -0.07, -0.008])
    scene = PhysicsScene(bodies=scene_bodies(-0.02, -1.0, [("nut", start, 0.012, 0.005)]),
                         food=0)
    world = PhysicsWorld(cfg, chain, scene)
    port = InProcessPort(chain)
    assert port.openPort() and port.setBaudRate(cfg.bus.baud)
    for sid in (1, 2):
        assert PH.write1ByteTxRx(port, sid, TORQUE_ENABLE, 1)[0] == COMM_SUCCESS
    goal = 2048 + round(pitch_goal_deg / 360.0 * 4096)
    assert PH.write4ByteTxRx(port, 2, GOAL, goal)[0] == COMM_SUCCESS
    for _ in range(150):
        clock.advance(0.01)
        PH.read4ByteTxRx(port, 2, PRESENT_POSITION)
    port.closePort()
    food = world.data.xpos[world.model.body("food0_nut").id]
    return float(np.linalg.norm(food - start))


def test_food_moves_only_when_the_trunk_touches_it(tmp_path):
    assert pushed_food(tmp_path, 40.0) > 0.01  # swung through it: pushed away
    assert pushed_food(tmp_path, -40.0) < 0.001  # swung away from it: it lies still


def test_food_fates_dropped_and_eaten(tmp_path):
    """The monitor's verdicts: food that leaves the table and falls back is dropped; food that
    comes, off the table, within the mouth's tolerance is eaten and stays in the mouth. (The
    test lifts the food by hand: the fate rules, not the grasp, are under test.)"""
    from trunkbot.export.bodies import scene_bodies
    from trunkbot.sim.physics import PhysicsScene

    def world_with_apple(mouth):
        cfg = load_config(one_joint(tmp_path, 0.0))
        chain = emulated_chain(cfg, VirtualClock())
        rest = np.array([0.3, 0.0, 0.04])  # on a table at z = 0, far from the hanging segment
        scene = PhysicsScene(bodies=scene_bodies(0.0, 0.1, [("apple", rest, 0.04, 0.18)]),
                             food=0, mouth=np.asarray(mouth, dtype=float))
        return chain, PhysicsWorld(cfg, chain, scene)

    def lift_to(chain, world, z, seconds):
        adr = world.model.jnt_qposadr[world.model.body_jntadr[world.monitor.food_body]]
        world.data.qpos[adr + 2] = z
        for _ in range(round(seconds / 0.01)):
            chain.clock.advance(0.01)
            chain.servos[0].read(132, 4)
        return world.report()["food"]

    chain, world = world_with_apple(mouth=[-1.0, 0.0, 0.0])
    food = lift_to(chain, world, 0.2, 1.0)
    assert food["fate"] == "dropped" and not food["eaten"]
    assert food["final_m"][2] == pytest.approx(0.04, abs=0.005)  # back on the table

    chain, world = world_with_apple(mouth=[0.3, 0.0, 0.2])
    food = lift_to(chain, world, 0.2, 1.0)
    assert food["eaten"] and food["fate"] == "held"
    assert food["final_m"][2] > 0.15  # the mouth holds it
