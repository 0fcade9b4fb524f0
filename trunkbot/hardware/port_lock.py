"""One process owns a serial port: a lock file with the holder's PID, and TIOCEXCL.

Two programs on one adapter corrupt each other's packets: the first one's motion fails
mid-way (it cannot hold), and the second one's bring-up would take over a trunk that is
moving. So before trunkbot opens a port it takes the port's lock:

- a lock file ``trunkbot-<port>.lock`` in ``/run/lock`` (or the temp directory), locked with
  ``flock`` (the kernel drops it when the process dies, so a crash leaves no stale lock) and
  holding the holder's PID; a second trunkbot is refused at once (`PortBusy`, exit code 4),
  naming that PID, before it sends a byte;
- once the port is open, ``TIOCEXCL``: the kernel refuses any further open of the device by
  another program (Dynamixel Wizard, a terminal) with EBUSY. (Root is exempt from TIOCEXCL;
  the lock file still stops a second trunkbot run as root.)

The port is named by its real path, so ``/dev/serial/by-id/...`` and the ``/dev/ttyUSB0`` it
points to share one lock.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from pathlib import Path

from trunkbot.errors import BusError

try:
    import fcntl
    import termios
except ImportError:  # Windows: the OS opens a COM port exclusively by itself
    fcntl = None  # type: ignore[assignment]
    termios = None  # type: ignore[assignment]

LOCK_DIR_ENV = "TRUNKBOT_LOCK_DIR"  # where the lock files go (tests, unusual systems)


class PortBusy(BusError):
    """Another process holds the port; ``holder_pid`` is its PID when known."""

    def __init__(self, message: str, holder_pid: int | None) -> None:
        super().__init__(message)
        self.holder_pid = holder_pid


def lock_dir() -> Path:
    chosen = os.environ.get(LOCK_DIR_ENV)
    if chosen:
        return Path(chosen)
    run_lock = Path("/run/lock")
    if run_lock.is_dir() and os.access(run_lock, os.W_OK):
        return run_lock
    return Path(tempfile.gettempdir())


def lock_path(port_name: str) -> Path:
    real = os.path.realpath(port_name)
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", real.strip("/")) or "port"
    return lock_dir() / f"trunkbot-{name}.lock"


class PortLock:
    """The lock of one port: `acquire` before opening it, `release` after closing it."""

    def __init__(self, port_name: str) -> None:
        self.port_name = port_name
        self.path = lock_path(port_name)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> None:
        """Take the lock, or raise `PortBusy` naming the holder's PID (at once, no wait)."""
        if fcntl is None or self._fd is not None:
            return
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise BusError(f"{self.port_name}: cannot create its lock file {self.path} "
                           f"({exc.strerror}); set {LOCK_DIR_ENV} to a writable directory"
                           ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _read_pid(fd)
            os.close(fd)
            who = f"trunkbot (PID {holder})" if holder else "another trunkbot"
            raise PortBusy(f"{self.port_name}: the port is in use by {who}; stop that one "
                           f"first (Ctrl-C: it brakes and holds), then run again", holder
                           ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        with contextlib.suppress(OSError):
            os.chmod(self.path, 0o666)  # whoever runs next must be able to lock it too
        self._fd = fd

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # closing drops the flock


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def make_exclusive(port: object) -> None:
    """TIOCEXCL on an open SDK port: no other open of the device succeeds (except root's)."""
    if termios is None:
        return
    fd = getattr(getattr(port, "ser", None), "fd", None)
    if fd is None:
        return
    with contextlib.suppress(OSError):
        fcntl.ioctl(fd, termios.TIOCEXCL)
