"""``trunkbot calibrate``: record each servo's offset with the trunk held straight.

Torque goes off on every servo, and Drive Mode and Homing Offset are set to 0 where they are
not (the config holds offsets and directions; a Homing Offset left by Dynamixel Wizard would
otherwise be counted twice); the person holds the trunk straight and presses Enter; each
servo's offset becomes ``present - 2048`` (the straight pose is then 0 rad whatever the
servo's direction). With ``--range`` (or ``--range-seconds S``) the person then moves every
joint through its whole range and the extremes become the servo's min/max ticks. The values
are shown and, after a yes (or ``--yes``), written to a calibration file that the config
refers to with ``calibration: FILE``. Torque stays off at the end.

With a tip gripper in the config (``gripper:``) its torque goes off too, its Drive Mode and
Homing Offset are set to 0, and (with prompts, not with ``--yes``) the person closes its fingers
until they touch, presses Enter, opens them fully and presses Enter: the two angles become the
gripper's ``closed_deg`` and ``open_deg`` in the calibration file. Fingers that did not move
keep the config's angles.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np

from trunkbot.commands._output import emit_json
from trunkbot.config import TrunkConfig, default_config_path, load_config
from trunkbot.errors import ExitCode, UsageError
from trunkbot.files import check_output
from trunkbot.gripper import attach as attach_gripper
from trunkbot.gripper import to_deg
from trunkbot.gripper import use_config_frame as gripper_frame
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.calibration import GripperCalibration, ServoCalibration, write_calibration
from trunkbot.hardware.control_table import CENTER_TICK, TICKS_PER_TURN

SAMPLE_PERIOD_S = 0.01
QUARTER_TURN = 1024
# An offset above 15° (171 ticks) is warned about: a horn fitted with its marking on the case's
# is within a few degrees of center when the trunk is straight, so 15° is beyond any assembly
# tolerance or a hand holding the trunk not quite straight; it is a third of a ±45° pitch
# joint's travel, and the usual cause is a horn pushed onto its spline a tooth or two off.
LARGE_OFFSET_TICKS = 171
MAX_RANGE_SECONDS = 600.0
# Fingers taught closer together than this (degrees of the gripper's horn) did not move: a
# gripper's close-to-open travel is tens of degrees (the shipped one's is 90°).
GRIPPER_MIN_TRAVEL_DEG = 10.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", metavar="DEV", required=True, help="serial port")
    parser.add_argument("--out", metavar="FILE", help="calibration file to write (default: "
                        "the config's calibration file, else CONFIG.calibration.yaml)")
    parser.add_argument("--range", action="store_true", dest="record_range",
                        help="also record the range each joint is moved through "
                             "(until Enter)")
    parser.add_argument("--range-seconds", type=float, metavar="S",
                        help="record the range for S seconds instead of until Enter")
    parser.add_argument("--yes", action="store_true",
                        help="no prompts: the trunk is already straight, write without asking")


def _ask(question: str) -> str | None:
    """One line from stdin after a prompt on stderr (stdout stays for results); None at EOF."""
    sys.stderr.write(question)
    sys.stderr.flush()
    line = sys.stdin.readline()
    return None if line == "" else line.strip()


def teach_gripper(bus: DynamixelBus, cfg: TrunkConfig) -> dict[str, float] | None:
    """The gripper's angles (degrees) with its fingers touching and open, as the person holds
    them; None at EOF (nothing taught)."""
    g = cfg.gripper
    assert g is not None
    angles = {}
    for key, what in (("closed_deg", "Close the gripper's fingers until they touch"),
                      ("open_deg", f"Open them fully ({g.opening_m * 1000:.0f} mm apart)")):
        if _ask(f"{what}, then press Enter... ") is None:
            return None
        angles[key] = round(to_deg(bus.read_register(g.id, "Present Position")), 1)
    return angles


def gripper_result(cfg: TrunkConfig, present_deg: float, taught: dict[str, float] | None,
                   scripted: bool) -> tuple[GripperCalibration | None, dict[str, object],
                                            list[str]]:
    """(what goes into the file, the JSON row, warnings) for the taught angles; ``scripted``:
    --yes, so there were no prompts to teach them at."""
    g = cfg.gripper
    assert g is not None
    row: dict[str, object] = {"id": g.id, "model": g.model, "present_deg": present_deg,
                              "closed_deg": g.closed_deg, "open_deg": g.open_deg,
                              "old_closed_deg": g.closed_deg, "old_open_deg": g.open_deg,
                              "taught": False}
    if taught is None:
        why = ("--yes skips the prompts that teach them" if scripted else
               "stdin ended before they were taught; run calibrate at a terminal to teach them")
        return None, row, [f"servo {g.id} (the gripper): its open and closed angles stay as "
                           f"configured ({why})"]
    travel = abs(taught["open_deg"] - taught["closed_deg"])
    if travel < GRIPPER_MIN_TRAVEL_DEG:
        return None, row, [f"servo {g.id} (the gripper) moved {travel:.1f}° between closed "
                           f"and open (less than {GRIPPER_MIN_TRAVEL_DEG:g}°): its angles stay "
                           f"as configured; calibrate again, closing and opening its fingers"]
    row.update(taught, taught=True)
    return GripperCalibration(g.id, taught["closed_deg"], taught["open_deg"]), row, []


def default_output(cfg: TrunkConfig, config_arg: str | None) -> Path:
    if cfg.calibration:
        return Path(cfg.calibration)
    if config_arg:
        p = Path(config_arg)
        return p.with_name(f"{p.stem}.calibration.yaml")
    return Path.cwd() / "trunk.calibration.yaml"


def record_range(bus: DynamixelBus, seconds: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest present ticks ``(2N,)`` while the person moves the joints."""
    done = threading.Event()
    if seconds is None:
        def wait_for_enter() -> None:
            sys.stdin.readline()
            done.set()
        threading.Thread(target=wait_for_enter, daemon=True).start()
        sys.stderr.write("Move every joint through its whole range, then press Enter... ")
        sys.stderr.flush()
    end = None if seconds is None else time.monotonic() + seconds
    first = bus.read_present()
    lo, hi = first.copy(), first.copy()
    while not done.is_set() and (end is None or time.monotonic() < end):
        present = bus.read_present()
        np.minimum(lo, present, out=lo)
        np.maximum(hi, present, out=hi)
        time.sleep(SAMPLE_PERIOD_S)
    return lo, hi


