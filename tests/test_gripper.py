"""The tip gripper: config, schedule, plan JSON, motion-file column, the emulated gripper
through the real SDK, the wait at the close (holding vs. missed, exit 6) and the kinematic
simulator holding a pinch only while the fingers are closed."""

from __future__ import annotations

import json

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from trunkbot.behaviors.feeding import holding_frame, plan_feed
from trunkbot.behaviors.foods import load_scene
from trunkbot.behaviors.grasp import contact_points
from trunkbot.behaviors.gripper_plan import CLOSE_S, add_gripper
from trunkbot.cli import main
from trunkbot.commands._motion_args import exit_code
from trunkbot.config import load_config, parse_config
from trunkbot.errors import ConfigError, ExitCode
from trunkbot.execute import Target, run_trajectory
from trunkbot.gripper import close_ends
from trunkbot.model import TrunkModel
from trunkbot.motion.motion_file import read_motion
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.gripper import FoodAtTip, place_object
from trunkbot.sim.ports import open_virtual_bus
from trunkbot.sim.world import SceneSpec, simulate

pytestmark = pytest.mark.usefixtures("patient_sdk")


def _raw(gripper: dict) -> dict:
    return {"geometry": {"segments": [{"length_m": 0.1, "radius_m": 0.03}],
                         "tip_radius_m": 0.02},
            "servos": [{"joint": 0, "role": "head", "id": 1},
                       {"joint": 0, "role": "pitch", "id": 2}], "gripper": gripper}


def test_gripper_config() -> None:
    cfg = parse_config(_raw({"id": 3, "open_deg": 60, "closed_deg": -30,
                             "goal_current_ma": 300}), "g.yaml")
    g = cfg.gripper
    assert (g.id, g.model, g.goal_current_ma) == (3, "XL330-M288", 300)
    # the gap is linear in the angle: fully open 60 mm at 60°, touching at -30°
    assert g.width_at_rad(np.radians(15)) == pytest.approx(0.03)
    assert np.degrees(g.angle_for_width_rad(0.024)) == pytest.approx(6.0)
    assert load_config().gripper is not None  # on by default for the shipped trunks


@pytest.mark.parametrize(("gripper", "match"), [
    ({"id": 2, "open_deg": 60, "closed_deg": -30, "goal_current_ma": 300}, "gripper.id"),
    ({"id": 3, "model": "XL430-W250", "open_deg": 60, "closed_deg": -30,
      "goal_current_ma": 300}, "gripper.model.*Goal Current"),
    ({"id": 3, "open_deg": 60, "closed_deg": -30, "goal_current_ma": 5000},
     "gripper.goal_current_ma"),
])
def test_bad_gripper_config_is_refused(gripper, match) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_config(_raw(gripper), "g.yaml")


def test_plan_json_has_the_gripper_schedule(capsys, tmp_path) -> None:
    out_csv = tmp_path / "nut.csv"
    assert main(["plan", "nut", "--scene", "table", "--json", "--out", str(out_csv)]) == 0
    out = json.loads(capsys.readouterr().out)
    keys = {k["name"]: k["t_s"] for k in out["key_poses"]}
    actions = [e["action"] for e in out["gripper"]]
    assert actions == ["open", "close", "open"]
    close = out["gripper"][1]["t_s"]
    assert close == pytest.approx(keys["grasp"] + CLOSE_S, abs=1e-5)
    assert keys["above the food"] < keys["grasp"] < close
    assert out["gripper"][2]["t_s"] > close
    # the motion file carries the gripper column, in degrees
    header = out_csv.read_text().splitlines()[2].split(",")
    assert "gripper_deg" in header
    _, traj = read_motion(out_csv)
    assert traj.gripper is not None
    assert np.degrees(traj.gripper.max()) == pytest.approx(60.0, abs=1e-4)
    assert np.degrees(traj.gripper.min()) == pytest.approx(-30.0, abs=1e-4)
    # the trunk holds still while the fingers close
    still = traj.slice(keys["grasp"], close)
    assert np.ptp(still.angles, axis=0).max() < 1e-9


