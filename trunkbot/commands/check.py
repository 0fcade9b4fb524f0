"""``trunkbot check``: the configured chain against what answers on the port.

Checks every configured id (and the tip gripper's) answers with its model, reports firmware
(and whether it has Fast Sync Read), hardware errors latched in Hardware Error Status (70)
(``--reboot`` clears them), the EEPROM settings that differ from the config (``--apply``
writes them, torque off), the USB latency timer, and the bus budget against ``bus.rate_hz``.
Exit 0 when the chain is ready, 1 when something differs; with ``--json`` one object says
what.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import Any

from trunkbot.commands._output import emit_json
from trunkbot.config import load_config
from trunkbot.errors import BusError, ExitCode
from trunkbot.gripper import use_config_frame
from trunkbot.hardware.bus import EEPROM_SETTINGS, ChainReport, DynamixelBus
from trunkbot.hardware.faults import decode_hardware_error, hardware_error_advice
from trunkbot.hardware.latency import RECOMMENDED_MS, latency_fix


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", metavar="DEV", required=True, help="serial port")
    parser.add_argument("--apply", action="store_true",
                        help="write the settings that differ (torque goes off), then check "
                             "again")
    parser.add_argument("--release-torque", action="store_true",
                        help="with --apply: switch torque off on a chain that holds a pose to "
                             "write its EEPROM settings (support the trunk first)")
    parser.add_argument("--reboot", action="store_true",
                        help="reboot the servos with a latched hardware error (clears it; "
                             "torque stays off), then check again")


def _hardware_errors(bus: DynamixelBus, report: ChainReport) -> dict[int, int]:
    """id -> Hardware Error Status (70) bits, for every answering servo with an error latched.

    Read from the register itself: a group read drops the status packet's alert bit, and a
    servo that latched an error (and turned its torque off) still answers everything else.
    """
    return {sid: bits for sid, bits in _read_each(bus, report, "Hardware Error Status").items()
            if bits}


def _read_each(bus: DynamixelBus, report: ChainReport, name: str) -> dict[int, int]:
    """Register ``name`` of every servo the survey found: id -> value. A servo that stopped
    answering since the survey is left out (the next check says missing)."""
    values = {}
    for spec in bus.servos:
        if spec.id in report.found:
            with contextlib.suppress(BusError):
                values[spec.id] = bus.read_register(spec.id, name)
    return values


def _eeprom_differences(bus: DynamixelBus, report: ChainReport
                        ) -> list[tuple[int, str, int, int]]:
    """(id, register, on the servo, configured) for the EEPROM settings that differ."""
    good = {sid for sid in report.found} - {sid for sid, _, _ in report.wrong_model}
    diffs = []
    for k, spec in enumerate(bus.servos):
        if spec.id not in good:
            continue
        want = bus.configured_values(k)
        for name in EEPROM_SETTINGS:
            have = bus.read_register(spec.id, name)
            if have != want[name]:
                diffs.append((spec.id, name, have, want[name]))
    return diffs


def _gain_differences(bus: DynamixelBus, report: ChainReport
                      ) -> list[tuple[int, str, int, int]]:
    """(id, register, on the servo, configured) for the config's gains a servo lacks."""
    good = {sid for sid in report.found} - {sid for sid, _, _ in report.wrong_model}
    try:
        return bus.gain_differences(good)
    except BusError:
        return []  # a servo that went silent since the survey: the next check says missing


def _gain_warnings(gains: list[tuple[int, str, int, int]]) -> list[str]:
    """One line per gain register that differs. Not a problem: gains are RAM, back at their
    factory values after every power-up, and every motion command writes them at bring-up."""
    by_register: dict[str, list[tuple[int, int, int]]] = {}
    for sid, name, have, want in gains:
        by_register.setdefault(name, []).append((sid, have, want))
    out = []
    for name, rows in by_register.items():
        sid, have, want = rows[0]
        more = f" (and {len(rows) - 1} more)" if len(rows) > 1 else ""
        out.append(f"{name} differs on {len(rows)} servo(s): id {sid} has {have}, the config "
                   f"says {want}{more}; it is RAM: every motion command writes it at bring-up, "
                   f"--apply writes it now")
    return out


