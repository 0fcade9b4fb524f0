"""The fixed-rate control loop: a `Trajectory` in, servo goals out, telemetry back.

One cycle (every ``1 / rate_hz`` s on the bus's clock)::

    sample the trajectory -> SafetyStage (limits, speed, acceleration) -> ticks -> Sync Write
    -> read present positions (Fast Sync Read) -> checks -> telemetry

and every ``health_every`` cycles the health registers (hardware errors, temperature, voltage,
load). The controller never knows whether the servos are real: a dry run is this same loop
with the emulated chain at the end of the serial line.

Safety, always on:
- start: read the present pose and ease in from it to the trajectory's first pose at a gentle
  speed (never a jump);
- every goal passes the `SafetyStage` (joint and servo limits, speed, acceleration);
- a stop request (Ctrl-C, SIGTERM) brakes along the planned path to rest (`trunkbot.brake`:
  jerk-limited, every joint stopping together, at most ``stop_decel_rad_s2``) and holds;
- a communication loss longer than ``comm_timeout_s`` (a shorter one, a servo unplugged and
  back included, is ridden out) or a hardware error brakes the same way and holds, saying
  which servo and why (``RunReport.stopped``); a tracking error above ``tracking_limit_rad``
  for ``tracking_window_s`` (a stall, a collision) holds at once where the chain is.
"""

from __future__ import annotations

import atexit
import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from trunkbot.brake import JointBrake, PathBrake, brake_for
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

    def read_present(self, diagnose: bool = True) -> np.ndarray: ...

    def write_goals(self, ticks: np.ndarray) -> None: ...

    def read_health(self) -> list: ...

    def read_health_step(self, handle: bool = True, diagnose: bool = True) -> list | None: ...


@dataclass(frozen=True)
class ControllerSettings:
    rate_hz: float = 100.0
    ease_in_speed_rad_s: float = math.radians(20.0)  # peak joint speed of the ease-in
    stop_decel_rad_s2: float = math.radians(240.0)  # how hard a stop brakes, at most
    stop_jerk_time_s: float = 0.05  # the brake's deceleration builds up over this time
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


