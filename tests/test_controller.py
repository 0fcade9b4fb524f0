"""The control loop over the real SDK and the emulated chain on a pseudo-terminal.

Each test checks what the servos *received* (the emulator logs every goal), not what the
controller meant to send.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import trunkbot
from trunkbot.commands._output import next_step
from trunkbot.controller import Controller, ControllerSettings
from trunkbot.dry_run import dry_run_bus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.motion.timing import joint_limits
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.sim.faults import parse_fault_spec

TRUNK = trunkbot.load()
CFG = TRUNK.config
N = CFG.n_joints
SPEED = joint_limits(CFG).velocity  # (N, 2) rad/s


def smooth_move(start: np.ndarray, end: np.ndarray, duration: float, name: str = "move",
                rate: float = 100.0) -> Trajectory:
    t = np.linspace(0.0, duration, int(duration * rate) + 1)
    s = t / duration
    s = s * s * (3 - 2 * s)
    return Trajectory(t, start[None] + s[:, None, None] * (end - start)[None],
                      (Phase(name, 0.0, duration),))


def controller(dr, **settings) -> Controller:
    return Controller(dr.bus, dr.joint_map, dr.clock, max_speed_rad_s=SPEED,
                      settings=ControllerSettings(**settings))


def received_ticks(chain) -> dict[int, np.ndarray]:
    return {sid: np.array([g for _, g in goals]) for sid, goals in chain.received_goals.items()}


def reached_pose() -> np.ndarray:
    res = TRUNK.reach([0.3, 0.1, -0.5])
    assert res.converged
    return res.angles


def test_eases_in_from_the_present_pose_without_a_jump():
    start = np.zeros((N, 2))
    start[:, 0] = math.radians(-20)  # the servos sit here; the motion starts straight
    target = reached_pose()
    with dry_run_bus(CFG, start_angles=start) as dr:
        present0 = dr.bus.read_present().copy()
        report = controller(dr).run(smooth_move(np.zeros((N, 2)), target, 2.0))
        goals = received_ticks(dr.chain)
    assert report.completed, report.stopped
    assert report.ease_in_s > 0.5
    jm = JointMap.from_config(CFG)
    for k, sid in enumerate(jm.ids):
        g = goals[int(sid)]
        # torque on safely wrote the present position first; every later goal is a small step
        assert abs(int(g[0]) - int(present0[k])) <= 1
        max_step = SPEED.reshape(-1)[k] * 0.01 * 4096 / (2 * math.pi) + 1.0
        assert np.abs(np.diff(g.astype(float))).max() <= max_step
    final = report.telemetry.present[-1]
    assert np.degrees(np.abs(final - target)).max() < 0.5


def test_no_goal_outside_the_limits_reaches_the_bus():
    bad = np.zeros((N, 2))
    bad[3, 0] = math.radians(85)  # beyond the ±60° joint limit
    bad[7, 1] = math.radians(-120)
    with dry_run_bus(CFG) as dr:
        report = controller(dr).run(smooth_move(np.zeros((N, 2)), bad, 3.0))
        goals = received_ticks(dr.chain)
    assert report.safety.position_clamps > 0
    assert "joint" in (report.safety.first_violation or "")
    # judged on what was asked: -120° pitch against a -60° limit (held a tick inside it)
    assert math.degrees(report.safety.worst_position_excess_rad) == pytest.approx(60.0, abs=0.09)
    jm = JointMap.from_config(CFG)
    # independent of JointMap: ±60° about 2048 in ticks, rounded inward
    lim = 60 / 360 * 4096
    for sid in jm.ids:
        g = goals[int(sid)]
        assert g.min() >= math.ceil(2048 - lim) and g.max() <= math.floor(2048 + lim)


def test_a_jump_in_the_trajectory_becomes_a_ramp():
    jump = np.zeros((N, 2))
    jump[0, 0] = math.radians(40)
    traj = Trajectory(np.array([0.0, 0.01, 2.0]), np.stack([np.zeros((N, 2)), jump, jump]),
                      (Phase("jump", 0.0, 2.0),))
    with dry_run_bus(CFG) as dr:
        report = controller(dr).run(traj)
        g = received_ticks(dr.chain)[CFG.servos[0].id].astype(float)
    assert report.safety.speed_clamps > 0
    step_limit = SPEED[0, 0] * 0.01 * 4096 / (2 * math.pi)
    assert np.abs(np.diff(g)).max() <= step_limit + 1.0
    assert g[-1] == pytest.approx(2048 + 40 / 360 * 4096, abs=1)


def test_stop_request_decelerates_and_holds():
    target = reached_pose()
    with dry_run_bus(CFG) as dr:
        ctl = controller(dr)

        def stop_at_one_second(t, present, phase):
            if t >= 1.0:
                ctl.stop.set("test stop")

        ctl.on_cycle = stop_at_one_second
        report = ctl.run(smooth_move(np.zeros((N, 2)), target, 3.0))
        dr.clock.sleep(0.5)
        still = dr.bus.read_present().copy()
        dr.clock.sleep(0.5)
        later = dr.bus.read_present().copy()
    assert report.interrupted and report.stopped == "test stop"
    tele = report.telemetry
    stopping = [k for k, ph in enumerate(tele.phase) if ph == "stopping"]
    assert stopping, "the loop must brake, not cut off"
    speeds = np.abs(np.diff(tele.goal[stopping[0] - 1:], axis=0)).max(axis=(1, 2))
    assert np.all(np.diff(speeds) <= 1e-9)  # slowing down every cycle
    assert speeds[-1] == pytest.approx(0.0, abs=1e-12)
    assert tele.t_s[-1] < 1.5  # stopped well before the 3 s motion would end
    assert np.array_equal(still, later)  # holding: torque on, not moving


def test_dropped_replies_are_retried_and_the_run_completes():
    target = reached_pose()
    faults = parse_fault_spec("drop-rate:0.03")
    parse_fault_spec("seed:7", faults)
    with dry_run_bus(CFG, faults=faults) as dr:
        report = controller(dr).run(smooth_move(np.zeros((N, 2)), target, 2.0))
        stats = dr.bus.stats
    assert report.completed, report.stopped
    assert stats.retries > 0


@pytest.mark.parametrize(("spec", "servo", "words"), [
    ("unplug:7@1.0", 7, "does not answer"),
    ("overload:12@1.0", 12, "Overload"),
])
def test_faults_mid_run_stop_safely_naming_the_servo(spec, servo, words):
    target = reached_pose()
    with dry_run_bus(CFG, faults=parse_fault_spec(spec)) as dr:
        report = controller(dr).run(smooth_move(np.zeros((N, 2)), target, 3.0))
    assert not report.completed
    s = CFG.servos[servo - 1]
    assert f"servo {servo} (joint {s.joint} {s.role})" in report.stopped
    assert words in report.stopped
    assert report.telemetry.t_s[-1] < 2.5


def test_a_dry_run_fault_advises_the_command_for_the_real_trunk_not_its_pty():
    # the pseudo-terminal of a dry run is gone once it ends: naming it would be a dead end
    with dry_run_bus(CFG, faults=parse_fault_spec("unplug:7@0.5")) as dr:
        report = controller(dr).run(smooth_move(np.zeros((N, 2)), reached_pose(), 2.0))
    said = report.stopped + next_step(report.fault.next_command, dry_run=True)
    assert "/dev/pts" not in said and dr.bus.port_name.startswith("/dev/")
    assert "'trunkbot check --port DEV' on the real trunk" in said


def test_a_stalled_servo_stops_the_motion():
    target = np.zeros((N, 2))
    target[2, 0] = math.radians(45)
    with dry_run_bus(CFG) as dr:
        dr.chain.servo(5).set("Profile Velocity", 1)  # joint 2 head crawls at 0.229 rpm
        report = controller(dr).run(smooth_move(np.zeros((N, 2)), target, 2.0))
    assert not report.completed
    assert "servo 5 (joint 2 head): tracking error" in report.stopped


def test_the_default_loop_fits_its_deadlines_on_the_emulated_bus():
    """100 Hz at 1 Mbps: a cycle plus one health group stays inside 10 ms of wire time."""
    target = reached_pose()
    with dry_run_bus(CFG) as dr:
        report = controller(dr, health_every=10).run(smooth_move(np.zeros((N, 2)), target, 2.0))
        retries = dr.bus.stats.retries
    assert report.completed
    # in virtual time a cycle misses its deadline only when a reply had to be fetched again
    # (a loaded machine can make the SDK's wall-clock packet timeout expire): never otherwise
    assert report.loop.missed <= retries
    if retries == 0:
        assert report.loop.max_cycle_ms < 10.0


def test_a_latched_hardware_error_refuses_the_start():
    from trunkbot.hardware.faults import ServoFault

    with dry_run_bus(CFG) as dr:
        dr.chain.raise_hardware_error(9, 0x20)  # Overload on joint 4 head
        with pytest.raises(ServoFault, match=r"servo 9 \(joint 4 head\)"):
            controller(dr).run(smooth_move(np.zeros((N, 2)), reached_pose(), 1.0))
        assert not dr.chain.received_goals[9] or all(
            g == dr.chain.received_goals[9][0][1] for _, g in dr.chain.received_goals[9])


def test_a_host_pause_longer_than_the_bus_watchdog_stops_the_run_and_says_so():
    from trunkbot.hardware.control_table import register

    target = reached_pose()
    with dry_run_bus(CFG) as dr:
        dr.bus.write_register(1, "Bus Watchdog", 10)  # 200 ms on the first servo
        ctl = controller(dr, watchdog_s=0.2)
        paused = []

        def pause_once(t, present, phase):
            if t >= 1.0 and not paused:
                paused.append(t)
                dr.clock.sleep(0.5)  # the host froze for half a second

        ctl.on_cycle = pause_once
        report = ctl.run(smooth_move(np.zeros((N, 2)), target, 3.0))
        watchdog = dr.bus.read_register(1, "Bus Watchdog")
    assert not report.completed
    assert "Bus Watchdog (0.20 s)" in report.stopped and "for 0.5" in report.stopped
    assert report.loop.max_gap_ms >= 500.0
    # the servo really did stop by itself: its watchdog reads expired (e-manual: 255 / -1)
    assert register("XM430-W350", "Bus Watchdog").size == 1 and watchdog in (255, -1)


def test_a_port_that_vanishes_mid_run_stops_the_motion_and_says_so():
    target = reached_pose()
    with dry_run_bus(CFG) as dr:
        ctl = controller(dr, watchdog_s=0.2)

        pulled = []

        def pull_the_adapter(t, present, phase):
            if t >= 1.0 and not pulled:
                pulled.append(t)
                dr.virtual_bus.close()  # the pty's other end is gone, like a pulled adapter

        ctl.on_cycle = pull_the_adapter
        report = ctl.run(smooth_move(np.zeros((N, 2)), target, 3.0))
    assert not report.completed
    assert "the serial port failed" in report.stopped and "check the USB cable" in report.stopped
    assert "too busy" not in report.stopped  # not blamed on the host
    assert report.telemetry.t_s[-1] < 1.5


def test_every_bus_watchdog_starts_together_at_torque_on():
    # A 16 ms USB latency timer (the FTDI default) delays every reply: torque on one servo at
    # a time took 16 replies' time, past the 200 ms Bus Watchdog of the first servos, whose
    # goals were then refused while the rest of the trunk moved.
    proto = trunkbot.load("trunkbot/data/prototype8.yaml").config
    assert proto.bus.watchdog_ms == 200
    with dry_run_bus(proto, faults=parse_fault_spec("latency-ms:16")) as dr:
        dr.chain.update()
        assert all(s.torque_on for s in dr.chain.servos)
        expired = [s.id for s in dr.chain.servos if s.get("Bus Watchdog") in (-1, 255)]
        assert expired == []


def largest_goal_steps(chain, jm: JointMap) -> np.ndarray:
    """The largest step (ticks) between consecutive goals each servo received."""
    return np.array([np.abs(np.diff([g for _, g in chain.received_goals[int(sid)]])).max()
                     for sid in jm.ids])


def step_limit_ticks(cfg, rate_hz: float = 100.0) -> np.ndarray:
    """Each servo's speed limit as ticks per cycle, plus the one tick of rounding."""
    per_cycle = joint_limits(cfg).velocity.reshape(-1) / rate_hz * 4096 / (2 * math.pi)
    return np.ceil(per_cycle) + 1


