"""The tip gripper under physics, through the real dynamixel-sdk: its XL330 in current-based
position mode (Operating Mode 5) drives the two pads of a MuJoCo gripper, and what the
controller reads back (Present Position, Present Current, Moving) comes from their contacts.

Expected values come from the parts, not the code: a nut 24 mm wide stops the pads at the
angle where the config's linkage opens 24 mm; stalled on it the servo gives Goal Current;
the squeeze grows with Goal Current (force ∝ current for a DC motor); with nothing between
them the pads close all the way. A pinch whose gripper sticks open leaves the nut on the table.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler

from trunkbot.config import load_config
from trunkbot.hardware.control_table import model
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.ports import InProcessPort

mujoco = pytest.importorskip("mujoco")
from trunkbot.export.bodies import scene_bodies  # noqa: E402
from trunkbot.sim.physics import PhysicsScene, PhysicsWorld  # noqa: E402

PH = PacketHandler(2.0)
OPERATING_MODE, TORQUE_ENABLE, GOAL_CURRENT, GOAL, MOVING = 11, 64, 102, 116, 122
PRESENT_CURRENT, PRESENT_POSITION = 126, 132
GRIPPER_ID = 3
OPEN_DEG, CLOSED_DEG, OPENING_M = 60.0, -30.0, 0.06
TIP_R = 0.03  # the pads reach 1.5 tip radii (45 mm) below the tip
NUT_R = 0.012


def plumb_trunk_with_gripper(tmp_path: Path) -> Path:
    """One segment hanging straight down from the origin, an XL330 gripper at its tip."""
    p = tmp_path / "gripper.yaml"
    p.write_text(f"""name: plumb-gripper
geometry:
  segments: [{{length_m: 0.2, radius_m: 0.04}}]
  tip_radius_m: {TIP_R}
base: {{position_m: [0, 0, 0], tilt_deg: 0}}
mouth_m: [-0.05, 0, -0.1]
joints: {{default_limits: {{head_deg: [-90, 90], pitch_deg: [-90, 90]}}}}
servos:
  - {{joint: 0, role: head, id: 1, model: XM430-W350}}
  - {{joint: 0, role: pitch, id: 2, model: XM430-W350}}
gripper: {{id: {GRIPPER_ID}, model: XL330-M288, open_deg: {OPEN_DEG}, closed_deg: {CLOSED_DEG},
          goal_current_ma: 300, opening_m: {OPENING_M}}}
bus: {{baud: 1000000}}
""")
    return p


class GripRig:
    """The trunk above on the SDK's InProcessPort (virtual time, no thread): the trunk's own
    servos are never switched on (they rest as on a stand), only the gripper is driven."""

    def __init__(self, tmp_path: Path, nut: bool) -> None:
        self.cfg = load_config(plumb_trunk_with_gripper(tmp_path))
        self.clock = VirtualClock()
        self.chain = emulated_chain(self.cfg, self.clock)
        # the nut between the pads, just under the tip's sphere, on a table
        tip_z = -0.2
        centre = np.array([0.0, 0.0, tip_z - TIP_R - NUT_R - 0.001])
        foods = [("nut", centre, NUT_R, 0.005)] if nut else []
        bodies = scene_bodies(float(centre[2]) - NUT_R, -1.0, foods)
        self.world = PhysicsWorld(self.cfg, self.chain,
                                  PhysicsScene(bodies=bodies, food=0 if nut else None))
        self.port = InProcessPort(self.chain)
        assert self.port.openPort() and self.port.setBaudRate(self.cfg.bus.baud)

    def write(self, address: int, value: int, size: int) -> None:
        fn = {1: PH.write1ByteTxRx, 2: PH.write2ByteTxRx, 4: PH.write4ByteTxRx}[size]
        result, error = fn(self.port, GRIPPER_ID, address, value)
        assert result == COMM_SUCCESS and error == 0, (result, error)

    def read(self, address: int, size: int) -> int:
        fn = {1: PH.read1ByteTxRx, 2: PH.read2ByteTxRx, 4: PH.read4ByteTxRx}[size]
        value, result, _ = fn(self.port, GRIPPER_ID, address)
        assert result == COMM_SUCCESS
        bits = 8 * size
        return value - (1 << bits) if value >= 1 << (bits - 1) else value

    def hold(self, seconds: float) -> None:
        for _ in range(round(seconds / 0.01)):
            self.clock.advance(0.01)
            self.read(PRESENT_POSITION, 4)

    def start(self, goal_current_ma: int) -> None:
        """Operating Mode 5 and Goal Current, as the controller's GripperDriver sets them."""
        self.write(OPERATING_MODE, 5, 1)
        self.write(GOAL_CURRENT, goal_current_ma, 2)  # the XL330's unit is 1 mA
        self.write(TORQUE_ENABLE, 1, 1)

    def to_deg(self, deg: float) -> None:
        self.write(GOAL, 2048 + round(deg / 360.0 * 4096), 4)

    def angle_deg(self) -> float:
        return (self.read(PRESENT_POSITION, 4) - 2048) * 360.0 / 4096

    def squeeze_n(self) -> float:
        """The normal force (N) the pads press on the nut with, summed over their contacts."""
        m, d = self.world.model, self.world.data
        pads = {m.geom("gripper").id, m.geom("gripper_b").id}
        nut = m.geom("food0_nut").id
        force = np.zeros(6)
        total = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            if {int(c.geom1), int(c.geom2)} & pads and nut in (c.geom1, c.geom2):
                mujoco.mj_contactForce(m, d, i, force)
                total += abs(force[0])
        return total / 2.0  # each pad's squeeze: the two press alike from opposite sides


