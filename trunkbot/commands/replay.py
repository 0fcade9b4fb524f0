"""`trunkbot replay FILE`: play a motion file on the servos (or a dry run), safely."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from trunkbot.commands._motion_args import (
    add_target_arguments,
    check_motion_outputs,
    execution_summary,
    exit_code,
    print_outputs,
    progress_printer,
    stopped_text,
    target_from,
)
from trunkbot.commands._output import emit_json
from trunkbot.config import TrunkConfig, load_config
from trunkbot.errors import ConfigError, UsageError
from trunkbot.execute import fault_plan, run_trajectory
from trunkbot.model import TrunkModel
from trunkbot.motion.motion_file import MotionMeta, angle_columns, read_motion
from trunkbot.motion.timing import joint_limits
from trunkbot.motion.trajectory import Phase, Trajectory

FIRST_SAMPLE_LINE = 4  # magic line, JSON line, header, then the samples
MAX_SPEED_FACTOR = 10.0
MIN_SPEED_FACTOR = 0.05  # slower than 1/20 is a typo, not a playback


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="motion file (CSV, '# trunkbot motion v1')")
    add_target_arguments(p)
    p.add_argument("--speed", default="1.0", help="playback speed factor (default 1.0)")
    p.add_argument("--record", metavar="FILE", help="also record what the servos did")


def check_trunk(meta: MotionMeta, cfg: TrunkConfig, path: str) -> None:
    """Refuse a file made for another trunk, naming the difference."""
    if meta.joints != cfg.n_joints:
        raise ConfigError(f"{path}: made for a trunk with {meta.joints} joints, this trunk "
                          f"({cfg.source}) has {cfg.n_joints}; use --config for the trunk it "
                          f"was recorded on")
    if meta.fingerprint and meta.fingerprint != cfg.fingerprint():
        lengths = meta.extra.get("segment_lengths_mm")
        detail = "its servo map (ids, models, directions or offsets) differs"
        if isinstance(lengths, list) and len(lengths) == cfg.n_joints:
            here = [round(float(v) * 1000, 3) for v in cfg.lengths_m]
            for i, (a, b) in enumerate(zip(lengths, here, strict=True)):
                if abs(float(a) - b) > 1e-3:
                    detail = f"segment {i} is {float(a):g} mm in the file, {b:g} mm here"
                    break
        raise ConfigError(f"{path}: made for another trunk (fingerprint {meta.fingerprint}, "
                          f"this one is {cfg.fingerprint()}): {detail}; use --config for the "
                          f"trunk it was recorded on")


def check_limits(traj: Trajectory, meta: MotionMeta, cfg: TrunkConfig, path: str) -> None:
    """Every sample within the joint limits, or a message naming the line and column."""
    lim = np.asarray(cfg.limits_rad)
    tol = math.radians(0.05)
    below = traj.angles < lim[None, :, :, 0] - tol
    above = traj.angles > lim[None, :, :, 1] + tol
    bad = np.argwhere(below | above)
    if bad.size:
        k, j, axis = (int(v) for v in bad[0])
        column = angle_columns(meta.joint_names)[2 * j + axis]
        bound = lim[j, axis, 0 if below[k, j, axis] else 1]
        raise ConfigError(
            f"{path}: line {FIRST_SAMPLE_LINE + k} (t={traj.times[k]:.3f} s), column "
            f"{column}: {math.degrees(traj.angles[k, j, axis]):.2f}° is beyond the joint "
            f"limit {math.degrees(bound):.2f}° of {cfg.source}; nothing was moved")


def scaled(traj: Trajectory, speed: float) -> Trajectory:
    t0 = traj.start_s
    phases = tuple(Phase(p.name, (p.start_s - t0) / speed, (p.end_s - t0) / speed)
                   for p in traj.phases)
    return Trajectory((traj.times - t0) / speed, traj.angles, phases, traj.gripper)


def check_speed(traj: Trajectory, cfg: TrunkConfig, speed: float, path: str) -> None:
    """Refuse a playback faster than the servos' speed limits, with the factor that fits."""
    v = traj.velocities()
    if not v.size:
        return
    limit = joint_limits(cfg).velocity
    ratio = float((np.abs(v) / limit[None]).max())
    if ratio > 1.0 + 1e-6:
        k, j, axis = (int(x) for x in np.unravel_index(
            int(np.argmax(np.abs(v) / limit[None])), v.shape))
        fits = math.floor(speed / ratio * 100) / 100
        name = f"joint {j} {('head', 'pitch')[axis]}"
        turn = (f"{path}: at --speed {speed:g} {name} would turn at "
                f"{math.degrees(abs(v[k, j, axis])):.0f}°/s, above its limit "
                f"{math.degrees(limit[j, axis]):.0f}°/s")
        if fits >= MIN_SPEED_FACTOR:
            raise UsageError(f"{turn}; use --speed {fits:g} or less")
        # slower than any --speed allows: the file itself has a jump
        step = math.degrees(float(traj.angles[k + 1, j, axis] - traj.angles[k, j, axis]))
        t0, t1 = (float(x) * speed for x in traj.times[k:k + 2])
        raise UsageError(f"{turn}: the file jumps {step:+.1f}° between t={t0:.2f} and "
                         f"{t1:.2f} s (even --speed {MIN_SPEED_FACTOR:g} is too fast); smooth "
                         f"or re-record that part of the file")


