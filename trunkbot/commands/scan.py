"""``trunkbot scan``: find the serial adapter, then every servo on it (id, model, firmware, baud).

Without ``--port`` it lists the serial ports that look like Dynamixel adapters. With
``--port`` it broadcasts a PING at the config's baud, at ``--baud B``, or at every X-series
baud with ``--all-bauds`` (servos fresh out of the box answer at 57600 as id 1). Each servo
found is named by its part in the config (``joint 3 head``, ``gripper``), and the config's
servos that did not answer, the tip gripper's included, are listed as missing.
"""

from __future__ import annotations

import argparse
import sys

from trunkbot.commands._output import emit_json
from trunkbot.config import SERVO_BAUDS, TrunkConfig, load_config
from trunkbot.errors import BusError, ExitCode, UsageError
from trunkbot.hardware.adapters import serial_ports
from trunkbot.hardware.bus import DynamixelBus, ServoInfo

# Factory baud first: a fresh servo is found in the first pass.
SCAN_ORDER = (57_600, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 115_200, 9_600, 4_500_000)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", metavar="DEV", help="serial port to scan (without it: list "
                                                      "the ports that look like adapters)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--baud", type=int, metavar="B", help="scan this baud only "
                                                             "(default: the config's bus.baud)")
    group.add_argument("--all-bauds", action="store_true",
                       help="scan every X-series baud rate (about 10 s)")


def bauds_to_scan(args: argparse.Namespace, cfg: TrunkConfig) -> list[int]:
    if args.all_bauds:
        return [b for b in SCAN_ORDER if b in SERVO_BAUDS]
    if args.baud is not None:
        if args.baud not in SERVO_BAUDS:
            raise UsageError(f"--baud {args.baud} is not a Dynamixel X baud rate "
                             f"({', '.join(str(b) for b in SERVO_BAUDS)})")
        if not DynamixelBus.sdk_supports_baud(args.baud):
            raise UsageError(f"--baud {args.baud}: dynamixel-sdk cannot talk at this rate; "
                             f"choose 4000000 or lower")
        return [args.baud]
    return [cfg.bus.baud]


def scan_port(port: str, bauds: list[int]
              ) -> tuple[list[tuple[ServoInfo, int]], list[int], list[int]]:
    """((servo, baud) found, bauds the SDK cannot set, bauds with garbled replies)."""
    usable = [b for b in bauds if DynamixelBus.sdk_supports_baud(b)]
    skipped = [b for b in bauds if b not in usable]
    found: list[tuple[ServoInfo, int]] = []
    garbled: list[int] = []
    if not usable:
        return found, skipped, garbled
    bus = DynamixelBus(port, usable[0], ())
    bus.open()
    try:
        for baud in usable:
            bus.switch_baud(baud)
            servos, noisy = bus.broadcast_ping()
            found += [(s, baud) for s in servos]
            if noisy:
                garbled.append(baud)
    finally:
        bus.close()
    return found, skipped, garbled


def config_parts(cfg: TrunkConfig) -> dict[int, tuple[str, str]]:
    """id -> (part, model) of every servo the config names: "joint 3 head", "gripper"."""
    parts = {s.id: (f"joint {s.joint} {s.role}", s.model) for s in cfg.servos}
    if cfg.gripper is not None:
        parts[cfg.gripper.id] = ("gripper", cfg.gripper.model)
    return parts


def _list_ports(args: argparse.Namespace) -> int:
    ports = serial_ports()
    adapters = [p for p in ports if p.adapter]
    if args.json:
        emit_json({"ports": [p.as_dict() for p in ports],
                   "adapters": [p.device for p in adapters]})
    else:
        for p in ports:
            kind = p.adapter or "not a known Dynamixel adapter"
            print(f"{p.device}\t{kind}\t{p.description}")
    if not adapters:
        print("trunkbot scan: error: no serial port looks like a Dynamixel adapter (U2D2, "
              "USB2Dynamixel, OpenRB); plug it in, or give --port DEV", file=sys.stderr)
        return ExitCode.NOT_READY
    if not args.json:
        print(f"next: trunkbot scan --port {adapters[0].device} --all-bauds", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    if args.port is None:
        return _list_ports(args)
    # The config first: a bad file is reported before the port is touched.
    cfg = load_config(args.config)
    bauds = bauds_to_scan(args, cfg)
    found, skipped, garbled = scan_port(args.port, bauds)
    for b in skipped:
        print(f"trunkbot scan: {b} baud skipped: dynamixel-sdk cannot set it on a port",
              file=sys.stderr)
    ids = [s.id for s, _ in found]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    parts = config_parts(cfg)
    rows = [{"id": s.id, "model": s.model_name, "model_number": s.model_number,
             "firmware": s.firmware, "baud": baud,
             "part": parts[s.id][0] if s.id in parts else None} for s, baud in found]
    missing = [{"id": i, "part": part, "model": model} for i, (part, model) in
               sorted(parts.items()) if i not in ids]
    if args.json:
        emit_json({"port": args.port, "bauds": [b for b in bauds if b not in skipped],
                   "skipped_bauds": skipped, "servos": rows, "duplicate_ids": duplicates,
                   "garbled_bauds": garbled, "config": cfg.name, "missing": missing})
    else:
        if rows:
            print(f"{'id':>3}  {'model':<12} {'number':>6}  {'firmware':>8}  {'baud':>8}  part")
        for r in rows:
            print(f"{r['id']:>3}  {r['model'] or 'unknown':<12} {r['model_number']:>6}  "
                  f"{r['firmware']:>8}  {r['baud']:>8}  {r['part'] or '-'}")
    if found and missing:
        names = ", ".join(f"{m['id']} ({m['part']})" for m in missing[:6])
        more = f" and {len(missing) - 6} more" if len(missing) > 6 else ""
        print(f"trunkbot scan: warning: {len(missing)} servo(s) of {cfg.name} did not answer: "
              f"{names}{more}; check their cables and ids"
              + ("" if args.all_bauds else ", or try --all-bauds"), file=sys.stderr)
    for i in duplicates:
        print(f"trunkbot scan: warning: {ids.count(i)} servos answer as id {i}: connect them "
              f"one at a time and give each its id with 'trunkbot assign-id --port "
              f"{args.port} --id N'", file=sys.stderr)
    for b in garbled:
        print(f"trunkbot scan: warning: garbled replies at {b} baud: two servos may share an "
              f"id; connect them one at a time", file=sys.stderr)
    if not found:
        hint = "" if args.all_bauds else "; try --all-bauds"
        raise BusError(f"no servo answered on {args.port} at "
                       f"{', '.join(str(b) for b in bauds if b not in skipped)} baud: check the "
                       f"power supply and the cable{hint}")
    return 0
