"""``trunkbot assign-id``: give the one connected servo its id and the chain's baud rate.

A trunk is built one servo at a time: connect a servo fresh out of its box (id 1 at
57600 baud), run ``trunkbot assign-id --port DEV --id N``, connect the next. The command finds
the servo at whatever baud it is set to, refuses when more than one answers (two servos with
the same id would both take the new one), then writes ID and Baud Rate (EEPROM, torque off)
and checks that the servo answers with its new id at the new baud.
"""

from __future__ import annotations

import argparse
import sys

from trunkbot.commands._output import emit_json
from trunkbot.commands.scan import SCAN_ORDER
from trunkbot.config import SERVO_BAUDS, load_config
from trunkbot.errors import BusError, UsageError
from trunkbot.hardware.bus import DynamixelBus, ServoInfo
from trunkbot.hardware.control_table import baud_to_value
from trunkbot.hardware.ids import id_ranges


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", metavar="DEV", required=True, help="serial port")
    parser.add_argument("--id", type=int, required=True, metavar="N", dest="new_id",
                        help="the id to give the servo (0..252)")
    parser.add_argument("--baud", type=int, metavar="B",
                        help="the baud rate to give it (default: the config's bus.baud)")
    parser.add_argument("--force", action="store_true",
                        help="assign an id the config's servo map does not list")


def find_single_servo(bus: DynamixelBus, bauds: list[int], target: int
                      ) -> tuple[ServoInfo, int]:
    """The one servo on the port and its baud; BusError if none or several answer.

    Stops at the first baud where something answers, but always listens at the target baud
    too: servos already given their id live there.
    """
    order = [b for b in SCAN_ORDER if b in bauds]
    found: list[tuple[ServoInfo, int]] = []
    garbled: list[int] = []
    scanned: set[int] = set()
    for baud in order:
        if found and baud != target:
            continue
        if baud in scanned:
            continue
        bus.switch_baud(baud)
        servos, noisy = bus.broadcast_ping()
        scanned.add(baud)
        found += [(s, baud) for s in servos]
        if noisy:
            garbled.append(baud)
        if found and target in scanned:
            break
    if not found and not garbled:
        raise BusError(f"no servo answered on {bus.port_name} at any baud "
                       f"({', '.join(str(b) for b in order)}); check its power and cable")
    if len(found) > 1 or garbled:
        what = ", ".join(f"id {s.id} at {b}" for s, b in found)
        if garbled:
            what += (", " if what else "") + "garbled replies at " + ", ".join(
                str(b) for b in garbled)
        raise BusError(f"more than one servo answers on {bus.port_name} ({what}); connect "
                       f"only the servo to assign, then run assign-id again")
    return found[0]


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    new_id = args.new_id
    if not 0 <= new_id <= 252:
        raise UsageError(f"--id {new_id}: servo ids are 0..252")
    target = cfg.bus.baud if args.baud is None else args.baud
    if target not in SERVO_BAUDS:
        raise UsageError(f"--baud {target} is not a Dynamixel X baud rate "
                         f"({', '.join(str(b) for b in SERVO_BAUDS)})")
    if not DynamixelBus.sdk_supports_baud(target):
        raise UsageError(f"--baud {target}: dynamixel-sdk cannot talk at this rate; "
                         f"choose 4000000 or lower")
    usable = [b for b in SERVO_BAUDS if DynamixelBus.sdk_supports_baud(b)]
    slot = next((s for s in cfg.servos if s.id == new_id), None)
    if slot is None and not args.force:
        raise UsageError(f"--id {new_id}: {cfg.name}'s servo map ({cfg.source}) has no servo "
                         f"{new_id} (its ids are {id_ranges(s.id for s in cfg.servos)}); give "
                         f"one of those, or add --force to assign it anyway")

    bus = DynamixelBus(args.port, target, ())
    bus.open()
    try:
        info, old_baud = find_single_servo(bus, usable, target)
        bus.switch_baud(old_baud)
        bus.ensure_status_replies(info.id)  # so that the writes below are acknowledged
        bus.write_register(info.id, "Torque Enable", 0)  # the EEPROM is locked otherwise
        if info.id != new_id:
            bus.write_register(info.id, "ID", new_id)
        if old_baud != target:
            bus.write_register(new_id, "Baud Rate", baud_to_value(target))
            bus.switch_baud(target)
        check = bus.ping(new_id)
        if check is None:
            raise BusError(f"servo did not answer as id {new_id} at {target} baud after the "
                           f"change; power-cycle it and run 'trunkbot scan --port "
                           f"{args.port} --all-bauds'")
    finally:
        bus.close()

    result = {"port": args.port, "model": info.model_name, "model_number": info.model_number,
              "firmware": info.firmware, "old_id": info.id, "old_baud": old_baud,
              "id": new_id, "baud": target,
              "joint": slot.joint if slot else None, "role": slot.role if slot else None,
              "config_model": slot.model if slot else None}
    if args.json:
        emit_json(result)
    else:
        where = (f"joint {slot.joint} {slot.role} in {cfg.name}" if slot
                 else f"not in {cfg.name}'s servo map")
        print(f"{info.model_name or info.model_number} (firmware {info.firmware}): id "
              f"{info.id} -> {new_id}, {old_baud} -> {target} baud ({where})")
    if slot is not None and info.model_name != slot.model:
        print(f"trunkbot assign-id: warning: the config wants a {slot.model} as id {new_id}, "
              f"this servo is a {info.model_name or info.model_number}", file=sys.stderr)
    if target != cfg.bus.baud:
        print(f"trunkbot assign-id: warning: this servo now talks at {target} baud, but "
              f"{cfg.source} says bus.baud {cfg.bus.baud}: check and every motion will not "
              f"find it until the two agree", file=sys.stderr)
    following = [s.id for s in cfg.servos if s.id > new_id]
    if following and not args.json:
        print(f"next: connect the next servo and run 'trunkbot assign-id --port {args.port} "
              f"--id {following[0]}'", file=sys.stderr)
    return 0
