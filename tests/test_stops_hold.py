"""After every kind of stop the chain holds: the goal stays at the last safe pose and torque
stays on — read on the emulator's side, not from what the controller meant to send. And the
faults a run must ride out (a 100 ms unplug, a burst of lost replies) do not stop it; those it
cannot ride out are blamed on what failed.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np

import trunkbot
from trunkbot.controller import Controller, ControllerSettings
from trunkbot.dry_run import dry_run_bus
from trunkbot.errors import BusError
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.safety import stage_limits
from trunkbot.sim.faults import parse_fault_spec

CFG = trunkbot.load("trunkbot/data/prototype8.yaml").config
N = CFG.n_joints
SPEED, ACCEL = stage_limits(CFG)


def move(duration: float = 3.0, amplitude_deg: float = 40.0) -> Trajectory:
    t = np.linspace(0.0, duration, int(duration * 100) + 1)
    s = t / duration
    s = s * s * s * (10 - 15 * s + 6 * s * s)
    end = np.zeros((N, 2))
    end[:, 0] = math.radians(amplitude_deg) * np.linspace(0.4, 1.0, N)[::-1]
    end[:, 1] = math.radians(-amplitude_deg / 3)
    return Trajectory(t, s[:, None, None] * end[None], (Phase("move", 0.0, duration),))


def faults(*specs: str):
    plan = None
    for spec in specs:
        plan = parse_fault_spec(spec, plan)
    return plan


def controller(dr, **settings) -> Controller:
    return Controller(dr.bus, dr.joint_map, dr.clock, SPEED, ACCEL,
                      ControllerSettings(**settings))


def chain_state(dr, seconds: float = 0.1) -> tuple[np.ndarray, np.ndarray, list[bool]]:
    """After ``seconds`` more of chain time: Goal Position, Present Position, torque on.
    (Within the Bus Watchdog's 200 ms: once it expires, each servo stops where it is.)
    A read first: the pty's server thread has then handled every packet sent before it."""
    with contextlib.suppress(BusError):
        dr.bus.read_register(int(dr.joint_map.ids[0]), "Goal Position", tries=1)
    dr.clock.sleep(seconds)
    dr.chain.update()
    servos = [dr.chain.servo(int(i)) for i in dr.joint_map.ids]
    goal = np.array([s.get("Goal Position") for s in servos])
    present = np.array([s.get("Present Position") for s in servos])
    return goal, present, [s.torque_on for s in servos]


def last_sent(dr) -> np.ndarray:
    return np.array([dr.chain.received_goals[int(i)][-1][1] for i in dr.joint_map.ids])


def test_a_stall_holds_where_the_chain_is_not_where_the_goal_had_got_to():
    with dry_run_bus(CFG) as dr:
        dr.chain.servo(5).set("Profile Velocity", 1)  # joint 2 head crawls: a stall
        report = controller(dr).run(move())
        goal, present, torque = chain_state(dr)
    assert "servo 5 (joint 2 head): tracking error" in report.stopped
    assert all(torque)
    # the stalled servo's goal is where it is (not 20° ahead, pushing into what blocks it)
    k = list(dr.joint_map.ids).index(5)
    assert abs(int(goal[k]) - int(present[k])) <= 2


def test_a_hardware_error_brakes_the_others_and_they_hold():
    with dry_run_bus(CFG, faults=faults("overload:6@1.0")) as dr:
        report = controller(dr).run(move())
        goal, _present, torque = chain_state(dr)
        sent = last_sent(dr)
    assert report.stopped.startswith("servo 6 (joint 2 pitch)") and "Overload" in report.stopped
    assert "stopping" in report.telemetry.phase  # braked, not cut off
    others = [k for k, i in enumerate(dr.joint_map.ids) if int(i) != 6]
    assert all(torque[k] for k in others)
    assert (goal[others] == sent[others]).all()  # the last safe goal stays the goal


def test_a_communication_loss_brakes_blind_and_holds_at_the_last_goal():
    with dry_run_bus(CFG) as dr:
        ctl = controller(dr)
        read = dr.bus.read_present
        start = dr.clock.now()

        def lose_replies(diagnose: bool = True):  # replies lost from t = 1 s, goals get through
            if dr.clock.now() - start >= 1.0:
                time.sleep(0.001)  # as long as a real timeout: the pty's server thread runs
                raise BusError("no reply to the Fast Sync Read")
            return read(diagnose)

        dr.bus.read_present = lose_replies
        report = ctl.run(move())
        dr.bus.read_present = read
        goal, _present, torque = chain_state(dr)
        sent = last_sent(dr)
    assert "communication lost" in report.stopped
    assert "stopping" in report.telemetry.phase
    assert all(torque) and (goal == sent).all()
    ticks = np.array([[g for _, g in dr.chain.received_goals[int(i)]] for i in dr.joint_map.ids])
    per_cycle = SPEED.reshape(-1, 1) * 0.01 * 4096 / (2 * math.pi)
    assert (np.abs(np.diff(ticks, axis=1)) <= per_cycle + 1).all()  # no jump to a halt


class NotFiniteFrom(Trajectory):
    """A motion whose samples turn NaN from ``bad_from`` s (a planner or file gone wrong)."""

    bad_from: float = 1.0

    def sample(self, t):
        q = super().sample(t)
        return np.full_like(q, np.nan) if np.all(np.asarray(t) >= self.bad_from) else q


def test_a_non_finite_goal_is_never_sent_and_the_chain_holds_its_last_safe_pose():
    m = move()
    traj = NotFiniteFrom(m.times, m.angles, m.phases)
    with dry_run_bus(CFG) as dr:
        report = controller(dr).run(traj)
        goal, _present, torque = chain_state(dr)
        sent = last_sent(dr)
        received = [g for i in dr.joint_map.ids for _, g in dr.chain.received_goals[int(i)]]
    assert "non-finite goal" in (report.safety.first_violation or "")
    lo, hi = dr.joint_map.limits_ticks[:, 0], dr.joint_map.limits_ticks[:, 1]
    assert lo.min() <= min(received) and max(received) <= hi.max()
    assert all(torque) and (goal == sent).all()
    # it came to rest just after 1 s, near the last finite pose (not at 0 or a limit)
    held = dr.joint_map.to_angles(goal)
    assert np.degrees(np.abs(held - m.sample(1.0))).max() < 3.0


def test_a_100_ms_unplug_is_ridden_out_and_the_servo_holds_again():
    with dry_run_bus(CFG, faults=faults("unplug:7@1.0", "replug:7@1.1")) as dr:
        report = controller(dr).run(move())
        _, present, torque = chain_state(dr)
    assert report.completed, report.stopped
    assert all(torque)  # servo 7 came back limp (a power cycle) and holds again
    assert any("servo 7" in w and "came back" in w for w in dr.bus.warnings)
    final = dr.joint_map.to_angles(present)
    assert np.degrees(np.abs(final - move().angles[-1])).max() < 1.0


def test_a_burst_of_lost_replies_is_ridden_out():
    with dry_run_bus(CFG, faults=faults("drop:20@1.0")) as dr:
        report = controller(dr).run(move())
    assert report.completed, report.stopped
    assert dr.chain.faults.dropped == 20


def test_a_dead_line_is_not_blamed_on_servo_1():
    with dry_run_bus(CFG, faults=faults("drop-rate:1.0@1.0")) as dr:
        report = controller(dr).run(move())
        goal, _, torque = chain_state(dr)
        sent = last_sent(dr)
    assert not report.completed
    assert "communication lost" in report.stopped and "no servo answers" in report.stopped
    assert "servo 1 " not in report.stopped
    assert all(torque) and (goal == sent).all()  # braked blind, and holds


def test_servos_that_miss_a_ping_and_then_answer_mean_the_line_fails_not_a_servo():
    with dry_run_bus(CFG) as dr:
        dr.chain.faults.seed = 5
        dr.chain.faults.drop_rate = 0.6
        why = str(dr.bus.diagnose_silence())
        dr.chain.faults.drop_rate = 0.0
        dr.chain.unplug(7)
        unplugged = str(dr.bus.diagnose_silence())
    assert "along the line" in why and "not one servo" in why, why
    assert unplugged.startswith("servo 7 (joint 3 head): does not answer"), unplugged


def test_late_replies_are_blamed_on_the_bus_not_on_a_busy_computer():
    with dry_run_bus(CFG, faults=faults("latency-ms:300@1.0")) as dr:
        report = controller(dr, watchdog_s=CFG.bus.watchdog_ms / 1000).run(move())
    assert not report.completed
    assert "too busy" not in report.stopped, report.stopped
    assert "late" in report.stopped or "communication" in report.stopped, report.stopped
