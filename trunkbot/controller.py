"""The fixed-rate control loop: a `Trajectory` in, servo goals out, telemetry back.

One cycle (every ``1 / rate_hz`` s on the bus's clock)::

    sample the trajectory -> SafetyStage (speed, limits) -> ticks -> one Sync Write
    -> read present positions (Fast Sync Read) -> checks -> telemetry

and every ``health_every`` cycles the health registers (hardware errors, temperature, voltage,
load). The controller never knows whether the servos are real: a dry run is this same loop
with the emulated chain at the end of the serial line.

Safety, always on:
- start: read the present pose and ease in from it to the trajectory's first pose at a gentle
  speed (never a jump);
- every goal passes the `SafetyStage` (joint and servo limits, speed limit);
- a stop request (Ctrl-C, SIGTERM) decelerates to rest within ``stop_decel_rad_s2`` and holds;
- a communication loss longer than ``comm_timeout_s``, a hardware error, or a tracking error
  above ``tracking_limit_rad`` for ``tracking_window_s`` stops the motion and says which servo
  and why (``RunReport.stopped``).
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from trunkbot.errors import BusError, PortFailure, TrunkbotError
from trunkbot.gripper import GripperMissed
from trunkbot.hardware.faults import ServoFault
from trunkbot.hardware.joint_map import JointMap
from trunkbot.hardware.ticks import RAD_PER_TICK
from trunkbot.motion.timing import min_jerk
from trunkbot.motion.trajectory import Phase, Trajectory, phases_from_names
from trunkbot.safety import SafetyCounts, SafetyStage


class LoopClock(Protocol):
    """What the loop needs of a clock (seconds): `sim.clock.RealClock` or `VirtualClock`."""

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class Bus(Protocol):
    """What the loop needs from `trunkbot.hardware.bus.DynamixelBus`."""

    def read_present(self) -> np.ndarray: ...

    def write_goals(self, ticks: np.ndarray) -> None: ...

    def read_health(self) -> list: ...

    def read_health_step(self) -> list | None: ...


@dataclass(frozen=True)
class ControllerSettings:
    rate_hz: float = 100.0
    ease_in_speed_rad_s: float = math.radians(20.0)  # peak joint speed of the ease-in
    stop_decel_rad_s2: float = math.radians(240.0)  # how hard a stop request brakes
    comm_timeout_s: float = 0.25  # no present positions for this long -> stop
    tracking_limit_rad: float = math.radians(20.0)  # |present - goal| that means a stall
    tracking_window_s: float = 0.3  # ... sustained this long (a lag spike is not a stall)
    health_every: int = 10  # cycles between health steps (one register group each)
    watchdog_s: float = 0.0  # the servos' Bus Watchdog (0: off); a longer gap stops the run
    progress_every_s: float = 1.0


@dataclass
class LoopStats:
    cycles: int = 0
    missed: int = 0  # cycles that ended after their deadline
    max_cycle_ms: float = 0.0
    p99_cycle_ms: float = 0.0
    max_gap_ms: float = 0.0  # the longest time between two Sync Writes (host pauses show here)
    rate_hz: float = 0.0  # achieved: cycles / elapsed clock time

    def as_dict(self) -> dict[str, float | int]:
        return {"rate_hz": round(self.rate_hz, 2), "missed": self.missed,
                "max_cycle_ms": round(self.max_cycle_ms, 3),
                "p99_cycle_ms": round(self.p99_cycle_ms, 3),
                "max_gap_ms": round(self.max_gap_ms, 3), "cycles": self.cycles}


@dataclass
class Telemetry:
    """Per cycle: ``t_s`` (T,), ``goal`` and ``present`` (T, N, 2) rad, ``cycle_ms`` (T,).

    Per health reading (every other health step): ``health_t_s`` (H,), ``current_a`` and
    ``load_pct`` (H, N, 2), NaN where a servo has no such sensor. ``events``: (t_s, kind,
    text) for what happened on the way — "bus" (an error ridden out), "reboot", "stop" (a
    stop request, then braking) and "fault" (what ended the run)."""

    t_s: np.ndarray
    goal: np.ndarray
    present: np.ndarray
    cycle_ms: np.ndarray
    phase: list[str]
    health_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    current_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))
    load_pct: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))
    events: list[tuple[float, str, str]] = field(default_factory=list)

    def executed(self) -> Trajectory:
        """What the servos did, as a trajectory of present positions."""
        return Trajectory(self.t_s, self.present, phases_from_names(self.t_s, self.phase))


@dataclass
class RunReport:
    completed: bool
    stopped: str | None  # None, or why the motion stopped early (names the servo)
    interrupted: bool  # a stop request (Ctrl-C / SIGTERM) ended it
    telemetry: Telemetry
    loop: LoopStats
    safety: SafetyCounts
    ease_in_s: float = 0.0
    fault: BusError | None = None  # the bus error that stopped it (its ``next_command``)
    gripper_missed: bool = False  # the tip gripper closed on nothing: the feed stopped


class _HealthLog:
    """The loop's health readings, as (H, N, 2) arrays for the telemetry."""

    def __init__(self, joint_map: JointMap) -> None:
        self._index = {int(i): k for k, i in enumerate(joint_map.ids)}
        self._n = joint_map.n_joints
        self.t: list[float] = []
        self.current: list[np.ndarray] = []
        self.load: list[np.ndarray] = []
        self.events: list[tuple[float, str, str]] = []

    def add(self, t: float, readings: list) -> None:
        current = np.full(2 * self._n, np.nan)
        load = np.full(2 * self._n, np.nan)
        for r in readings:
            k = self._index.get(int(r.id))
            if k is None:
                continue
            if r.current_a is not None:
                current[k] = r.current_a
            if r.load_pct is not None:
                load[k] = r.load_pct
            if r.rebooted:
                self.events.append((t, "reboot", f"servo {r.id} rebooted and resynced"))
        self.t.append(t)
        self.current.append(current.reshape(self._n, 2))
        self.load.append(load.reshape(self._n, 2))

    def fill(self, telemetry: Telemetry) -> None:
        telemetry.health_t_s = np.array(self.t)
        telemetry.current_a = np.array(self.current).reshape(-1, self._n, 2)
        telemetry.load_pct = np.array(self.load).reshape(-1, self._n, 2)
        telemetry.events = list(self.events)