def ease_in(present: np.ndarray, start: np.ndarray, speed_rad_s: float, rate_hz: float,
            accel_rad_s2: float = math.inf) -> Trajectory:
    """From the pose the servos are in to the motion's first pose, no DOF faster than ``speed``
    nor accelerating faster than ``accel``.

    Minimum-jerk from rest to rest (peak speed 1.875 × the mean, peak acceleration 5.77 × the
    distance / T²); a pose already within half a tick needs no ease-in.
    """
    delta = np.asarray(start, dtype=float) - np.asarray(present, dtype=float)
    biggest = float(np.abs(delta).max())
    if biggest < RAD_PER_TICK / 2:
        return Trajectory.hold(start, 0.0, name="ease-in")
    duration = max(1.875 * biggest / speed_rad_s, math.sqrt(5.78 * biggest / accel_rad_s2), 0.1)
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
        self.set_at: float | None = None  # time.monotonic() of the first request

    def set(self, reason: str = "stop requested") -> None:
        if self.set_at is None:
            self.set_at = time.monotonic()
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
    max_accel_rad_s2: np.ndarray | None = None  # (N, 2) its acceleration limit (None: none)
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
        accel = (math.inf if self.max_accel_rad_s2 is None else
                 0.97 * float(np.min(self.max_accel_rad_s2)))
        lead_in = ease_in(present, trajectory.angles[0], self.settings.ease_in_speed_rad_s,
                          self.settings.rate_hz, accel)
        plan = lead_in.then(trajectory) if lead_in.duration_s > 0 else trajectory
        safety = SafetyStage(self.joint_map, self.max_speed_rad_s, self.max_accel_rad_s2)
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
        lost: BusError | None = None  # the bus error since the last reply that got through
        bus_time = 0.0  # seconds spent in bus calls since the last goal that got through
        stopped: str | None = None
        fault: BusError | None = None
        silence = False  # stopped by a loss: say why once the brake is done
        seen_retries = self._retries()
        limp_check = False  # a retried read: look for servos that came back limp
        interrupted = False
        t0 = self.clock.now()
        k = 0
        next_progress = s.progress_every_s
        brake: PathBrake | JointBrake | None = None
        brake_k = 0  # the cycle the brake began
        present = safety.previous
        held_s = 0.0  # how long the trajectory has waited for the gripper
        gripper_missed = False

        while True:
            deadline = t0 + (k + 1) * dt
            t = k * dt
            cycle_start = self.clock.now()
            if self.stop.is_set() and brake is None:
                interrupted = True
                health.events.append((t, "stop", self.stop.reason or "stop requested"))
                brake, brake_k = self._brake(plan, t - held_s, safety, dt), k
            if brake is not None:
                goal, at_rest = brake.goal((k - brake_k + 1) * dt)
                phase = "stopping"
            else:
                tp = t - held_s  # the trajectory's time
                if tp > plan.end_s + 1e-9:
                    break
                goal = plan.sample(min(tp, plan.end_s))
                at_rest = False
                phase = plan.phase_at(tp) or ""
            safe, ticks = safety.limit(goal, dt, t)
            gap = self.clock.now() - last_write
            stats.max_gap_ms = max(stats.max_gap_ms, gap * 1000.0)
            if 0 < s.watchdog_s < gap:
                # The servos stopped themselves and refuse goals until the watchdog is reset.
                stopped = (f"no goal reached the servos for {gap:.2f} s, longer than their "
                           f"Bus Watchdog ({s.watchdog_s:.2f} s): every servo stopped where it "
                           f"was; {self._gap_cause(lost, bus_time, gap)}")
                break
            call_start = self.clock.now()
            wrote = False
            try:
                self.bus.write_goals(ticks)
                last_write, wrote = self.clock.now(), True
                if silence:  # braking blind after a loss: every goal, no waiting for replies
                    raise BusError("braking without replies")
                present = self.joint_map.to_angles(self.bus.read_present(diagnose=False))
                last_read_ok = self.clock.now()
                retries = self._retries()
                spare = deadline - self.clock.now() > 0.5 * dt
                if lost is not None or (limp_check and spare and k % s.health_every):
                    # back after a loss, or after a reply that needed another try (checked in
                    # a later cycle with time to spare, not a health cycle, so that the extra
                    # read misses no deadline): a servo unplugged meanwhile came back limp
                    lost, limp_check = None, False
                    self._recover(safety)
                elif retries > seen_retries:
                    limp_check = True
                seen_retries = retries
                if k % s.health_every == 0:
                    readings = self.bus.read_health_step(diagnose=False)  # ServoFault: stop
                    if readings:
                        health.add(t, readings)
                    if readings and any(r.rebooted for r in readings):
                        # A rebooted servo holds where it sagged to: the next goals must
                        # ramp from there, not jump back to where the motion had got to.
                        present = self.read_pose()
                        safety.resync(present, [r.id for r in readings if r.rebooted])
            except PortFailure as exc:  # nothing can be sent any more: the watchdog holds
                stopped, fault = stopped or str(exc), fault or exc
                break
            except BusError as exc:
                silent = isinstance(exc, ServoFault) and not exc.hardware_error
                if brake is None and isinstance(exc, ServoFault) and not silent:
                    stopped, fault = str(exc), exc  # a hardware error: brake the others
                    brake, brake_k = self._brake(plan, t - held_s + dt, safety, dt), k + 1
                elif brake is None:
                    # The bus has retried already; a loss shorter than the timeout (a servo
                    # unplugged and back, a burst of noise) is ridden out.
                    lost = exc
                    health.events.append((t, "bus", str(exc)))
                    if self.clock.now() - last_read_ok > s.comm_timeout_s:
                        stopped = (f"communication lost for more than {s.comm_timeout_s:.2f} "
                                   f"s: {exc}")
                        fault, silence = exc, True
                        # the goals still get through (a Sync Write needs no reply): brake
                        brake, brake_k = self._brake(plan, t - held_s + dt, safety, dt), k + 1
            finally:  # the time the bus took since the last goal got through
                bus_time = (self.clock.now() - last_write if wrote else
                            bus_time + self.clock.now() - call_start)
            if brake is None:
                why = self._tracking_fault(tracking, safe, present, t)
                if why:
                    stopped = why
                    self._hold(present)
                    break
            if self.gripper is not None and brake is None:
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
            # at rest once the stage has settled too (bounded: a stage still catching up
            # after a jump gets one more second, then the chain holds where it got to)
            if at_rest and (not np.any(safety.velocity) or
                            (k - brake_k) * dt > brake.duration_s + 1.0):
                self._hold(safety.previous)  # the last safe pose stays the goal
                break
            k += 1
            wait = deadline - self.clock.now()
            if wait > 0:
                self.clock.sleep(wait)
            else:
                stats.missed += 1

        if silence and hasattr(self.bus, "diagnose_silence"):
            with contextlib.suppress(BusError):  # which servo, or the whole line
                fault = self.bus.diagnose_silence()
                stopped = (f"communication lost for more than {s.comm_timeout_s:.2f} s: "
                           f"{fault}")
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

    def _brake(self, plan: Trajectory, t: float, safety: SafetyStage, dt: float
               ) -> PathBrake | JointBrake:
        """The brake from the last goal sent (at plan time ``t - dt``) to rest.

        Off the path (the stage still ramping to a goal that jumped) the brake decelerates as
        hard as the stage's acceleration limit allows: the stage's ramp was one that can stop
        at its goal at that limit, so a gentler brake would carry the joint past the goal,
        beyond anything the plan asked for."""
        limit = np.full_like(safety.previous, self.settings.stop_decel_rad_s2)
        joint = None
        if self.max_accel_rad_s2 is not None:
            limit = np.minimum(limit, self.max_accel_rad_s2)
            joint = np.broadcast_to(self.max_accel_rad_s2, limit.shape)
        return brake_for(plan, t - dt, safety.previous, safety.velocity, limit,
                         self.settings.stop_jerk_time_s, joint_decel=joint)

    def _retries(self) -> int:
        return int(getattr(getattr(self.bus, "stats", None), "retries", 0))

    def _recover(self, safety: SafetyStage) -> None:
        """After a loss: servos that came back limp (unplugged, power-cycled) hold where they
        are again, and the next goals ramp from there."""
        resync = getattr(self.bus, "resync_limp", None)
        if resync is None:
            return
        ids = resync()
        if ids:
            safety.resync(self.read_pose(), ids)

    @staticmethod
    def _gap_cause(lost: BusError | None, bus_time: float, gap: float) -> str:
        """Why no goal got through for ``gap`` s: the bus (errors, slow replies) or the host."""
        if lost is not None:
            return f"communication failed ({lost})"
        if bus_time >= 0.5 * gap:
            return (f"the bus was slow: waiting for the servos' replies took {bus_time:.2f} "
                    f"s (late replies or timeouts); check the cabling, the USB latency timer "
                    f"and bus.return_delay_us")
        return ("the computer was too busy — close other programs or raise bus.watchdog_ms, "
                "then run again")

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