def acceleration_excess(traj: Trajectory, cfg: TrunkConfig) -> tuple[float, int, int, int]:
    """(how many times the acceleration limit the file asks at worst; the first sample, joint
    and axis beyond the limit).

    Second differences of the samples at their own spacing; a file's angles are rounded to
    the servos' ticks, which alone makes up to 2 ticks / dt² of apparent acceleration, so
    that much is allowed on top of the limit (the safety stage smooths it out).
    """
    t, q = traj.times, traj.angles
    if t.size < 3:
        return 0.0, 0, 0, 0
    dt = np.diff(t)
    v = np.diff(q, axis=0) / dt[:, None, None]
    a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None, None]
    rounding = 2 * (2 * math.pi / 4096) / (dt[1:] * dt[:-1])  # (T-2,) rad/s²
    limit = joint_limits(cfg).acceleration
    excess = (np.abs(a) - rounding[:, None, None]) / limit[None]
    worst = float(excess.max())
    over = excess.reshape(excess.shape[0], -1).max(axis=1) > 1.0 + 1e-6
    k = int(np.argmax(over)) if over.any() else int(np.argmax(excess.max(axis=(1, 2))))
    j, axis = (int(x) for x in np.unravel_index(int(np.argmax(excess[k])), excess[k].shape))
    return worst, k + 1, j, axis


def fit_acceleration(traj: Trajectory, cfg: TrunkConfig, speed: float, path: str
                     ) -> tuple[Trajectory, float]:
    """The file slowed down until no joint accelerates beyond its limit (with a warning
    naming the joint and the time), or refused when even the slowest --speed is too fast.
    Returns the trajectory to play and its speed factor."""
    ratio, k, j, axis = acceleration_excess(traj, cfg)
    if ratio <= 1.0 + 1e-6:
        return traj, speed
    slower = math.floor(speed / math.sqrt(ratio) * 100) / 100  # acceleration goes as speed²
    limit = math.degrees(float(joint_limits(cfg).acceleration[j, axis]))
    where = (f"{path}: joint {j} {('head', 'pitch')[axis]} changes speed too abruptly from "
             f"t={float(traj.times[k]) * speed:.2f} s of the file (up to {ratio * limit:.0f}"
             f"°/s², above its limit {limit:.0f}°/s²)")
    too_abrupt = UsageError(f"{where} (even --speed {MIN_SPEED_FACTOR:g} is too abrupt); "
                            f"smooth or re-record that part of the file; nothing was moved")
    if slower < MIN_SPEED_FACTOR:
        raise too_abrupt
    played = scaled(traj, slower / speed)
    # the rounding allowance shrinks as the samples spread out: check, and slow more if needed
    while acceleration_excess(played, cfg)[0] > 1.0 + 1e-6:
        slower = round(slower - 0.01, 2)
        if slower < MIN_SPEED_FACTOR:
            raise too_abrupt
        played = scaled(traj, slower / speed)
    print(f"trunkbot replay: warning: {where}; playing it at --speed {slower:g} instead of "
          f"{speed:g}", file=sys.stderr)
    return played, slower


