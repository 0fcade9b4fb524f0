"""The errors trunkbot raises for things a user can fix.

Every message is one line that names the file/key/servo/port at fault and says what to try next.
The command line prints it on stderr without a traceback (unless --debug) and exits with
``exit_code``.
"""

from __future__ import annotations


class TrunkbotError(Exception):
    """Base class: a problem the user can act on. ``exit_code`` is what the CLI returns."""

    exit_code: int = 2


class ConfigError(TrunkbotError):
    """A configuration, scene, keyframe or motion file is unreadable or invalid."""

    exit_code = 2


class UsageError(TrunkbotError):
    """Bad command-line input (a NaN, a missing number, contradictory flags)."""

    exit_code = 2


class PlanError(TrunkbotError):
    """A motion cannot be planned (food out of reach, IK failed, a limit would be crossed).

    ``reason`` is a machine-readable word for it (out_of_reach, no_path, unsafe_load, ...) or
    None; a refusal's JSON carries it as ``"reason"``.
    """

    exit_code = 3

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason


class BusError(TrunkbotError):
    """The serial port or a servo on it misbehaves (missing port, no answer, hardware error)."""

    exit_code = 4


class PortFailure(BusError):
    """The serial port itself failed (adapter unplugged, cable cut): nothing more can be sent."""


class MotionStopped(TrunkbotError):
    """A running motion was stopped for safety; the message says which servo and why."""

    exit_code = 5