def _outside_limits(bus: DynamixelBus, report: ChainReport) -> list[str]:
    """Servos that sit outside their position limits: torque on would be refused there."""
    wrong = {sid for sid, _, _ in report.wrong_model}
    present_of = _read_each(bus, report, "Present Position")
    out = []
    for k, spec in enumerate(bus.servos):
        present = present_of.get(spec.id)
        if present is None or spec.id in wrong:
            continue
        lo, hi = (int(v) for v in bus.limits_ticks[k])
        if not lo <= present <= hi:
            out.append(f"{bus.label(spec.id)}: at {present}, outside its limits {lo}..{hi}; "
                       f"torque on would be refused: move it by hand into range")
    return out


def _expired_watchdogs(bus: DynamixelBus, report: ChainReport) -> list[str]:
    """Servos whose Bus Watchdog expired (the last host went silent while torque was on):
    they refuse every goal until 0 is written to it (e-manual, Bus Watchdog)."""
    expired = [sid for sid, value in _read_each(bus, report, "Bus Watchdog").items()
               if value in (-1, 255)]
    if not expired:
        return []
    who = bus.label(expired[0]) + (f" and {len(expired) - 1} more" if len(expired) > 1 else "")
    return [f"{who}: Bus Watchdog expired (the last program stopped talking to it): it refuses "
            f"goals until 0 is written to Bus Watchdog (98); --apply, or any trunkbot motion, "
            f"clears it"]


def inspect(bus: DynamixelBus, rate_hz: float, apply: bool, reboot: bool = False,
            release_torque: bool = False
            ) -> dict[str, Any]:
    report = bus.survey()
    bus.fast_sync_read = report.fast_sync_read
    latched = _hardware_errors(bus, report)
    rebooted: list[int] = []
    if reboot and latched:
        for sid in latched:
            bus.reboot(sid)
            rebooted.append(sid)
        latched = _hardware_errors(bus, report)
    diffs = _eeprom_differences(bus, report)
    expired = _expired_watchdogs(bus, report)
    gains = _gain_differences(bus, report)
    applied = False
    if apply and (diffs or expired or gains) and report.ok:
        # the EEPROM settings, and the RAM ones (Bus Watchdog 0 first); a chain that holds a
        # pose is refused unless --release-torque says the trunk is supported
        bus.configure(release_torque=release_torque)
        applied = True
        diffs = _eeprom_differences(bus, report)
        expired = _expired_watchdogs(bus, report)
        gains = _gain_differences(bus, report)
    problems = list(report.problems)
    if not report.found:
        problems = [f"no servo answered at {bus.baud} baud: find them with 'trunkbot scan "
                    f"--port {bus.port_name} --all-bauds'"]
    for sid, bits in latched.items():
        again = "; it came back after a reboot: remove the cause, then power-cycle it" if \
            sid in rebooted else (f"; then power-cycle it, or clear it with 'trunkbot check "
                                  f"--port {bus.port_name} --reboot'")
        problems.append(f"{bus.label(sid)}: {', '.join(decode_hardware_error(bits))} latched "
                        f"(Hardware Error Status {bits}); {hardware_error_advice(bits)}{again}")
    for sid, name, have, want in diffs:
        problems.append(f"{bus.label(sid)}: {name} is {have}, the config says {want}")
    if apply and diffs and not report.ok:
        problems.append("settings not written: --apply writes only to a chain that matches "
                        "the config; fix the servos listed above first")
    problems += _outside_limits(bus, report)
    problems += expired
    warnings: list[str] = _gain_warnings(gains)
    if report.found and not report.fast_sync_read:
        warnings.append("firmware without Fast Sync Read: the loop uses Sync Read (slower)")
    if bus.latency_ms is not None and bus.latency_ms > RECOMMENDED_MS:
        problems.append(f"USB latency timer is {bus.latency_ms} ms; set it to 1 ms: "
                        f"{latency_fix(bus.port_name)}")
    budget = bus.budget()
    over = budget.warning(rate_hz)
    if over:
        problems.append(over)
    servos = []
    spec_of = {spec.id: spec for spec in bus.servos}
    for spec in bus.servos:
        info = report.found.get(spec.id)
        status = "missing" if info is None else (
            "wrong_model" if any(sid == spec.id for sid, _, _ in report.wrong_model) else
            "hardware_error" if spec.id in latched else "ok")
        bits = latched.get(spec.id, 0)
        servos.append({
            "id": spec.id, "joint": spec.joint, "role": spec.role, "model": spec.model,
            "found_model": info.model_name if info else None,
            "model_number": info.model_number if info else None,
            "firmware": info.firmware if info else None, "status": status,
            "settings_differ": {name: {"servo": have, "config": want}
                                for sid, name, have, want in diffs if sid == spec.id},
            "hardware_error": bits, "hardware_errors": decode_hardware_error(bits),
            "rebooted": spec.id in rebooted,
        })
    return {
        "ready": not problems, "port": bus.port_name, "baud": bus.baud, "servos": servos,
        "problems": problems, "warnings": warnings + bus.warnings,
        "settings_differences": [{"id": sid, "register": name, "servo": have, "config": want}
                                 for sid, name, have, want in diffs],
        "gains_differ": [{"id": sid, "register": name, "servo": have, "config": want}
                         for sid, name, have, want in gains],
        "hardware_errors": [
            {"id": sid, "joint": spec_of[sid].joint, "role": spec_of[sid].role, "bits": bits,
             "errors": decode_hardware_error(bits), "advice": hardware_error_advice(bits),
             "next": ("remove the cause, then power-cycle it" if sid in rebooted else
                      f"power-cycle it, or 'trunkbot check --port {bus.port_name} --reboot'")}
            for sid, bits in latched.items()],
        "rebooted": rebooted,
        "applied": applied, "chain_matches": report.ok, "fast_sync_read": report.fast_sync_read,
        "latency_timer_ms": bus.latency_ms, "rate_hz": rate_hz, "budget": budget.as_dict(),
    }