def test_after_a_reboot_the_goals_ramp_from_where_the_servo_holds():
    # bus.on_hardware_error: reboot sets the rebooted servo's goal to where it is (here 55
    # ticks behind the motion); the controller's next goals must start from there, not jump
    # back to where the motion had got to
    import dataclasses

    base = trunkbot.load("trunkbot/data/prototype8.yaml").config
    cfg = dataclasses.replace(base, bus=dataclasses.replace(base.bus, on_hardware_error="reboot"))
    n = cfg.n_joints
    target = np.zeros((n, 2))
    target[:, 0] = math.radians(50)  # a brisk move: the servos lag their goals
    with dry_run_bus(cfg, faults=parse_fault_spec("overload:5@1.0")) as dr:
        rebooted_at = []
        reboot = dr.bus.reboot

        def reboot_and_note(sid: int) -> None:
            reboot(sid)  # ends with Goal Position := Present Position
            rebooted_at.append(dr.clock.now())

        dr.bus.reboot = reboot_and_note
        ctl = Controller(dr.bus, dr.joint_map, dr.clock,
                         max_speed_rad_s=joint_limits(cfg).velocity,
                         settings=ControllerSettings(health_every=10))
        report = ctl.run(smooth_move(np.zeros((n, 2)), target, 2.0))
        goals = dr.chain.received_goals[5]
    assert report.completed, report.stopped
    assert len(rebooted_at) == 1
    k = next(i for i, (t, _) in enumerate(goals) if t > rebooted_at[0])
    held, first_after = goals[k - 1][1], goals[k][1]  # the reboot's goal, the loop's next
    assert abs(first_after - held) <= step_limit_ticks(cfg)[4]


