"""The `trunkbot` command line: shared flags, error handling and the table of subcommands.

Each subcommand lives in ``trunkbot/commands/<name>.py`` and exposes
``add_arguments(parser)`` and ``run(args) -> int``. This module only dispatches and turns
``TrunkbotError`` into one line on stderr and an exit code (a traceback only with ``--debug``).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from trunkbot import __version__
from trunkbot.commands import _output
from trunkbot.errors import ExitCode, TrunkbotError

DESCRIPTION = ("Control a robotic elephant trunk built from Dynamixel servos: plan a feed, "
               "dry-run it on an emulated servo chain, run it on the real trunk, record and "
               "replay motions.")

# name -> (module, one-line help). Add a subcommand by adding a row and a module.
COMMANDS: dict[str, tuple[str, str]] = {
    "reach": ("trunkbot.commands.reach", "solve IK for a tip position and print the angles"),
    "plan": ("trunkbot.commands.plan", "plan a whole feed: rest, food, mouth, rest (no motion)"),
    "virtual-bus": ("trunkbot.commands.virtual_bus", "serve an emulated servo chain on a pty"),
    "feed": ("trunkbot.commands.feed", "plan a feed and run it on the servos or a dry run"),
    "replay": ("trunkbot.commands.replay", "play a motion file on the servos or a dry run"),
    "record": ("trunkbot.commands.record", "teach by hand: record present positions to a file"),
    "scan": ("trunkbot.commands.scan", "list Dynamixel adapters, or every servo on a port"),
    "assign-id": ("trunkbot.commands.assign_id", "give the one connected servo its id and baud"),
    "calibrate": ("trunkbot.commands.calibrate", "record servo offsets with the trunk straight"),
    "export": ("trunkbot.commands.export", "write the trunk (and a scene) as MJCF or URDF"),
    "check": ("trunkbot.commands.check", "the configured chain against what answers on a port"),
    "size": ("trunkbot.commands.size", "the lightest servos that hold the feeding workspace"),
}


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with a one-line message naming the next step."""

    def error(self, message: str) -> None:  # type: ignore[override]
        text = f"{message} (see '{self.prog} --help')"
        if _output.json_requested():
            _output.failure_json(text, ExitCode.BAD_INPUT)
        self.exit(ExitCode.BAD_INPUT, f"{self.prog}: error: {text}\n")


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", metavar="PATH|NAME", default=None,
        help="trunk configuration: a YAML file, or a built-in one by name (trunk, prototype8; "
             "default: trunk, the thesis trunk)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="trunkbot", description=DESCRIPTION,
                     epilog="'trunkbot COMMAND --help' describes each command. Exit codes: 0 "
                            "done, 1 something to fix (check, scan, calibrate), 2 bad input, "
                            "3 cannot be planned, 4 bus error, 5 stopped by a fault (holding), "
                            "6 fed nothing, 130 interrupted (holding).")
    parser.add_argument("--version", action="version", version=f"trunkbot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        _common(p)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    raw = sys.argv[1:] if argv is None else argv
    _output.start("--json" in raw)
    parser = build_parser()
    args = parser.parse_args(argv)
    with _output.library_logging(args.debug):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    try:
        return int(args._module.run(args))
    except TrunkbotError as exc:
        if args.debug:
            raise
        message = _output.describe(exc, dry_run=bool(getattr(args, "dry_run", False)))
        if args.json:
            _output.failure_json(message, exc.exit_code, exc)
        print(f"trunkbot {args.command}: error: {message}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:
        # stdout went away (`trunkbot reach … | head`): not an error worth a traceback.
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - keeps interpreter exit quiet
        return ExitCode.BROKEN_PIPE
    except KeyboardInterrupt:
        if args.debug:
            raise
        if args.json:
            _output.failure_json("interrupted", ExitCode.INTERRUPTED)
        print(f"trunkbot {args.command}: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
