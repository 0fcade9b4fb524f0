"""``trunkbot virtual-bus``: serve an emulated servo chain on a pseudo-terminal.

The first line on stdout is the port path (with ``--json``: one JSON object with ``port``,
``baud`` and ``ids``); then the chain is served until Ctrl-C or SIGTERM, and the command
exits 0. The chain is the configured trunk's servo map (ids and models) unless ``--ids``
gives another one.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from types import FrameType

from trunkbot.errors import BusError, ConfigError, UsageError
from trunkbot.hardware.control_table import MODELS, baud_to_value
from trunkbot.sim.chain import Chain
from trunkbot.sim.clock import RealClock
from trunkbot.sim.faults import FAULT_SYNTAX, FaultPlan, FaultSpecError, parse_fault_spec
from trunkbot.sim.ports import VirtualBus

DEFAULT_MODEL = "XM430-W350"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--baud", type=int, default=None, metavar="B",
                        help="the chain's baud rate in bps (default: the config's bus.baud)")
    parser.add_argument("--wire-timing", action="store_true",
                        help="answer after bytes x 10 / baud plus the Return Delay Time, "
                             "like a real bus (default: answer at once)")
    parser.add_argument("--fault", action="append", default=[], metavar="SPEC",
                        help=f"inject a fault, repeatable: {FAULT_SYNTAX}")
    parser.add_argument("--ids", default=None, metavar="IDS",
                        help="serve these ids instead of the config's servo map, e.g. 1-40 "
                             "or 1,2,5-8")
    parser.add_argument("--model", default=None, choices=sorted(MODELS),
                        help=f"model of the --ids servos (default: {DEFAULT_MODEL}); the "
                             f"config's servo map names each servo's own model")
    parser.add_argument("--grip-width", default=None, metavar="M",
                        help="an object this wide (m) lies between the gripper's fingers "
                             "whenever they close (default: nothing: the gripper closes on "
                             "air)")
    parser.add_argument("--physics", action="store_true",
                        help="the servos drive a MuJoCo model of the configured trunk (gravity, "
                             "inertia, the firmware's position loop; needs trunkbot[physics]; "
                             "see docs/physics.md)")
    parser.add_argument("--firmware", type=int, default=None, metavar="V",
                        help="firmware version the servos report (default: the model's; "
                             "older than 45 (X430) / 46 (X330) disables Fast Sync Read)")


def _parse_ids(text: str) -> list[int]:
    ids: list[int] = []
    try:
        for part in text.split(","):
            lo, sep, hi = part.partition("-")
            if sep and int(lo) > int(hi):
                raise UsageError(f"--ids {text!r}: the range {part} is reversed; write it low "
                                 f"to high ({int(hi)}-{int(lo)})")
            ids.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
    except ValueError:
        raise UsageError(f"--ids {text!r}: expected ids like 1-40 or 1,2,5-8") from None
    bad = [i for i in ids if not 0 <= i <= 252]
    if bad:
        raise UsageError(f"--ids {text!r}: servo id {bad[0]} is outside 0..252")
    if not ids:
        raise UsageError(f"--ids {text!r}: expected ids like 1-40 or 1,2,5-8")
    if len(set(ids)) != len(ids):
        raise UsageError(f"--ids {text!r}: an id is listed twice")
    return ids


def _servo_map(args: argparse.Namespace) -> tuple[list[tuple[int, str]], int, int]:
    """(servo map, baud, return delay in register units) from --ids or the config."""
    if args.ids is not None:
        baud = args.baud if args.baud is not None else 1_000_000
        model = args.model or DEFAULT_MODEL
        return [(i, model) for i in _parse_ids(args.ids)], baud, 250
    if args.model is not None:
        raise UsageError(f"--model {args.model} is the model of the --ids servos; without "
                         f"--ids the config's servo map gives each servo its model (add --ids "
                         f"1-40, or leave out --model)")
    try:
        from trunkbot.config import load_config
    except ImportError:
        raise ConfigError("the trunk config loader (trunkbot.config) is not available; "
                          "give the chain with --ids 1-40 [--model XM430-W350]") from None
    cfg = load_config(args.config)
    baud = args.baud if args.baud is not None else cfg.bus.baud
    delay = getattr(cfg.bus, "return_delay_us", 500) // 2
    servo_map = [(s.id, s.model) for s in cfg.servos]
    if cfg.gripper is not None:
        servo_map.append((cfg.gripper.id, cfg.gripper.model))
    return servo_map, baud, delay


def build_chain(args: argparse.Namespace) -> Chain:
    if args.firmware is not None and not 0 <= args.firmware <= 255:
        raise UsageError(f"--firmware {args.firmware}: Firmware Version is one byte, 0..255 "
                         f"(e.g. 44 for X430 firmware without Fast Sync Read)")
    servo_map, baud, delay = _servo_map(args)
    try:
        baud_to_value(baud)
    except ValueError as exc:
        raise UsageError(f"--baud {baud}: {exc}") from None
    faults = FaultPlan()
    try:
        for spec in args.fault:
            parse_fault_spec(spec, faults)
        faults.check_ids(i for i, _ in servo_map)  # a fault for a servo not served: refused
    except FaultSpecError as exc:
        message = str(exc)
        raise UsageError(message if message.startswith("--fault") else
                         f"--fault: {message}") from None
    try:
        chain = Chain.from_servo_map(servo_map, baud=baud, clock=RealClock(),
                                     firmware=args.firmware, faults=faults)
    except (KeyError, ValueError) as exc:
        raise ConfigError(f"cannot build the emulated chain: {exc.args[0]}") from None
    for s in chain.servos:
        s.set("Return Delay Time", delay)
    if args.grip_width is not None:
        _place_grip_object(args, chain)
    return chain


def _place_grip_object(args: argparse.Namespace, chain: Chain) -> None:
    from trunkbot.config import load_config
    from trunkbot.sim.gripper import place_object

    try:
        width = float(args.grip_width)
    except ValueError:
        width = math.nan
    if not math.isfinite(width) or width <= 0:
        raise UsageError(f"--grip-width {args.grip_width!r}: give the object's width in "
                         f"metres, e.g. 0.024")
    cfg = load_config(args.config)
    if cfg.gripper is None or args.ids is not None:
        raise UsageError("--grip-width needs a config with a gripper: section (and no --ids)")
    place_object(chain.servo(cfg.gripper.id), cfg.gripper, width)


def run(args: argparse.Namespace) -> int:
    chain = build_chain(args)
    if args.physics:
        if args.ids is not None:
            raise UsageError("--physics simulates the configured trunk; leave out --ids (the "
                             "config's servo map is the chain)")
        from trunkbot.config import load_config
        from trunkbot.sim.physics import PhysicsWorld

        PhysicsWorld(load_config(args.config), chain)  # attaches itself to the servos
    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    old = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        bus = VirtualBus(chain, wire_timing=args.wire_timing).start()
    except OSError as exc:
        raise BusError(f"cannot create a pseudo-terminal ({exc}); "
                       "the emulator needs a Linux/macOS pty") from None
    baud = chain.servos[0].baud if chain.servos else None
    try:
        if args.json:
            print(json.dumps({"port": bus.port, "baud": baud, "ids": chain.ids}), flush=True)
        else:
            print(bus.port, flush=True)
            print(f"trunkbot virtual-bus: serving {len(chain.ids)} servos at {baud} bps on "
                  f"{bus.port}; Ctrl-C to stop", file=sys.stderr, flush=True)
        while not stop.wait(0.2):
            if bus.error is not None:
                raise BusError(f"the emulator stopped: {bus.error}")
    finally:
        bus.close()
        for sig, handler in old.items():
            signal.signal(sig, handler)
    return 0