def test_a_communication_loss_holds_at_the_last_goal_not_the_stale_pose_read():
    target = np.zeros((N, 2))
    target[:, 0] = math.radians(50)  # moving briskly when the replies stop
    with dry_run_bus(CFG) as dr:
        ctl = controller(dr)
        read = dr.bus.read_present

        def noisy_reads(diagnose: bool = True):  # from t = 1 s every reply is lost, while
            if dr.clock.now() - started[0] >= 1.0:  # goals still get through
                from trunkbot.errors import BusError
                raise BusError("no reply to the Fast Sync Read")
            return read(diagnose)

        started = [dr.clock.now()]
        dr.bus.read_present = noisy_reads
        report = ctl.run(smooth_move(np.zeros((N, 2)), target, 2.0))
        dr.bus.read_present = read
        dr.bus.read_register(1, "Goal Position")  # the chain has served every packet before
        steps = largest_goal_steps(dr.chain, dr.joint_map)
    assert "communication lost" in report.stopped
    assert (steps <= step_limit_ticks(CFG)).all(), steps.max()


def test_a_stop_before_the_first_goal_holds_without_a_crash():
    with dry_run_bus(CFG) as dr:
        ctl = controller(dr)
        ctl.stop.set("interrupted by Ctrl-C")
        report = ctl.run(smooth_move(np.zeros((N, 2)), reached_pose(), 2.0))
    assert report.interrupted and not report.completed
    assert report.telemetry.t_s.size <= 2  # braked at once from rest


def test_a_speed_limit_below_one_tick_a_cycle_still_moves_at_that_speed():
    from trunkbot.safety import SafetyStage

    jm = JointMap.from_config(CFG)
    per_cycle_ticks = 0.3
    speed = np.full((N, 2), per_cycle_ticks * 100 * 2 * math.pi / 4096)  # rad/s at 100 Hz
    stage = SafetyStage(jm, speed)
    stage.reset(np.zeros((N, 2)))
    far = np.full((N, 2), math.radians(10.0))
    sent = [stage.limit(far, 0.01)[1] for _ in range(100)]
    moved = np.array(sent[-1]) - jm.to_ticks(np.zeros((N, 2)))
    assert np.allclose(np.abs(moved), 100 * per_cycle_ticks, atol=1)  # on average at the limit
    assert np.abs(np.diff(np.array(sent), axis=0)).max() <= 1  # one tick at a time
