"""What the commands put on stdout and stderr: the one JSON object, and errors in words.

The library raises errors and reports results; this module is where they become text for a
person (or JSON for a program). ``cli.main`` starts a session per command run.
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from trunkbot.errors import NextCommand


@dataclass
class _Session:
    emitted: bool = False  # has this command printed its one JSON object yet?
    json: bool = False  # was --json given?


_session = _Session()


def start(json_mode: bool) -> None:
    """A new command run: nothing printed yet."""
    _session.emitted, _session.json = False, json_mode


def json_requested() -> bool:
    """Whether this run's arguments asked for --json (even if they do not parse)."""
    return _session.json


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout (the only thing on stdout with --json)."""
    _session.emitted = True
    json.dump(obj, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    sys.stdout.flush()


def failure_json(message: str, exit_code: int, exc: BaseException | None = None) -> None:
    """With --json, a failure is still one JSON object on stdout (unless one was printed);
    a planning refusal adds its machine-readable ``reason`` and what was ``tried``."""
    if not _session.emitted:
        out: dict[str, Any] = {"ok": False, "error": message, "exit_code": exit_code}
        if exc is not None and hasattr(exc, "reason"):
            out["reason"] = getattr(exc, "reason", None)
            out["tried"] = list(getattr(exc, "tried", []))
        emit_json(out)


def next_step(command: NextCommand | None, dry_run: bool = False) -> str:
    """", then run 'trunkbot check --port /dev/ttyUSB0'": the command an error points to, as
    the user types it. A dry run's pseudo-terminal is gone once the run ends, so there it
    names the command to run on the real trunk."""
    if command is None:
        return ""
    flags = f" {command.flags}" if command.flags else ""
    if dry_run:
        typed = (f"'trunkbot {command.command} --port DEV{flags}' on the real trunk (this dry "
                 f"run's servos are emulated)")
    else:
        typed = f"'trunkbot {command.command} --port {command.port}{flags}'"
    return f", {command.lead} {typed}"


def describe(exc: BaseException, dry_run: bool = False) -> str:
    """An error as the one line the user reads (a line break or another control character from
    a file name or a key in a file is shown escaped, so it stays one line)."""
    text = str(exc) + next_step(getattr(exc, "next_command", None), dry_run)
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class _StderrHandler(logging.Handler):
    """Library warnings as ``trunkbot: warning: ...`` on the current stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        level = record.levelname.lower()
        print(f"trunkbot: {level}: {record.getMessage()}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def library_logging(debug: bool) -> Iterator[None]:
    """While a command runs, the library's log records (``trunkbot.*``) go to stderr as
    ``trunkbot: warning: ...`` (with --debug: everything); afterwards as before."""
    handler = _StderrHandler(logging.DEBUG if debug else logging.WARNING)
    log = logging.getLogger("trunkbot")
    before = (log.level, log.propagate)
    log.addHandler(handler)
    log.setLevel(logging.DEBUG if debug else logging.INFO)
    log.propagate = False
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(before[0])
        log.propagate = before[1]