SAME_CTRL_C_S = 0.5  # a second SIGINT this soon after the first is the same Ctrl-C


@contextlib.contextmanager
def stop_on_signals(stop: StopRequest) -> Iterator[StopRequest]:
    """Ctrl-C and SIGTERM set ``stop`` instead of raising, so the loop can brake and hold.

    A second Ctrl-C raises KeyboardInterrupt as usual (the servos' watchdog still stops them),
    except within ``SAME_CTRL_C_S`` of the first: one key press can arrive twice (GNU
    ``timeout -s INT`` signals the child and its process group), and that is still one Ctrl-C.
    Only the main thread can install handlers; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum: int, _frame: object) -> None:
        if stop.is_set() and signum == signal.SIGINT:
            first = stop.set_at if stop.set_at is not None else -math.inf
            if time.monotonic() - first < SAME_CTRL_C_S:
                return  # the same Ctrl-C, delivered twice
            raise KeyboardInterrupt
        stop.set("interrupted by Ctrl-C" if signum == signal.SIGINT else "terminated (SIGTERM)")

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        if stop.set_at is not None and time.monotonic() - stop.set_at < SAME_CTRL_C_S:
            _ignore_the_same_ctrl_c(stop.set_at, previous[signal.SIGINT])


def _ignore_the_same_ctrl_c(first: float, then: object) -> None:
    """The run braked and ended within ``SAME_CTRL_C_S`` of a Ctrl-C: the second SIGINT of
    that same key press may still be on its way. Ignore it until the window closes, then
    behave as ``then`` (the handler before the run)."""

    def late(signum: int, frame: object) -> None:
        if time.monotonic() - first < SAME_CTRL_C_S:
            return
        signal.signal(signal.SIGINT, then)  # type: ignore[arg-type]
        if callable(then):
            then(signum, frame)
        elif then != signal.SIG_IGN:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, late)

    def at_exit() -> None:  # the interpreter's own shutdown restores the default: not yet
        if time.monotonic() - first < SAME_CTRL_C_S:
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    atexit.register(at_exit)