def width_angle_deg(width_m: float) -> float:
    """The config's linkage: the gap is linear in the angle, 0 at closed_deg."""
    return CLOSED_DEG + width_m / OPENING_M * (OPEN_DEG - CLOSED_DEG)


def close(rig: GripRig, goal_current_ma: int) -> tuple[float, int, int]:
    rig.start(goal_current_ma)
    rig.to_deg(OPEN_DEG)
    rig.hold(0.5)
    assert rig.angle_deg() == pytest.approx(OPEN_DEG, abs=2.0)
    rig.to_deg(CLOSED_DEG)  # closing commands fully closed; the food stops the pads
    rig.hold(1.0)
    return rig.angle_deg(), rig.read(PRESENT_CURRENT, 2), rig.read(MOVING, 1)


def test_the_pads_stall_on_a_nut_at_goal_current(tmp_path):
    rig = GripRig(tmp_path, nut=True)
    angle, current, moving = close(rig, 300)
    assert moving == 0
    assert angle == pytest.approx(width_angle_deg(2 * NUT_R), abs=3.0)
    assert abs(current) == pytest.approx(300, rel=0.1)  # pushing with Goal Current (closing: -)
    nut = rig.world.data.xpos[rig.world.model.body("food0_nut").id]
    assert abs(nut[0]) < 0.005 and abs(nut[1]) < 0.005  # squeezed in place, not pushed away


def test_with_nothing_between_them_the_pads_close_all_the_way(tmp_path):
    rig = GripRig(tmp_path, nut=False)
    angle, current, moving = close(rig, 300)
    assert moving == 0
    assert angle == pytest.approx(CLOSED_DEG, abs=3.0)  # the controller's "missed"
    assert abs(current) < 0.8 * 300  # and short of the holding current
    assert rig.world.finger_gap_m() == pytest.approx(0.0, abs=0.002)


def test_goal_current_sets_the_grip_force(tmp_path):
    forces = {}
    for ma in (150, 450):
        rig = GripRig(tmp_path, nut=True)
        _, current, _ = close(rig, ma)
        assert abs(current) == pytest.approx(ma, rel=0.1)
        forces[ma] = rig.squeeze_n()
    assert forces[450] / forces[150] == pytest.approx(3.0, rel=0.2)  # force ∝ current
    # the datasheet's torque constant through the linkage (the gap opens OPENING_M over
    # open−closed): F = kt·I / (d gap / d angle), less the gear train's friction
    xl330 = model("XL330-M288")
    kt = xl330.stall_torque_nm / xl330.stall_current_a
    per_rad = OPENING_M / np.radians(OPEN_DEG - CLOSED_DEG)
    assert forces[450] == pytest.approx(kt * 0.45 / per_rad, rel=0.1)


def _feed(args: list[str], tmp_path: Path) -> tuple[int, dict, str]:
    res = subprocess.run([sys.executable, "-m", "trunkbot", "feed", *args, "--dry-run",
                          "--json", "--no-progress"], capture_output=True, text=True,
                         timeout=600, cwd=tmp_path)
    return res.returncode, json.loads(res.stdout), res.stderr


@pytest.mark.parametrize("physics", [True, False])
def test_a_pinch_with_the_gripper_stuck_open_does_not_lift_the_nut(tmp_path, physics):
    """``--fault jam:41@2``: the gripper's gear train jams once it has opened (the run opens
    it first, before the motion; the pinch closes later). Pushing against the jam it draws
    Goal Current, so its own check sees a grip; the nut is not lifted all the same."""
    code, out, err = _feed(["nut", "--scene", "table", "--fault", "jam:41@2",
                            *(["--physics"] if physics else [])], tmp_path)
    assert code == 6, err
    ex = out["executed"]
    assert ex["completed"]
    (check,) = ex["gripper"]
    assert check["angle_deg"] == pytest.approx(60.0, abs=3.0)  # still open
    assert not ex["reached_mouth"] and not out["ok"]
    assert "not eaten" in err or "never brought it to the mouth" in err
    if physics:  # the contacts' verdict: never lifted
        assert not ex["grasped"]
        food = ex["physics"]["food"]
        assert food["fate"] in ("untouched", "slipped")
        assert food["final_m"][2] == pytest.approx(-0.628, abs=0.005)  # still on the table


def test_a_physics_pinch_lifts_the_nut_by_its_pads_to_the_mouth(tmp_path):
    """The README's nut feed under physics: the pads close on the nut at its width, the
    servo holds it with Goal Current, and the nut, moved only by contacts, reaches the mouth."""
    code, out, err = _feed(["nut", "--scene", "table", "--physics"], tmp_path)
    assert code == 0, err
    ex = out["executed"]
    (check,) = ex["gripper"]
    assert check["result"] == "holding"
    # the default trunk's gripper: open 60°, closed -30°, 60 mm apart open; the nut is 24 mm
    assert check["angle_deg"] == pytest.approx(-30.0 + 24 / 60 * 90.0, abs=3.0)
    assert check["current_ma"] == pytest.approx(300.0, rel=0.1)
    food = ex["physics"]["food"]
    assert food["fate"] == "held" and food["eaten"]
    assert food["to_mouth_min_m"] <= 0.04  # the mouth's tolerance (docs/physics.md)
    assert out["ok"]
