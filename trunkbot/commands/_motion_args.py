"""Command-line pieces shared by the commands that move servos (feed, replay): the target
flags, the output checks, progress lines, the run's summary and its exit code."""

from __future__ import annotations

import argparse
import sys

from trunkbot.commands._output import next_step
from trunkbot.errors import ExitCode, UsageError
from trunkbot.execute import Execution, Progress, Target
from trunkbot.files import check_output


def add_target_arguments(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--dry-run", action="store_true",
                       help="run on the emulated servo chain (same code path as hardware)")
    where.add_argument("--port", metavar="DEV", help="serial port of the physical chain")
    p.add_argument("--realtime", action="store_true",
                   help="dry run in real time with wire timing (default: virtual time)")
    p.add_argument("--fault", metavar="SPEC", action="append", default=[],
                   help="dry run only: inject an emulator fault, e.g. drop:3, unplug:7@2.0, "
                        "overload:12@1.5 (see 'trunkbot virtual-bus --help')")
    p.add_argument("--release-torque", action="store_true",
                   help="let bring-up switch torque off on a chain that holds a pose, where "
                        "its EEPROM settings must be rewritten (support the trunk first)")
    p.add_argument("--physics", action="store_true",
                   help="dry run only: the emulated servos drive a MuJoCo model of the trunk "
                        "(and the scene) with the firmware's position loop (needs "
                        "trunkbot[physics]; see docs/physics.md)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.add_argument("--render", metavar="FILE.html|.gif|.png",
                   help="draw what the servos did: a 3-D page (HTML), an animation (GIF) or "
                        "key frames (PNG)")
    p.add_argument("--plot", metavar="FILE.png",
                   help="plot, per joint, goal against present position, tracking error and "
                        "current or load, with the phases and events")


RENDER_SUFFIXES = (".gif", ".png", ".html")
PLOT_SUFFIXES = (".png",)
MOTION_SUFFIXES = (".csv",)


def check_motion_outputs(args: argparse.Namespace, inputs: tuple[str, ...] = ()) -> None:
    """--render and --record checked before anything moves: a typo must not cost a motion.

    A recording never replaces an existing file (nor the file being replayed).
    """
    if getattr(args, "render", None) is not None:
        check_output(args.render, "picture (--render)", RENDER_SUFFIXES)
    if getattr(args, "plot", None) is not None:
        check_output(args.plot, "plot (--plot)", PLOT_SUFFIXES)
    if getattr(args, "record", None) is not None:
        check_output(args.record, "recording (--record)", MOTION_SUFFIXES, overwrite=False,
                     not_same_as=inputs)


def print_outputs(args: argparse.Namespace) -> None:
    """Where the picture and the recording went (human output)."""
    if getattr(args, "render", None):
        print(f"  picture: {args.render}")
    if getattr(args, "plot", None):
        print(f"  plot: {args.plot}")
    if getattr(args, "record", None):
        print(f"  recording: {args.record}")


def target_from(args: argparse.Namespace) -> Target:
    if args.fault and not args.dry_run:
        raise UsageError("--fault works only with --dry-run (it injects faults into the "
                         "emulated chain)")
    if args.realtime and not args.dry_run:
        raise UsageError("--realtime is for --dry-run (hardware always runs in real time)")
    physics = bool(getattr(args, "physics", False))
    if physics and not args.dry_run:
        raise UsageError("--physics works only with --dry-run (it simulates the trunk the "
                         "emulated servos drive)")
    if physics and args.realtime:
        raise UsageError("--physics runs in virtual time; leave out --realtime")
    return Target(dry_run=bool(args.dry_run), port=args.port, realtime=bool(args.realtime),
                  faults=tuple(args.fault), physics=physics,
                  release_torque=bool(args.release_torque))


def progress_printer(args: argparse.Namespace) -> Progress | None:
    """Progress lines on stderr, unless --no-progress."""
    if args.no_progress:
        return None

    def show(phase: str, t: float, total: float, rate: float) -> None:
        print(f"  {phase or 'moving':<16} {t:6.1f} / {total:.1f} s   {rate:6.1f} Hz",
              file=sys.stderr, flush=True)

    return show


def stopped_text(ex: Execution, dry_run: bool) -> str | None:
    """Why the motion stopped, with the command that looks into it (None: it did not)."""
    r = ex.report
    if r.stopped is None:
        return None
    return r.stopped + next_step(getattr(r.fault, "next_command", None), dry_run)


def execution_summary(ex: Execution, dry_run: bool = False) -> dict[str, object]:
    """What ``--json`` prints about a run."""
    r = ex.report
    return {
        "completed": r.completed,
        "stopped": stopped_text(ex, dry_run),
        "interrupted": r.interrupted,
        "ease_in_s": round(r.ease_in_s, 3),
        "duration_s": round(float(r.telemetry.t_s[-1]) if r.telemetry.t_s.size else 0.0, 3),
        "limit_violations": r.safety.position_clamps,
        "speed_clamps": r.safety.speed_clamps,
        "acceleration_clamps": r.safety.acceleration_clamps,
        "first_violation": r.safety.first_violation,
        "first_dynamics_violation": r.safety.first_dynamics_violation,
        "loop": r.loop.as_dict(),
        "bus": {"retries": ex.bus_stats.get("retries", 0),
                "timeouts": ex.bus_stats.get("timeouts", 0),
                "crc_errors": ex.bus_stats.get("crc_errors", 0),
                "reboots": ex.bus_stats.get("reboots", 0),
                "bytes_per_cycle": ex.bus_stats.get("bytes_per_cycle", 0)},
        "warnings": ex.warnings,
        **({"physics": ex.physics} if ex.physics is not None else {}),
    }


def exit_code(ex: Execution) -> int:
    if ex.report.interrupted:
        return ExitCode.INTERRUPTED
    return ExitCode.OK if ex.report.completed else ExitCode.STOPPED
