"""Two ways to reach an emulated :class:`~trunkbot.sim.chain.Chain`.

1. :func:`open_virtual_bus` - a pseudo-terminal. Its slave path (``/dev/pts/N``) is a serial
   port to any Dynamixel program: ``dynamixel_sdk.PortHandler(path)``, pyserial, the ROBOTIS
   examples. Both ends are raw (no byte is translated). The baud rate the client set is read
   back from the pty's termios (``TCGETS2`` on the master reports the slave's settings); servos
   at another baud stay silent, as they would on a real bus where the bytes are garbage.
   With ``wire_timing`` the server waits bytes x 10 / baud plus the Return Delay Time before
   each reply, so loop rates measured through it are those of a real bus; injected latency is
   always waited for in real time (the SDK's own timeouts run on ``time.time()``).
   ``pumped``: no thread; the client's port calls :meth:`VirtualBus.pump` after each write,
   which answers the packet in the client's thread before the write returns (a dry run in
   virtual time: no thread switch, no GIL handover per packet). A reply cannot then be held
   back while the client's timeout runs, so injected latency needs the thread.

2. :class:`InProcessPort` - a ``dynamixel_sdk.PortHandler`` whose bytes go straight to the
   chain, with no thread and no pty: the fastest tests. Its idea of time is the chain's clock,
   so with a :class:`~trunkbot.sim.clock.VirtualClock` the SDK's packet timeouts run in
   virtual time too: a dropped reply costs the SDK ~34 virtual ms and no wall time.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import select
import signal
import struct
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Iterator

from dynamixel_sdk import PortHandler

from trunkbot.sim.chain import Chain, Transmission, wire_time

_TCGETS2 = 0x802C542A  # _IOR('T', 0x2A, struct termios2), Linux
_TERMIOS2_SIZE = 44  # 4 flags x 4 + c_line + 19 c_cc + c_ispeed + c_ospeed
_VIRTUAL_POLL_STEP_S = 0.001  # virtual time an empty read of the in-process port lets pass
PUMP_WAIT_S = 1.0  # pumped: how long the client's bytes may take to cross the pty

_B_CONSTANTS = {
    getattr(termios, f"B{rate}"): rate
    for rate in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
    if hasattr(termios, f"B{rate}")
}


def pty_baud(fd: int) -> int | None:
    """The baud rate set on the pty ``fd`` belongs to (master or slave), or None."""
    buf = bytearray(_TERMIOS2_SIZE)
    try:
        fcntl.ioctl(fd, _TCGETS2, buf)
        ospeed = struct.unpack_from("I", buf, 40)[0]
        if ospeed:
            return int(ospeed)
    except OSError:
        pass
    try:
        return _B_CONSTANTS.get(termios.tcgetattr(fd)[5])
    except termios.error:
        return None


class VirtualBus:
    """A pty serving ``chain`` from a background thread; use :func:`open_virtual_bus`."""

    def __init__(self, chain: Chain, *, wire_timing: bool = False,
                 idle_reset_s: float = 0.05, pumped: bool = False) -> None:
        self.chain = chain
        self.pumped = pumped
        self._unsent = bytearray()  # pumped: reply bytes the pty had no room for yet
        self.wire_timing = wire_timing
        self.idle_reset_s = idle_reset_s
        self._master, self._slave = os.openpty()
        # raw on both ends: no CR/LF translation, no echo, no signals from 0x03 and friends
        tty.setraw(self._master)
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port: str = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.bytes_in = 0
        self.bytes_out = 0
        self.error: BaseException | None = None
        self._unanswered_s = 0.0  # virtual time: bus time of packets not yet counted
        self._busy = threading.Event()  # reading or answering (not waiting out a latency)

    @property
    def client_baud(self) -> int | None:
        return pty_baud(self._master)

    def start(self) -> VirtualBus:
        if self.pumped:
            return self  # the client's port pumps it
        self._thread = threading.Thread(target=self._serve, name=f"virtual-bus {self.port}",
                                        daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> VirtualBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _serve(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # surfaced to tests and the CLI through .error
            self.error = exc
            raise

    def _loop(self) -> None:
        last_rx = time.monotonic()
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master, self._wake_r], [], [], 0.02)
            if self._wake_r in ready:
                return
            if self._master not in ready:
                if time.monotonic() - last_rx > self.idle_reset_s:
                    self.chain.discard_partial()  # the firmware drops a half packet on silence
                if not self.chain.clock.virtual:
                    # Scheduled faults, watchdog, motion under real time. In virtual time
                    # nothing happens between packets, and updating at wall-clock moments
                    # would split the motion model's steps differently from run to run.
                    self.chain.update()
                continue
            self._busy.set()
            try:
                try:
                    data = os.read(self._master, 65536)
                except OSError as exc:
                    if exc.errno in (errno.EAGAIN, errno.EIO):
                        time.sleep(0.001)
                        continue
                    raise
                last_rx = time.monotonic()
                self.bytes_in += len(data)
                self._answer(data)
            finally:
                self._busy.clear()

    def pump(self, n_bytes: int) -> None:
        """Pumped mode: read the ``n_bytes`` the client has just written and answer them, in
        the client's thread (the pty hands bytes over asynchronously: wait for them, at most
        ``PUMP_WAIT_S``; what never arrives is lost, as on a line)."""
        self.flush()
        data = bytearray()
        deadline = time.monotonic() + PUMP_WAIT_S
        while len(data) < n_bytes:
            ready, _, _ = select.select([self._master], [], [],
                                        max(deadline - time.monotonic(), 0.0))
            if not ready:
                break
            try:
                data += os.read(self._master, 65536)
            except BlockingIOError:
                continue
        if data:
            self.bytes_in += len(data)
            # a Ctrl-C waits until the servos have handled the packet, as with a thread (the
            # client's own code takes it): never half a Sync Write, never half a physics step
            with _sigint_after():
                try:
                    self._answer(bytes(data))
                except BaseException as exc:  # as from the thread: surfaced through .error
                    self.error = exc
                    raise

    def flush(self) -> None:
        """Pumped mode: write what the pty had no room for (the client is reading now)."""
        if self._unsent:
            data, self._unsent = bytes(self._unsent), bytearray()
            self._write(Transmission(data, 0.0, 0.0))

    def quiet(self) -> bool:
        """Everything the client wrote has been read and answered (or, under an injected
        latency, is on its way): a reply not in the client's buffer now will not come from
        work the emulator still has to do. Any thread may ask."""
        if self._busy.is_set():
            return False
        pending, _, _ = select.select([self._master], [], [], 0)
        return not pending and not self._busy.is_set()

    def _answer(self, data: bytes) -> None:
        baud = self.client_baud
        start = time.perf_counter()
        request_s = wire_time(len(data), baud) if baud else 0.0
        # The pty delivers the request at once; on a wire its last byte arrives request_s
        # later. The emulator computes its answer meanwhile (a servo's firmware keeps up with
        # the bytes), so its own Python time is not added to the bus timing.
        clock = self.chain.clock
        if clock.virtual:
            # Virtual time moves packet by packet, so that how the pty happened to split or
            # join the client's writes (a matter of thread scheduling) never changes when a
            # packet meets the servos — or two runs would differ. A packet nobody answers
            # (Sync Write, broadcast) is followed at once by the client's next one: its bus
            # time is counted with that one, after it, so the servos see both at one moment
            # (a goal and the read after it: present positions lag the goal by a cycle).
            def on_packet(raw: bytes, answers: list[Transmission]) -> None:
                self._unanswered_s += wire_time(len(raw), baud) if baud else 0.0
                if answers:
                    clock.on_wire(self._unanswered_s
                                  + sum(t.delay_s + t.wire_s for t in answers))
                    self._unanswered_s = 0.0

            replies = self.chain.receive(data, baud, after_each=on_packet)
        else:
            replies = self.chain.receive(data, baud)
        if self.wire_timing:
            sleep_until(start + request_s)
        deadline = time.perf_counter()
        for tx in replies:
            if tx.latency_s > 0:  # a slow line, not a busy emulator: the client may time out
                self._busy.clear()
            deadline += tx.latency_s
            if self.wire_timing:
                deadline += (tx.delay_s - tx.latency_s) + tx.wire_s
            sleep_until(deadline)
            self._write(tx)

    def _write(self, tx: Transmission) -> None:
        view = memoryview(tx.data)
        while view:
            try:
                n = os.write(self._master, view)
            except BlockingIOError:
                if self.pumped:  # the client reads once the write that asked returns
                    self._unsent += view
                return  # nobody reads the slave: the bytes are lost, as on an open line
            self.bytes_out += n
            view = view[n:]


@contextlib.contextmanager
def _sigint_after() -> Iterator[None]:
    """SIGINTs that arrive inside are handled (by the handler in place) once it is left.
    Python runs signal handlers in the main thread only: elsewhere nothing to defer."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is None):  # None: a handler not from Python
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        for signum in caught:
            signal.raise_signal(signum)