@dataclass
class _Tracking:
    """How long each DOF has been further from its goal than the limit."""

    since: np.ndarray | None = None


def ease_in(present: np.ndarray, start: np.ndarray, speed_rad_s: float, rate_hz: float
            ) -> Trajectory:
    """From the pose the servos are in to the motion's first pose, no DOF faster than ``speed``.

    Minimum-jerk from rest to rest (peak speed 1.875 × the mean); a pose already within half a
    tick needs no ease-in.
    """
    delta = np.asarray(start, dtype=float) - np.asarray(present, dtype=float)
    biggest = float(np.abs(delta).max())
    if biggest < RAD_PER_TICK / 2:
        return Trajectory.hold(start, 0.0, name="ease-in")
    duration = max(1.875 * biggest / speed_rad_s, 0.1)
    n = max(math.ceil(duration * rate_hz), 2)
    t = np.linspace(0.0, duration, n + 1)
    s = min_jerk(t / duration)[0]
    angles = present[None] + s[:, None, None] * delta[None]
    return Trajectory(t, angles, (Phase("ease-in", 0.0, duration),))


class StopRequest:
    """A flag the signal handlers set and the loop polls (thread- and signal-safe)."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.reason = ""

    def set(self, reason: str = "stop requested") -> None:
        self.reason = reason
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()


@dataclass
class Controller:
    bus: Bus
    joint_map: JointMap
    clock: LoopClock
    max_speed_rad_s: np.ndarray  # (N, 2) the safety stage's speed limit
    settings: ControllerSettings = field(default_factory=ControllerSettings)
    stop: StopRequest = field(default_factory=StopRequest)
    on_cycle: Callable[[float, np.ndarray, str], None] | None = None  # (t, present, phase)
    on_progress: Callable[[str, float, float, float], None] | None = None
    # The tip gripper (trunkbot.gripper.GripperDriver): started before the motion, stepped
    # every cycle with the trajectory's own time; True from step() holds the trajectory.
    gripper: Any = None

    # -- public ---------------------------------------------------------------------------

    def read_pose(self) -> np.ndarray:
        return self.joint_map.to_angles(self.bus.read_present())

    def run(self, trajectory: Trajectory) -> RunReport:
        """Ease in from the present pose, play ``trajectory``, and come to rest holding.

        A servo with a latched hardware error refuses the start (ServoFault, nothing moves).
        """
        self.bus.read_health()  # every register once; the loop then reads one group a step
        present = self.read_pose()
        lead_in = ease_in(present, trajectory.angles[0], self.settings.ease_in_speed_rad_s,
                          self.settings.rate_hz)
        plan = lead_in.then(trajectory) if lead_in.duration_s > 0 else trajectory
        safety = SafetyStage(self.joint_map, self.max_speed_rad_s)
        safety.reset(present)
        self._grip_offset = lead_in.duration_s
        if self.gripper is not None:
            self.gripper.start()
        report = self._loop(plan, safety)
        report.ease_in_s = lead_in.duration_s
        return report

    # -- the loop -------------------------------------------------------------------------

    def _loop(self, plan: Trajectory, safety: SafetyStage) -> RunReport:
        s = self.settings
        dt = 1.0 / s.rate_hz
        rec_t: list[float] = []
        rec_goal: list[np.ndarray] = []
        rec_present: list[np.ndarray] = []
        rec_cycle: list[float] = []
        rec_phase: list[str] = []
        health = _HealthLog(self.joint_map)
        stats = LoopStats()
        tracking = _Tracking()
        last_read_ok = self.clock.now()
        last_write = last_read_ok
        lost: BusError | None = None  # the bus error since the last goal that got through
        stopped: str | None = None
        fault: BusError | None = None
        interrupted = False
        t0 = self.clock.now()
        k = 0
        next_progress = s.progress_every_s
        braking: np.ndarray | None = None  # velocity (N, 2) while decelerating to a stop
        present = safety.previous
        held_s = 0.0  # how long the trajectory has waited for the gripper
        gripper_missed = False

        while True:
            deadline = t0 + (k + 1) * dt
            t = k * dt
            cycle_start = self.clock.now()
            if self.stop.is_set() and braking is None:
                interrupted = True
                health.events.append((t, "stop", self.stop.reason or "stop requested"))
                braking = (self._current_velocity(rec_goal, dt) if rec_goal else
                           np.zeros_like(safety.previous))  # stopped before the first goal
            if braking is not None:
                braking, goal = self._brake(braking, safety.previous, dt)
                phase = "stopping"
            else:
                tp = t - held_s  # the trajectory's time
                if tp > plan.end_s + 1e-9:
                    break
                goal = plan.sample(min(tp, plan.end_s))
                phase = plan.phase_at(tp) or ""
            safe, ticks = safety.limit(goal, dt, t)
            gap = self.clock.now() - last_write
            stats.max_gap_ms = max(stats.max_gap_ms, gap * 1000.0)
            if 0 < s.watchdog_s < gap:
                # The servos stopped themselves and refuse goals until the watchdog is reset.
                cause = (f"communication failed ({lost})" if lost is not None else
                         "the computer was too busy — close other programs or raise "
                         "bus.watchdog_ms, then run again")
                stopped = (f"no goal reached the servos for {gap:.2f} s, longer than their "
                           f"Bus Watchdog ({s.watchdog_s:.2f} s): every servo stopped where it "
                           f"was; {cause}")
                break
            try:
                self.bus.write_goals(ticks)
                last_write = self.clock.now()
                lost = None
                present = self.joint_map.to_angles(self.bus.read_present())
                last_read_ok = self.clock.now()
                if k % s.health_every == 0:
                    readings = self.bus.read_health_step()  # ServoFault under "stop"
                    if readings:
                        health.add(t, readings)
                    if readings and any(r.rebooted for r in readings):
                        # A rebooted servo holds where it sagged to: the next goals must
                        # ramp from there, not jump back to where the motion had got to.
                        present = self.read_pose()
                        safety.resync(present, [r.id for r in readings if r.rebooted])
            except ServoFault as exc:
                stopped, fault = str(exc), exc
                self._hold(present)
                break
            except PortFailure as exc:  # nothing can be sent any more: the watchdog holds
                stopped, fault = str(exc), exc
                break
            except BusError as exc:
                # The bus has retried already; a loss shorter than the timeout is ridden out.
                lost = exc
                health.events.append((t, "bus", str(exc)))
                if self.clock.now() - last_read_ok > s.comm_timeout_s:
                    stopped = f"communication lost for more than {s.comm_timeout_s:.2f} s: {exc}"
                    fault = exc
                    # hold at the last goal: the present pose read is stale by the timeout,
                    # and the servos kept following the goals that still got through
                    self._hold(safe)
                    break
            why = self._tracking_fault(tracking, safe, present, t)
            if why:
                stopped = why
                self._hold(present)
                break
            if self.gripper is not None and braking is None:
                try:
                    # not on a health step's cycle: a 40-servo cycle has no room for both
                    if k % s.health_every == 0:
                        held_s += dt if self.gripper.waiting else 0.0
                    elif self.gripper.step(tp - self._grip_offset, t):
                        held_s += dt
                except TrunkbotError as exc:  # GripperMissed, or the gripper's bus failed
                    stopped, gripper_missed = str(exc), isinstance(exc, GripperMissed)
                    self._hold(present)
                    break
            elapsed = self.clock.now() - cycle_start
            rec_t.append(t)
            rec_goal.append(safe)
            rec_present.append(present)
            rec_cycle.append(elapsed * 1000.0)
            rec_phase.append(phase)
            if self.on_cycle is not None:
                self.on_cycle(t, present, phase)
            if self.on_progress is not None and t >= next_progress:
                next_progress += s.progress_every_s
                self.on_progress(phase, t, plan.end_s, (k + 1) / max(self.clock.now() - t0, 1e-9))
            if braking is not None and not np.any(braking):
                break
            k += 1
            wait = deadline - self.clock.now()
            if wait > 0:
                self.clock.sleep(wait)
            else:
                stats.missed += 1

        total = max(self.clock.now() - t0, 1e-9)
        cycles = np.array(rec_cycle) if rec_cycle else np.zeros(1)
        stats.cycles = len(rec_t)
        stats.rate_hz = stats.cycles / total
        stats.max_cycle_ms = float(cycles.max())
        stats.p99_cycle_ms = float(np.percentile(cycles, 99))
        n = self.joint_map.n_joints
        telemetry = Telemetry(
            t_s=np.array(rec_t), goal=np.array(rec_goal).reshape(-1, n, 2),
            present=np.array(rec_present).reshape(-1, n, 2), cycle_ms=np.array(rec_cycle),
            phase=rec_phase)
        if interrupted and stopped is None:
            stopped = self.stop.reason or "stop requested"
        if stopped is not None and not interrupted:
            health.events.append((rec_t[-1] if rec_t else 0.0, "fault", stopped))
        health.fill(telemetry)
        return RunReport(completed=stopped is None, stopped=stopped, interrupted=interrupted,
                         telemetry=telemetry, loop=stats, safety=safety.counts, fault=fault,
                         gripper_missed=gripper_missed)

    # -- pieces ---------------------------------------------------------------------------

    @staticmethod
    def _current_velocity(goals: list[np.ndarray], dt: float) -> np.ndarray:
        if len(goals) < 2:
            return np.zeros_like(goals[-1]) if goals else np.zeros((0, 2))
        return (goals[-1] - goals[-2]) / dt

    def _brake(self, velocity: np.ndarray, previous: np.ndarray, dt: float
               ) -> tuple[np.ndarray, np.ndarray]:
        """One cycle of a constant-deceleration stop: slow every DOF toward rest."""
        dv = self.settings.stop_decel_rad_s2 * dt
        speed = np.abs(velocity)
        slower = np.sign(velocity) * np.maximum(speed - dv, 0.0)
        return slower, previous + slower * dt

    def _hold(self, present: np.ndarray) -> None:
        """Make the present pose the goal, so that the chain stops where it is."""
        # If the bus is gone this fails too; the servos' Bus Watchdog then stops them.
        with contextlib.suppress(BusError):
            self.bus.write_goals(self.joint_map.to_ticks(present))

    def _tracking_fault(self, tracking: _Tracking, goal: np.ndarray, present: np.ndarray,
                        t: float) -> str:
        s = self.settings
        far = np.abs(present - goal) > s.tracking_limit_rad
        if tracking.since is None:
            tracking.since = np.full(far.shape, np.inf)
        tracking.since = np.where(far, np.minimum(tracking.since, t), np.inf)
        stuck = (t - tracking.since) >= s.tracking_window_s
        if not stuck.any():
            return ""
        j, axis = (int(v) for v in np.argwhere(stuck)[0])
        k = 2 * j + axis
        err = math.degrees(abs(present[j, axis] - goal[j, axis]))
        return (f"servo {int(self.joint_map.ids[k])} ({self.joint_map.labels[k]}): tracking "
                f"error {err:.1f}° for {s.tracking_window_s:.1f} s at t={t:.2f} s — a stall or "
                f"a collision; check what the trunk touches, then run again")


@contextlib.contextmanager
def stop_on_signals(stop: StopRequest) -> Iterator[StopRequest]:
    """Ctrl-C and SIGTERM set ``stop`` instead of raising, so the loop can brake and hold.

    A second Ctrl-C raises KeyboardInterrupt as usual (the servos' watchdog still stops them).
    Only the main thread can install handlers; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum: int, _frame: object) -> None:
        if stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        stop.set("interrupted by Ctrl-C" if signum == signal.SIGINT else "terminated (SIGTERM)")

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
