"""The tip gripper at run time: bring it up, follow its channel, and check every close.

The gripper is one servo (``cfg.gripper``) on the trunk's bus, in current-based position mode
(Operating Mode 5): it moves toward its goal angle but pushes with at most Goal Current, so
closing on food it stops at the food and holds it with that current. `GripperDriver.step` is
called by the controller every cycle with the trajectory time: it writes the gripper channel's
goal when it changes, and at the end of each close it asks the controller to wait (the trunk
holds still) until the fingers have stopped (Moving = 0). Then:

- Present Current near Goal Current (at least ``HOLDING_FRACTION`` of it): holding, go on;
- fully closed (within ``CLOSED_TOL_DEG`` of ``closed_deg``), or stopped without the grip
  current, or still moving after ``settle_s``: missed — `GripperMissed` (exit 6) stops the feed,
  the trunk holding where it is.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from trunkbot.config import GripperConfig
from trunkbot.errors import BusError, NextCommand, TrunkbotError
from trunkbot.hardware.control_table import CENTER_TICK, TICKS_PER_TURN, OperatingMode
from trunkbot.hardware.control_table import model as servo_model
from trunkbot.motion.trajectory import Trajectory

log = logging.getLogger(__name__)

HOLDING_FRACTION = 0.8
GOAL_STEP_DEG = 10.0  # a ramping goal is written in steps this large
CLOSED_TOL_DEG = 3.0


class GripperMissed(TrunkbotError):
    """The gripper closed on nothing (or could not close): the feed stops."""

    exit_code = 6


def to_ticks(angle_rad: float) -> int:
    return round(CENTER_TICK + angle_rad * TICKS_PER_TURN / (2 * math.pi))


def to_deg(ticks: int) -> float:
    return (ticks - CENTER_TICK) * 360.0 / TICKS_PER_TURN


def attach(bus: Any, cfg: GripperConfig) -> None:
    """The gripper on ``bus`` (its model's table, its name in messages), checked to answer with
    its model before anything moves: a BusError naming it otherwise (exit 4)."""
    bus.add_servo(cfg.id, cfg.model, "the gripper")
    info = bus.ping(cfg.id)
    port = bus.port_name
    if info is None:
        raise BusError(f"{port}: the gripper (servo {cfg.id}, {cfg.model}) does not answer: "
                       f"check its cable at the tip and its id, or remove the config's "
                       f"gripper: section for a trunk without one",
                       next_command=NextCommand("scan", port, lead="find it with"))
    if info.model_name != cfg.model:
        raise BusError(f"{port}: servo {cfg.id}, the gripper, is "
                       f"{info.model_name or f'model {info.model_number}'}, the config says "
                       f"{cfg.model}: fix gripper.model or the servo's id",
                       next_command=NextCommand("check", port, lead="see it with"))


def use_config_frame(bus: Any, cfg: GripperConfig) -> list[str]:
    """Torque off on the gripper, then Drive Mode and Homing Offset 0 where they are not (its
    angles in the config, 0 at tick 2048, are the horn's own: a Homing Offset left by Dynamixel
    Wizard would shift them, a reversed Drive Mode swap open and closed). Returns a note per
    register changed."""
    sid = cfg.id
    bus.write_register(sid, "Torque Enable", 0)
    notes = []
    for name in ("Drive Mode", "Homing Offset"):
        was = bus.read_register(sid, name)
        if was != 0:
            bus.write_register(sid, name, 0)
            notes.append(f"servo {sid} (the gripper): had {name} {was}, now 0 (its angles "
                         f"are in the config)")
    return notes


class GripperDriver:
    """Drives ``cfg`` on ``bus`` along ``trajectory.gripper``; ``close_ends`` (s) are the
    trajectory times at which a close must have gripped something."""

    def __init__(self, bus: Any, cfg: GripperConfig, trajectory: Trajectory,
                 close_ends: list[float], clock: Any) -> None:
        self.bus = bus
        self.cfg = cfg
        self.trajectory = trajectory
        self.close_ends = sorted(close_ends)
        self.clock = clock
        self.spec = servo_model(cfg.model)
        self._goal: int | None = None
        self._waiting_since: float | None = None
        self.checks: list[dict[str, float | str]] = []  # every close and what it found
        # (run time s, finger gap m): commanded, and as measured at each close
        self.track: list[tuple[float, float]] = []
        self._closed_on = False
        self._t_run = 0.0

    def start(self) -> None:
        """Operating Mode 5, Goal Current, torque on, fingers to the channel's first angle
        (after `use_config_frame`: the config's angles are the horn's)."""
        sid = self.cfg.id
        self.bus.add_servo(sid, self.cfg.model, "the gripper")
        for note in use_config_frame(self.bus, self.cfg):
            log.warning("%s", note)
        self.bus.write_register(sid, "Operating Mode", int(OperatingMode.CURRENT_BASED_POSITION))
        unit = self.spec.current_unit_ma or 1.0
        self.bus.write_register(sid, "Goal Current", max(1, round(self.cfg.goal_current_ma / unit)))
        self.bus.write_register(sid, "Torque Enable", 1)
        self._write_goal(0.0, 0.0)

    def _write_goal(self, t: float, t_run: float) -> None:
        """The channel's goal, written in steps of ``GOAL_STEP_DEG`` (and its end value): a
        40-servo cycle has little room for one more acknowledged write every cycle."""
        angle = self.trajectory.sample_gripper(t)
        if angle is None:
            return
        ticks = to_ticks(float(angle))
        if ticks == self._goal:
            return
        ahead = self.trajectory.sample_gripper(t + 1.0 / 100.0)
        settled = ahead is not None and to_ticks(float(ahead)) == ticks
        if self._goal is None or settled or abs(to_deg(ticks) - to_deg(self._goal)) >= \
                GOAL_STEP_DEG:
            self.bus.write_register(self.cfg.id, "Goal Position", ticks)
            self._goal = ticks
            # once it holds, the measured gap stands until the next goal (the opening)
            self._closed_on = False
            self.track.append((t_run, self.cfg.width_at_rad(math.radians(to_deg(ticks)))))

    @property
    def waiting(self) -> bool:
        """Waiting at a close for the fingers to stop (the trajectory holds meanwhile)."""
        return self._waiting_since is not None

    def step(self, t: float, t_run: float) -> bool:
        """One control cycle at trajectory time ``t`` (run time ``t_run``); True: hold the
        trajectory (waiting). The finger gaps go into ``track``: the kinematic simulator counts
        a pinched food as held only while they are closed on it."""
        self._t_run = t_run
        self._write_goal(t, t_run)
        if self._waiting_since is None:
            if not self.close_ends or t < self.close_ends[0]:
                return False
            self._waiting_since = self.clock.now()
        if self.bus.read_register(self.cfg.id, "Moving"):
            if self.clock.now() - self._waiting_since > self.cfg.settle_s:
                self._missed(t, f"still moving after {self.cfg.settle_s:.1f} s")
            return True
        self._check_grip(t)
        self._waiting_since = None
        self.close_ends.pop(0)
        return False

    def _check_grip(self, t: float) -> None:
        sid = self.cfg.id
        angle = to_deg(self.bus.read_register(sid, "Present Position"))
        unit = self.spec.current_unit_ma or 1.0
        current = abs(self.bus.read_register(sid, "Present Current")) * unit
        found = {"t_s": round(t, 3), "angle_deg": round(angle, 1),
                 "current_ma": round(current, 1)}
        self.track.append((self._t_run, self.cfg.width_at_rad(math.radians(angle))))
        if abs(angle - self.cfg.closed_deg) <= CLOSED_TOL_DEG:
            self.checks.append({**found, "result": "missed"})
            self._missed(t, f"it closed fully ({angle:.1f}°, closed_deg "
                            f"{self.cfg.closed_deg:g}°): nothing between its fingers")
        if current < HOLDING_FRACTION * self.cfg.goal_current_ma:
            self.checks.append({**found, "result": "missed"})
            self._missed(t, f"it stopped at {angle:.1f}° with {current:.0f} mA, short of its "
                            f"Goal Current {self.cfg.goal_current_ma:g} mA: it holds nothing")
        self.checks.append({**found, "result": "holding"})
        self._closed_on = True
        log.info("gripper holds at %.1f° with %.0f mA", angle, current)

    def _missed(self, t: float, why: str) -> None:
        raise GripperMissed(
            f"the gripper (servo {self.cfg.id}) missed the food at t={t:.2f} s: {why}; the "
            f"feed stopped, the trunk holding where it is. Check the food's position and the "
            f"grasp (trunkbot plan ... --render), then run again")


def gripper_track(driver: GripperDriver | None) -> tuple[np.ndarray, np.ndarray] | None:
    """(times s, finger gaps m) the driver read, or None without a gripper."""
    if driver is None or not driver.track:
        return None
    t, w = zip(*driver.track, strict=True)
    return np.array(t), np.array(w)


def close_ends(trajectory: Trajectory, cfg: GripperConfig) -> list[float]:
    """The times at which the channel reaches ``closed_deg`` after a closing ramp."""
    g = trajectory.gripper
    if g is None:
        return []
    closed = np.abs(g - cfg.closed_rad) < 1e-9
    starts = np.flatnonzero(closed[1:] & ~closed[:-1]) + 1
    return [float(trajectory.times[k]) for k in starts]