def sleep_until(deadline: float) -> None:
    """Sleep to a perf_counter deadline; the last 2 ms spin for sub-millisecond accuracy."""
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        if left > 0.002:
            time.sleep(left - 0.002)


@contextlib.contextmanager
def open_virtual_bus(chain: Chain, *, wire_timing: bool = False, pumped: bool = False
                     ) -> Iterator[VirtualBus]:
    """Serve ``chain`` on a new pseudo-terminal; ``bus.port`` is the path to open.

    >>> with open_virtual_bus(chain) as bus:          # doctest: +SKIP
    ...     port = PortHandler(bus.port); port.openPort(); port.setBaudRate(1_000_000)
    """
    bus = VirtualBus(chain, wire_timing=wire_timing, pumped=pumped).start()
    try:
        yield bus
    finally:
        bus.close()


class InProcessPort(PortHandler):
    """A ``dynamixel_sdk.PortHandler`` wired straight to ``chain`` (no pty, no thread).

    Replies become readable at the time they would arrive on the wire (latency, and with
    wire timing the return delay and the bytes' wire time). Time is the chain's clock; with a
    virtual clock every empty read lets 1 ms of virtual time pass, which is what lets the
    SDK's busy-waiting timeouts expire in virtual time. ``wire_timing`` defaults to the
    virtual clock's ``wire_time`` flag, or False under real time.
    """

    def __init__(self, chain: Chain, port_name: str = "emulated-chain",
                 wire_timing: bool | None = None) -> None:
        super().__init__(port_name)
        self.chain = chain
        self.clock = chain.clock
        if wire_timing is None:
            wire_timing = bool(getattr(self.clock, "wire_time", False)) and self.clock.virtual
        self.wire_timing = wire_timing
        self._arrived = bytearray()
        self._pending: deque[tuple[float, bytes]] = deque()

    # --- PortHandler overrides --------------------------------------------------------
    def setupPort(self, cflag_baud: int) -> bool:
        self.is_open = True
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        self._arrived.clear()
        return True

    def closePort(self) -> None:
        self.is_open = False

    def clearPort(self) -> None:
        self._collect()
        self._arrived.clear()  # like reset_input_buffer: what is on its way still comes

    def getBytesAvailable(self) -> int:
        self._collect()
        return len(self._arrived)

    def getCurrentTime(self) -> float:
        return self.clock.now() * 1000.0  # the SDK counts milliseconds

    def readPort(self, length: int) -> bytes:
        self._collect()
        if not self._arrived and self.clock.virtual:
            step = _VIRTUAL_POLL_STEP_S
            if self._pending:
                step = min(step, max(self._pending[0][0] - self.clock.now(), 0.0))
            self.clock.advance(step)  # type: ignore[attr-defined]
            self._collect()
        out = bytes(self._arrived[:length])
        del self._arrived[:length]
        return out

    def writePort(self, packet: list[int] | bytes) -> int:
        data = bytes(packet)
        if self.wire_timing and self.clock.virtual:
            self.clock.advance(wire_time(len(data), self.baudrate))  # type: ignore[attr-defined]
        replies = self.chain.receive(data, self.baudrate)
        t = self.clock.now()
        if self._pending:
            t = max(t, self._pending[-1][0])
        for tx in replies:
            t += tx.delay_s + tx.wire_s if self.wire_timing else tx.latency_s
            self._pending.append((t, tx.data))
        return len(data)

    def _collect(self) -> None:
        now = self.clock.now()
        while self._pending and self._pending[0][0] <= now:
            self._arrived += self._pending.popleft()[1]