def run(args: argparse.Namespace) -> int:
    seconds = args.range_seconds
    if seconds is not None and not (math.isfinite(seconds) and 0 < seconds <= MAX_RANGE_SECONDS):
        raise UsageError(f"--range-seconds {seconds:g}: give the seconds to record the range "
                         f"for, more than 0 and at most {MAX_RANGE_SECONDS:g} (e.g. 10)")
    cfg = load_config(args.config)
    want_range = args.record_range or args.range_seconds is not None
    if args.yes and args.record_range and args.range_seconds is None:
        raise UsageError("--yes with --range needs --range-seconds S (no Enter to wait for)")
    out = Path(args.out) if args.out else default_output(cfg, args.config)
    # before the trunk goes limp: a path that cannot be written must not cost a calibration
    check_output(out, "calibration file",
                 not_same_as=[args.config] if args.config else [default_config_path()])

    bus = DynamixelBus.from_config(cfg, port=args.port)
    bus.open()
    try:
        bus.verify_chain()
        frame_notes = bus.use_config_frame()  # torque off; readings in the config's frame
        if cfg.gripper is not None:
            attach_gripper(bus, cfg.gripper)
            frame_notes += gripper_frame(bus, cfg.gripper)
        for note in frame_notes:
            print(f"trunkbot calibrate: note: {note}", file=sys.stderr)
        if not args.yes:
            answer = _ask("Torque is off. Hold the trunk straight, then press Enter... ")
            if answer is None:
                raise UsageError("no answer on stdin; nothing written (use --yes to script)")
        straight = bus.read_present()
        taught = None
        if cfg.gripper is not None:
            grip_now = round(to_deg(bus.read_register(cfg.gripper.id, "Present Position")), 1)
            if not args.yes:
                taught = teach_gripper(bus, cfg)
        lo = hi = None
        if want_range:
            lo, hi = record_range(bus, args.range_seconds)
    finally:
        bus.close(hold=False)
    for warning in bus.warnings:
        print(f"trunkbot calibrate: warning: {warning}", file=sys.stderr)

    entries = []
    notes = []
    for k, s in enumerate(cfg.servos):
        offset = int(straight[k]) - CENTER_TICK
        degrees = abs(offset) * 360.0 / TICKS_PER_TURN
        if abs(offset) > QUARTER_TURN:
            notes.append(f"servo {s.id} (joint {s.joint} {s.role}) is {offset} ticks from "
                         f"center when straight: is its horn mounted a quarter turn off?")
        elif abs(offset) > LARGE_OFFSET_TICKS:
            notes.append(f"servo {s.id} (joint {s.joint} {s.role}): offset {offset} ticks "
                         f"({degrees:.0f}°) is large (more than {LARGE_OFFSET_TICKS} ticks, "
                         f"15°): the horn may be mounted a spline tooth off; check that its "
                         f"marking lines up with the case, or that the trunk was straight")
        lo_k = hi_k = None
        if lo is not None and hi is not None:
            if hi[k] > lo[k]:
                lo_k, hi_k = int(lo[k]), int(hi[k])
            else:
                notes.append(f"servo {s.id} (joint {s.joint} {s.role}) did not move: its "
                             f"limits stay as configured")
        entries.append(ServoCalibration(s.id, s.joint, s.role, offset, lo_k, hi_k))

    grip_entry, grip_row = None, None
    if cfg.gripper is not None:
        grip_entry, grip_row, grip_notes = gripper_result(cfg, grip_now, taught, args.yes)
        notes += grip_notes
    rows = [{"id": e.id, "joint": e.joint, "role": e.role, "present": int(straight[k]),
             "offset_ticks": e.offset_ticks, "old_offset_ticks": cfg.servos[k].offset_ticks,
             "min_ticks": e.min_ticks, "max_ticks": e.max_ticks}
            for k, e in enumerate(entries)]
    if not args.json:
        print(f"{'id':>3} {'joint':>5} {'role':<5} {'present':>7} {'offset':>6} {'was':>5}"
              + (f" {'min':>5} {'max':>5}" if want_range else ""))
        for r in rows:
            line = (f"{r['id']:>3} {r['joint']:>5} {r['role']:<5} {r['present']:>7} "
                    f"{r['offset_ticks']:>6} {r['old_offset_ticks']:>5}")
            if want_range:
                ends = ["-" if r[key] is None else str(r[key])
                        for key in ("min_ticks", "max_ticks")]
                line += f" {ends[0]:>5} {ends[1]:>5}"
            print(line)
        if grip_row is not None:
            print(f"{grip_row['id']:>3} {'tip':>5} {'grip':<5} {grip_row['present_deg']:>6.1f}° "
                  f"closed {grip_row['closed_deg']:g}° (was {grip_row['old_closed_deg']:g}°), "
                  f"open {grip_row['open_deg']:g}° (was {grip_row['old_open_deg']:g}°)")
    for note in notes:
        print(f"trunkbot calibrate: warning: {note}", file=sys.stderr)

    write = args.yes
    if not write:
        what = f"{len(entries)} servos" + (" and the gripper" if grip_entry else "")
        answer = _ask(f"Write these {what} to {out}? [y/N] ")
        write = answer is not None and answer.lower() in ("y", "yes")
    if write:
        write_calibration(out, cfg.name, entries, grip_entry)
    referenced = cfg.calibration is not None and Path(cfg.calibration).resolve() == out.resolve()
    if args.json:
        emit_json({"written": bool(write), "file": str(out), "referenced_by_config": referenced,
                   "servos": rows, "gripper": grip_row, "warnings": notes})
    elif write:
        print(f"wrote {out}", file=sys.stderr)
    if write and not referenced:
        if args.config:
            print(f"next: add 'calibration: {out.resolve()}' to {args.config}",
                  file=sys.stderr)
        else:  # the built-in config lives in the package: the user needs a copy of it
            print(f"next: this used the built-in config; copy it ('cp {default_config_path()} "
                  f"mytrunk.yaml'), add 'calibration: {out.resolve()}' to the copy, and give "
                  f"--config mytrunk.yaml to every command", file=sys.stderr)
    if not write:
        print("trunkbot calibrate: nothing written", file=sys.stderr)
        return ExitCode.NOT_READY
    return 0