def tip_and_mouth(cfg: TrunkConfig, played: Trajectory) -> dict[str, object]:
    """``executed``'s world fields, as feed reports them; a replay has no food, so those that
    need one are None, and the mouth is reached when the tip comes within the world's mouth
    tolerance of the config's mouth."""
    from trunkbot.model import TrunkModel
    from trunkbot.sim.world import MOUTH_TOL_M

    model = TrunkModel(cfg)
    tips = np.array([model.fk(q)[-1] for q in played.angles]) if played.times.size else \
        np.zeros((0, 3))
    closest = float(np.linalg.norm(tips - model.mouth, axis=1).min()) if tips.size else None
    return {"grasped": None, "tip_to_food_min_m": None, "tip_to_mouth_min_m":
            None if closest is None else round(closest, 4),
            "reached_mouth": closest is not None and closest <= MOUTH_TOL_M}


def run(args: argparse.Namespace) -> int:
    try:
        speed = float(args.speed)
    except ValueError:
        raise UsageError(f"--speed: '{args.speed}' is not a number (e.g. 0.5)") from None
    if not (math.isfinite(speed) and MIN_SPEED_FACTOR <= speed <= MAX_SPEED_FACTOR):
        raise UsageError(f"--speed: must be between {MIN_SPEED_FACTOR:g} and "
                         f"{MAX_SPEED_FACTOR:g}, got {args.speed}")
    target = target_from(args)
    check_motion_outputs(args, inputs=(args.file,))
    cfg = load_config(args.config)
    fault_plan(target.faults, cfg.bus_ids)  # a bad --fault is refused first
    meta, traj = read_motion(args.file)
    if meta.fingerprint_missing:
        print(f"trunkbot replay: warning: {args.file} does not say which trunk it was made "
              f"for (no fingerprint); only its joint count and limits are checked",
              file=sys.stderr)
    if meta.truncated:
        print(f"trunkbot replay: warning: {args.file}: its last row is cut off (an interrupted "
              f"recording?); replaying the {traj.times.size} complete samples", file=sys.stderr)
    check_trunk(meta, cfg, args.file)
    check_limits(traj, meta, cfg, args.file)
    traj = scaled(traj, speed)
    check_speed(traj, cfg, speed, args.file)
    traj, speed = fit_acceleration(traj, cfg, speed, args.file)

    ex = run_trajectory(cfg, traj, target, record=args.record, source=f"replay {args.file}",
                        on_progress=progress_printer(args))
    if args.render or args.plot:
        from trunkbot.viz.output import draw_run

        draw_run(TrunkModel(cfg), ex, traj, render=args.render, plot=args.plot,
                 title=f"replay {args.file} — {target.describe()}")
    executed = execution_summary(ex, target.dry_run)
    played = ex.executed()
    executed.update(tip_and_mouth(cfg, played))
    if played.times.size:
        err = np.abs(played.angles[-1] - traj.angles[-1]).max()
        executed["final_error_deg"] = round(math.degrees(float(err)), 3)
    out = {"file": args.file, "samples": int(traj.times.size), "speed": speed,
           "motion_duration_s": round(traj.duration_s, 3), "target": target.describe(),
           "truncated_file": meta.truncated, "executed": executed, "render": args.render,
           "plot": args.plot}
    if args.json:
        emit_json(out)
    else:
        state = ("completed" if ex.report.completed
                 else f"STOPPED: {stopped_text(ex, target.dry_run)}")
        print(f"replay {args.file}: {state}; {traj.times.size} samples, "
              f"{traj.duration_s:.2f} s at speed {speed:g}; loop "
              f"{ex.report.loop.rate_hz:.1f} Hz, {ex.report.loop.missed} missed; "
              f"{ex.bus_stats.get('retries', 0)} retries, {ex.bus_stats.get('reboots', 0)} "
              f"servo reboots")
        print_outputs(args)
    if not ex.report.completed:
        print(f"trunkbot replay: {stopped_text(ex, target.dry_run)}", file=sys.stderr)
    return exit_code(ex)