def _grouped_problems(result: dict[str, Any]) -> list[str]:
    """The problems for a person: one line per register that differs, not one per servo."""
    by_register: dict[str, list[dict[str, Any]]] = {}
    for d in result["settings_differences"]:
        by_register.setdefault(d["register"], []).append(d)
    out: list[str] = []
    shown: set[str] = set()
    for problem in result["problems"]:
        name = next((n for n in by_register if f": {n} is " in problem), None)
        if name is None:
            out.append(problem)
        elif name not in shown:
            shown.add(name)
            diffs = by_register[name]
            first = diffs[0]
            more = f" (and {len(diffs) - 1} more)" if len(diffs) > 1 else ""
            out.append(f"{name} differs on {len(diffs)} servo(s): id {first['id']} has "
                       f"{first['servo']}, the config says {first['config']}{more}")
    return out


def _print_text(result: dict[str, Any]) -> None:
    print(f"{'id':>3} {'joint':>5} {'role':<5} {'model':<11} {'firmware':>8}  status")
    for s in result["servos"]:
        found = s["found_model"] or ("-" if s["status"] == "missing" else "unknown")
        fw = "-" if s["firmware"] is None else str(s["firmware"])
        status = s["status"] + (" (settings differ)" if s["settings_differ"] else "")
        print(f"{s['id']:>3} {s['joint']:>5} {s['role']:<5} {found:<11} {fw:>8}  {status}")
    g = result.get("gripper")
    if g is not None:
        print(f"{g['id']:>3} {'tip':>5} {'grip':<5} {g['found_model'] or '-':<11} {'':>8}  "
              f"{g['status']}")
    b = result["budget"]
    latency = result["latency_timer_ms"]
    print(f"latency timer: {'unknown (not a USB serial adapter)' if latency is None else latency}"
          f"{'' if latency is None else ' ms'}")
    print(f"bus budget: {b['bytes_per_cycle']} bytes/cycle, {b['cycle_ms']:.2f} ms, max "
          f"{b['max_rate_hz']:.0f} Hz ({'Fast ' if b['fast_sync_read'] else ''}Sync Read); "
          f"configured {result['rate_hz']:g} Hz")
    if result["applied"]:
        print("settings written (torque is off)")
    for sid in result["rebooted"]:
        print(f"servo {sid} rebooted (torque is off)")
    problems = _grouped_problems(result)
    for p in problems:
        print(f"problem: {p}")
    for w in result["warnings"]:
        print(f"trunkbot check: warning: {w}", file=sys.stderr)
    print("ready" if result["ready"] else f"not ready: {_count(problems)}")


