"""The errors trunkbot raises for things a user can fix, and the exit codes they map to.

Every message is one line that names the file/key/servo/port at fault and says what to try next.
The command line prints it on stderr without a traceback (unless --debug) and exits with
``exit_code``. When a ``trunkbot`` command would help (``check`` on the port, ``scan``), the
error names it in ``next_command`` and the command line spells it out: the library does not
know how the user runs it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class ExitCode(enum.IntEnum):
    """Every exit status of the ``trunkbot`` command (README: "Exit codes")."""

    OK = 0
    NOT_READY = 1  # check/scan/calibrate: it ran, and found something to fix
    BAD_INPUT = 2  # a config, scene, motion file or flag is wrong
    CANNOT_PLAN = 3  # no motion within the limits (out of reach, IK failed, no path)
    BUS = 4  # the port or a servo misbehaves
    STOPPED = 5  # a fault stopped a running motion (holding)
    NOT_EATEN = 6  # feed: the motion ran, but the food was not grasped or not eaten
    INTERRUPTED = 130  # Ctrl-C / SIGTERM: decelerated, holding
    BROKEN_PIPE = 141  # stdout went away (``trunkbot reach ... | head``)


@dataclass(frozen=True)
class NextCommand:
    """A ``trunkbot`` command that looks into a bus problem: ``check`` (``flags`` e.g.
    ``--reboot``) or ``scan``, on ``port``. ``lead`` joins it to the message ("then run")."""

    command: str
    port: str
    flags: str = ""
    lead: str = "then run"


class TrunkbotError(Exception):
    """Base class: a problem the user can act on. ``exit_code`` is what the CLI returns."""

    exit_code: int = ExitCode.BAD_INPUT


class ConfigError(TrunkbotError):
    """A configuration, scene, keyframe or motion file is unreadable or invalid."""

    exit_code = ExitCode.BAD_INPUT


class UsageError(TrunkbotError):
    """Bad command-line input (a NaN, a missing number, contradictory flags)."""

    exit_code = ExitCode.BAD_INPUT


class PlanError(TrunkbotError):
    """A motion cannot be planned (food out of reach, IK failed, a limit would be crossed).

    ``reason`` is machine-readable (docs/planning.md): out_of_reach, no_path, rest_blocked,
    unsafe_load, mouth_unreachable, no_hold, limits; None where none applies. ``tried`` says
    what the planner tried before it refused (for the JSON report).
    """

    exit_code = ExitCode.CANNOT_PLAN

    def __init__(self, message: str, reason: str | None = None,
                 tried: list[str] | None = None) -> None:
        super().__init__(message)
        self.reason = reason
        self.tried = list(tried or [])


class BusError(TrunkbotError):
    """The serial port or a servo on it misbehaves (missing port, no answer, hardware error).

    ``next_command``: the command that looks into it, for the command line to name."""

    exit_code = ExitCode.BUS

    def __init__(self, message: str, *, next_command: NextCommand | None = None) -> None:
        super().__init__(message)
        self.next_command = next_command


class PortFailure(BusError):
    """The serial port itself failed (adapter unplugged, cable cut): nothing more can be sent."""