def test_a_wrap_leaves_the_gripper_open(capsys) -> None:
    assert main(["plan", "apple", "--scene", "table", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [e["action"] for e in out["gripper"]] == ["open"]


# -- the emulated gripper through the SDK ------------------------------------------------------
OPERATING_MODE, TORQUE_ENABLE, GOAL_CURRENT, GOAL_POSITION = 11, 64, 102, 116
MOVING, PRESENT_CURRENT, PRESENT_POSITION = 122, 126, 132
PH = PacketHandler(2.0)


@pytest.mark.parametrize("width", [0.024, None])
def test_emulated_gripper_stalls_on_an_object(width) -> None:
    g = load_config().gripper
    chain = Chain.from_servo_map([(g.id, g.model)], baud=1_000_000, clock=VirtualClock())
    place_object(chain.servo(g.id), g, width)
    with open_virtual_bus(chain) as bus:
        port = PortHandler(bus.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        try:
            assert PH.write1ByteTxRx(port, g.id, OPERATING_MODE, 5) == (COMM_SUCCESS, 0)
            assert PH.write2ByteTxRx(port, g.id, GOAL_CURRENT, 300) == (COMM_SUCCESS, 0)
            assert PH.write1ByteTxRx(port, g.id, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
            open_t, closed_t = 2048 + 60 * 4096 // 360, 2048 - 30 * 4096 // 360
            PH.write4ByteTxRx(port, g.id, GOAL_POSITION, open_t)
            chain.clock.advance(3.0)
            PH.write4ByteTxRx(port, g.id, GOAL_POSITION, closed_t)
            chain.clock.advance(3.0)
            assert PH.read1ByteTxRx(port, g.id, MOVING)[0] == 0
            pos = PH.read4ByteTxRx(port, g.id, PRESENT_POSITION)[0]
            current = PH.read2ByteTxRx(port, g.id, PRESENT_CURRENT)[0]
            current = current - 65536 if current > 32767 else current
        finally:
            port.closePort()
    if width is None:  # nothing between the fingers: fully closed
        assert pos == closed_t
        assert abs(current) < 150
    else:  # 24 mm of a 60 mm opening over 90°: stopped at 6°, pushing with Goal Current
        assert (pos - 2048) * 360 / 4096 == pytest.approx(6.0, abs=0.1)
        assert abs(current) == 300


# -- execution: hold, or stop with exit 6 --------------------------------------------------------
@pytest.fixture(scope="module")
def nut_plan():
    cfg = load_config()
    model = TrunkModel(cfg)
    plan = add_gripper(plan_feed(model, "nut", scene=load_scene("table")), cfg.gripper,
                       cfg.bus.rate_hz)
    return cfg, model, plan


def _until_after_close(plan, cfg):
    end = close_ends(plan.trajectory, cfg.gripper)[0]
    return plan.trajectory.slice(0.0, end + 0.5)


def test_a_gripper_that_closes_on_nothing_stops_the_feed(nut_plan) -> None:
    cfg, _, plan = nut_plan
    ex = run_trajectory(cfg, _until_after_close(plan, cfg), Target(dry_run=True),
                        dry_run_start=plan.trajectory.angles[0], check_grip=True)
    assert not ex.report.completed
    assert ex.report.gripper_missed
    assert exit_code(ex) == ExitCode.NOT_EATEN == 6
    assert "missed the food" in ex.report.stopped and "closed fully" in ex.report.stopped
    assert ex.gripper_checks[-1]["result"] == "missed"


def test_a_gripper_at_the_food_holds_it(nut_plan) -> None:
    cfg, model, plan = nut_plan

    def food(chain):
        FoodAtTip(chain, model, cfg.gripper, plan.food_start_m, plan.food.radius_m)

    ex = run_trajectory(cfg, _until_after_close(plan, cfg), Target(dry_run=True),
                        dry_run_start=plan.trajectory.angles[0], on_chain=food,
                        check_grip=True)
    assert ex.report.completed, ex.report.stopped
    check = ex.gripper_checks[-1]
    assert check["result"] == "holding"
    assert check["current_ma"] >= 0.8 * cfg.gripper.goal_current_ma


def test_the_simulator_holds_a_pinch_only_while_the_fingers_are_closed(nut_plan) -> None:
    cfg, model, plan = nut_plan
    traj = plan.trajectory
    scene = SceneSpec(food_position=plan.food_start_m, food_radius_m=plan.food.radius_m,
                      mouth=plan.mouth_m, table=plan.table, grasp="pinch",
                      grasp_points=tuple(int(k) for k in contact_points(model, "pinch")),
                      carry_point=holding_frame(model, "pinch"))
    gaps = np.array([cfg.gripper.width_at_rad(a) for a in traj.gripper])
    closed = simulate(model, traj.times, traj.angles, scene, (traj.times, gaps))
    assert closed.grasped and closed.reached_mouth
    wide_open = simulate(model, traj.times, traj.angles, scene,
                         (traj.times, np.full(traj.times.size, cfg.gripper.opening_m)))
    assert not wide_open.grasped and not wide_open.reached_mouth


def test_replay_plays_the_gripper_column_and_an_older_file_leaves_it(nut_plan, tmp_path) -> None:
    from trunkbot.motion.motion_file import MotionMeta, write_motion
    cfg, _, plan = nut_plan
    part = _until_after_close(plan, cfg)
    with_col, without = tmp_path / "with.csv", tmp_path / "without.csv"
    meta = MotionMeta.for_trunk(cfg, source="test", rate_hz=cfg.bus.rate_hz)
    write_motion(with_col, meta, part)
    lines = with_col.read_text().splitlines()
    col = lines[2].split(",").index("gripper_deg")
    without.write_text("\n".join(",".join(c for k, c in enumerate(ln.split(",")) if k != col)
                                 if i >= 2 else ln for i, ln in enumerate(lines)) + "\n")
    played = {}
    for name, path in (("with", with_col), ("without", without)):
        _, traj = read_motion(path)
        ex = run_trajectory(cfg, traj, Target(dry_run=True), dry_run_start=traj.angles[0])
        assert ex.report.completed, ex.report.stopped  # a replay plays, it checks no grip
        played[name] = (ex.chain.servo(cfg.gripper.id).position - 2048) * 360 / 4096
    assert played["with"] == pytest.approx(cfg.gripper.closed_deg, abs=0.5)  # it closed
    assert played["without"] == pytest.approx(0.0, abs=0.5)  # left where it was (power-up)


@pytest.mark.parametrize("with_gripper", [True, False])
def test_check_includes_the_gripper(with_gripper, capsys) -> None:
    cfg = load_config()
    servo_map = [(s.id, s.model) for s in cfg.servos]
    if with_gripper:
        servo_map.append((cfg.gripper.id, cfg.gripper.model))
    chain = Chain.from_servo_map(servo_map, baud=cfg.bus.baud, clock=VirtualClock())
    with open_virtual_bus(chain) as vb:
        code = main(["check", "--port", vb.port, "--json", "--apply"])
        capsys.readouterr()
        code = main(["check", "--port", vb.port, "--json"])
    out = json.loads(capsys.readouterr().out)
    if with_gripper:
        assert out["gripper"]["status"] == "ok" and code == 0, out["problems"]
    else:
        assert out["gripper"]["status"] == "missing" and code == 1
        assert any("the gripper" in p for p in out["problems"])