def _count(problems: list[str]) -> str:
    """"1 problem", "3 problems": as many as the lines listed (a register that differs on
    40 servos is one line, and one problem)."""
    return f"{len(problems)} problem{'' if len(problems) == 1 else 's'}"


def _check_gripper(bus: DynamixelBus, cfg: Any, args: argparse.Namespace,
                   result: dict[str, Any]) -> None:
    """The tip gripper (``cfg.gripper``): it answers with its model, has no hardware error
    latched (``--reboot`` clears one) and Drive Mode and Homing Offset 0 (its angles are the
    config's; ``--apply`` writes them with its torque off). ``result["gripper"]``, and a
    problem (not ready) for each thing that is wrong."""
    g = cfg.gripper
    if g is None:
        result["gripper"] = None
        return
    bus.add_servo(g.id, g.model, "the gripper")
    info = bus.ping(g.id)
    found = None if info is None else info.model_name
    status = "missing" if info is None else ("ok" if found == g.model else "wrong_model")
    row: dict[str, Any] = {"id": g.id, "model": g.model, "found_model": found,
                           "firmware": None, "status": status, "hardware_errors": [],
                           "settings_differ": {}, "rebooted": False}
    result["gripper"] = row
    problems = result["problems"]
    if status == "missing":
        problems.append(f"servo {g.id} (the gripper, {g.model}) does not answer: check its "
                        f"cable at the tip and its id")
    elif status == "wrong_model":
        problems.append(f"{bus.label(g.id)} is {found}, the config says {g.model}")
    if status != "ok":
        result["ready"] = not problems
        return
    row["firmware"] = bus.read_register(g.id, "Firmware Version")
    bits = bus.read_register(g.id, "Hardware Error Status")
    if bits and args.reboot:
        bus.reboot(g.id)
        row["rebooted"] = True
        result["rebooted"].append(g.id)
        bits = bus.read_register(g.id, "Hardware Error Status")
    if bits:
        row["status"] = "hardware_error"
        row["hardware_errors"] = decode_hardware_error(bits)
        problems.append(f"{bus.label(g.id)}: {', '.join(decode_hardware_error(bits))} latched "
                        f"(Hardware Error Status {bits}); {hardware_error_advice(bits)}; "
                        f"clear it with 'trunkbot check --port {bus.port_name} --reboot'")
    differ = {name: bus.read_register(g.id, name) for name in ("Drive Mode", "Homing Offset")}
    differ = {name: v for name, v in differ.items() if v != 0}
    if differ and args.apply:
        if bus.read_register(g.id, "Torque Enable") and not args.release_torque:
            problems.append(f"{bus.label(g.id)}: its torque is on (it may hold something): "
                            f"settings not written; add --release-torque to let it go")
        else:
            use_config_frame(bus, g)
            result["applied"] = True
            differ = {}
    row["settings_differ"] = {name: {"servo": v, "config": 0} for name, v in differ.items()}
    for name, v in differ.items():
        problems.append(f"{bus.label(g.id)}: {name} is {v}, trunkbot needs 0 (its angles are "
                        f"the config's); --apply writes it")
    result["ready"] = not problems


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    bus = DynamixelBus.from_config(cfg, port=args.port)
    bus.open()
    try:
        result = inspect(bus, cfg.bus.rate_hz, args.apply, args.reboot, args.release_torque)
        _check_gripper(bus, cfg, args, result)
    finally:
        bus.close(hold=True)
    result["problem_summary"] = _grouped_problems(result)  # the lines the text output lists
    if args.json:
        emit_json(result)
    else:
        _print_text(result)
    if result["ready"]:
        return 0
    again = f"trunkbot check --port {args.port}" + (f" --config {args.config}"
                                                     if args.config else "")
    hints = []
    if result["settings_differences"] and result["chain_matches"]:
        hints.append(f"'{again} --apply' to write the settings")
    if result["hardware_errors"] and not result["rebooted"]:
        hints.append(f"'{again} --reboot' to clear the latched hardware errors")
    hint = f", or {' and '.join(hints)}" if hints else ""
    print(f"trunkbot check: {args.port}: not ready ({_count(_grouped_problems(result))}); fix "
          f"what is listed{hint}", file=sys.stderr)
    return ExitCode.NOT_READY
