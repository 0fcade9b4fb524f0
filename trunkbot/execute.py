"""Run a trajectory on servos — the physical chain on a port, or the emulated one in a dry run.

This is the glue the `feed` and `replay` commands share: open the bus (configure, torque on
safely), run the `Controller` with Ctrl-C handling and optionally record what the servos did.
Warnings (the bus over budget, Fast Sync Read given up, a servo rebooted) go to the
``trunkbot.execute`` logger and into ``Execution.warnings``; progress goes to ``on_progress``.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trunkbot.config import TrunkConfig
from trunkbot.controller import (
    Controller,
    ControllerSettings,
    RunReport,
    StopRequest,
    stop_on_signals,
)
from trunkbot.dry_run import dry_run_bus
from trunkbot.errors import BusError, NextCommand, UsageError
from trunkbot.gripper import GripperDriver, close_ends, gripper_track
from trunkbot.gripper import attach as attach_gripper
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.motion.motion_file import MotionMeta, MotionWriter
from trunkbot.motion.trajectory import Trajectory
from trunkbot.safety import stage_limits
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import Clock, RealClock
from trunkbot.sim.faults import FaultPlan, parse_fault_spec

log = logging.getLogger(__name__)

# on_progress(phase, t, total, rate): the motion's phase, seconds done of total, loop rate (Hz)
Progress = Callable[[str, float, float, float], None]


@dataclass(frozen=True)
class Target:
    """Where a motion runs: ``dry_run`` (emulated chain) or the serial ``port``."""

    dry_run: bool
    port: str | None = None
    realtime: bool = False
    faults: tuple[str, ...] = ()  # emulator fault specs (dry runs only)
    release_torque: bool = False  # bring-up may let a holding chain go (EEPROM to rewrite)
    physics: bool = False  # dry run: the servos drive a MuJoCo trunk (trunkbot.sim.physics)

    def describe(self) -> str:
        if self.dry_run:
            physics = ", physics" if self.physics else ""
            return f"dry run ({'real' if self.realtime else 'virtual'} time{physics})"
        return f"port {self.port}"


@dataclass
class Execution:
    report: RunReport
    bus_stats: dict[str, int]
    chain: Chain | None = None  # the emulated chain (dry runs), for tests and checks
    warnings: list[str] = field(default_factory=list)
    gripper_checks: list[dict[str, object]] | None = None  # every close: angle, current, result
    gripper_track: tuple[np.ndarray, np.ndarray] | None = None  # (run times s, finger gaps m)
    physics: dict[str, object] | None = None  # what the physics did (dry runs with physics)
    physics_world: object = None  # the PhysicsWorld itself (its monitor has the food's path)

    def executed(self) -> Trajectory:
        return self.report.telemetry.executed()


def fault_plan(specs: tuple[str, ...], ids: Iterable[int]) -> FaultPlan | None:
    """The emulator faults of ``--fault`` SPECs, for a chain of servos ``ids``."""
    if not specs:
        return None
    plan = FaultPlan()
    try:
        for spec in specs:
            parse_fault_spec(spec, plan)
        plan.check_ids(ids)
    except ValueError as exc:
        raise UsageError(str(exc) if str(exc).startswith("--fault") else f"--fault: {exc}"
                         ) from None
    return plan


@contextlib.contextmanager
def open_servos(cfg: TrunkConfig, target: Target, dry_run_start: np.ndarray | None = None,
                physics_scene: object = None
                ) -> Iterator[tuple[DynamixelBus, Clock, Chain | None, object]]:
    """The bus ready to move (checked, configured, torque on at the present pose).

    ``dry_run_start`` (N, 2) rad: where the emulated servos stand at power-up (default: every
    servo at its centre tick, the straight trunk).
    """
    if target.dry_run:
        faults = fault_plan(target.faults, cfg.bus_ids)
        physics = None
        if target.physics:
            from trunkbot.sim.physics import PhysicsScene

            physics = physics_scene if physics_scene is not None else PhysicsScene()
        with dry_run_bus(cfg, realtime=target.realtime, faults=faults,
                         start_angles=dry_run_start, physics=physics) as dr:
            if cfg.gripper is not None:
                attach_gripper(dr.bus, cfg.gripper)
            yield dr.bus, dr.clock, dr.chain, dr.physics
        return
    bus = DynamixelBus.from_config(cfg, port=target.port)
    bus.open()
    try:
        report = bus.verify_chain()
        if not report.ok:
            raise BusError(f"{bus.port_name}: the chain does not match {cfg.source}: "
                           f"{'; '.join(report.problems[:3])}",
                           next_command=NextCommand("check", bus.port_name, lead="see it with"))
        if cfg.gripper is not None:  # before the trunk takes torque: nothing half started
            attach_gripper(bus, cfg.gripper)
        bus.configure(release_torque=target.release_torque)
        bus.torque_on_safely()
        yield bus, RealClock(), None, None
    finally:
        bus.close()


def run_trajectory(cfg: TrunkConfig, trajectory: Trajectory, target: Target, *,
                   record: str | Path | None = None, source: str = "feed",
                   on_progress: Progress | None = None, stop: StopRequest | None = None,
                   dry_run_start: np.ndarray | None = None,
                   on_chain: Callable[[Chain], None] | None = None,
                   check_grip: bool = False, physics_scene: object = None) -> Execution:
    """Ease in, play ``trajectory`` at the bus rate and hold; record present poses if asked.

    With a gripper channel and ``cfg.gripper`` the tip gripper plays along (`trunkbot.gripper`);
    ``check_grip`` (a feed) waits at each close and stops the run if it gripped nothing (a
    replay only plays the channel). ``on_chain`` is called with a dry run's emulated chain
    before anything moves. ``physics_scene`` (a `trunkbot.sim.physics.PhysicsScene`): what
    lies around the MuJoCo trunk when ``target.physics``.
    """
    stop = stop if stop is not None else StopRequest()
    settings = ControllerSettings(
        rate_hz=cfg.bus.rate_hz,
        # errors are read every other health step: at bus.health_rate_hz
        health_every=max(1, round(cfg.bus.rate_hz / (2 * cfg.bus.health_rate_hz))),
        watchdog_s=cfg.bus.watchdog_ms / 1000.0,
        comm_timeout_s=cfg.bus.comm_timeout_ms / 1000.0,
        tracking_limit_rad=math.radians(cfg.motion_limits.tracking_error_deg),
        tracking_window_s=cfg.motion_limits.tracking_window_s)
    speed, accel = stage_limits(cfg)
    writer = None
    if record is not None:
        writer = MotionWriter(record, MotionMeta.for_trunk(cfg, source, rate_hz=cfg.bus.rate_hz))
    # Signals first: a Ctrl-C during bring-up (torque on) then stops the motion before it
    # starts, holding, instead of interrupting the bring-up half done.
    servos = open_servos(cfg, target, dry_run_start, physics_scene)
    with stop_on_signals(stop), servos as (bus, clock, chain, world), \
            (writer if writer is not None else contextlib.nullcontext()):
        if on_chain is not None and chain is not None:
            on_chain(chain)
        gripper = None
        if cfg.gripper is not None and trajectory.gripper is not None:
            ends = close_ends(trajectory, cfg.gripper) if check_grip else []
            gripper = GripperDriver(bus, cfg.gripper, trajectory, ends, clock)
        controller = Controller(
            bus=bus, joint_map=JointMap.from_config(cfg), clock=clock,
            max_speed_rad_s=speed, max_accel_rad_s2=accel, settings=settings, stop=stop,
            on_cycle=(lambda t, q, ph: writer.write(t, q, ph)) if writer is not None else None,
            on_progress=on_progress if trajectory.duration_s > 1.0 else None,
            gripper=gripper)
        over_budget = bus.budget().warning(settings.rate_hz)
        if over_budget:
            log.warning("%s", over_budget)
        report = controller.run(trajectory)
        for warning in bus.warnings:  # Fast Sync Read given up, servos rebooted, ...
            log.warning("%s", warning)
        warnings = list(bus.warnings) + ([over_budget] if over_budget else [])
        return Execution(report=report, bus_stats=bus.stats.as_dict(), chain=chain,
                         warnings=warnings,
                         gripper_checks=None if gripper is None else list(gripper.checks),
                         gripper_track=gripper_track(gripper),
                         physics=world.report() if world is not None else None,
                         physics_world=world)
