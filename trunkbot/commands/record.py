"""`trunkbot record FILE --port DEV`: teach by hand — torque off, sample present positions."""

from __future__ import annotations

import argparse
import math
import sys

from trunkbot.commands._output import emit_json
from trunkbot.config import load_config
from trunkbot.controller import StopRequest, stop_on_signals
from trunkbot.errors import ExitCode, UsageError
from trunkbot.files import check_output
from trunkbot.gripper import attach as attach_gripper
from trunkbot.gripper import use_config_frame as gripper_frame
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.motion.motion_file import MotionMeta, MotionWriter
from trunkbot.recording import record_by_hand
from trunkbot.sim.clock import RealClock


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="motion file to write (CSV)")
    p.add_argument("--port", metavar="DEV", required=True, help="serial port of the chain")
    p.add_argument("--rate", default="50", help="samples per second (default 50)")
    p.add_argument("--duration", default=None, help="seconds to record (default: until Ctrl-C)")


def _positive(text: str | None, name: str) -> float | None:
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"{name}: '{text}' is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise UsageError(f"{name}: must be a number > 0, got {text}")
    return value


def run(args: argparse.Namespace) -> int:
    rate = _positive(args.rate, "--rate")
    duration = _positive(args.duration, "--duration")
    assert rate is not None
    if rate > 500:
        raise UsageError(f"--rate: {rate:g} Hz is more than the bus can sample (at most 500)")
    check_output(args.file, "recording", (".csv",), overwrite=False)  # before the bus
    cfg = load_config(args.config)
    bus = DynamixelBus.from_config(cfg, port=args.port)
    bus.open()
    stop = StopRequest()
    try:
        report = bus.verify_chain()
        if not report.ok:
            raise UsageError(f"{bus.port_name}: the chain does not match {cfg.source}: "
                             f"{'; '.join(report.problems[:3])}")
        notes = bus.use_config_frame()  # torque off; positions as replay reads them
        if cfg.gripper is not None:  # its angle goes into the gripper column
            attach_gripper(bus, cfg.gripper)
            notes += gripper_frame(bus, cfg.gripper)
        for note in notes:
            print(f"trunkbot record: note: {note}", file=sys.stderr)
        if not args.json:
            until = f"for {duration:g} s" if duration else "until Ctrl-C"
            print(f"recording {args.file} at {rate:g} Hz {until}: torque is off, move the "
                  f"trunk by hand", file=sys.stderr, flush=True)
        meta = MotionMeta.for_trunk(cfg, "record", rate_hz=rate)
        with MotionWriter(args.file, meta, gripper_column=cfg.gripper is not None) as writer, \
                stop_on_signals(stop):
            rec = record_by_hand(bus, JointMap.from_config(cfg), RealClock(), writer,
                                 rate_hz=rate, duration_s=duration, stop=stop,
                                 limits_rad=cfg.limits_rad, gripper=cfg.gripper)
    finally:
        bus.close(hold=False)
    for warning in rec.beyond_limits:
        print(f"trunkbot record: warning: {warning}", file=sys.stderr)
    out = {"file": args.file, "samples": rec.samples, "duration_s": round(rec.duration_s, 3),
           "rate_hz": rate, "missed": rec.missed, "stopped": rec.stopped,
           "beyond_limits": rec.beyond_limits}
    if args.json:
        emit_json(out)
    else:
        print(f"{args.file}: {rec.samples} samples, {rec.duration_s:.2f} s"
              + (f" ({rec.stopped})" if rec.stopped else ""))
    if stop.is_set():
        return ExitCode.INTERRUPTED
    return ExitCode.OK if rec.stopped is None else ExitCode.BUS
