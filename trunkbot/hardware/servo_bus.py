"""The servos on one bus by name: single registers, pings and the control cycle's group I/O.

``ServoBus`` is the ground floor of ``DynamixelBus`` (``trunkbot.hardware.bus``): it speaks in
servos, e-manual register names, ticks and SI units, and sends every packet through its
``Transport`` (``self.link``). The layers above it add the chain survey and commissioning
(``commissioning``), configuration and safe torque-on (``setup``) and the hardware-error
policy (``health``). Register addresses come from ``trunkbot.hardware.control_table``, never
from literals here.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

import numpy as np
from dynamixel_sdk import COMM_RX_TIMEOUT

from trunkbot.config import ServoSpec
from trunkbot.errors import BusError, NextCommand
from trunkbot.hardware import control_table as ct
from trunkbot.hardware.budget import BusBudget, cycle_budget
from trunkbot.hardware.faults import ALERT_BIT, ServoFault, status_error
from trunkbot.hardware.latency import latency_warning
from trunkbot.hardware.readings import BusStats, ServoInfo
from trunkbot.hardware.sdk_types import SdkPort
from trunkbot.hardware.transport import STALE_REPLY, Group, NoReply, Transport, check_unstuffed


class ServoBus:
    """One serial bus carrying the trunk's servos.

    ``port`` is a device path (``/dev/ttyUSB0``, ``COM3``, a pseudo-terminal) or an SDK
    ``PortHandler`` instance (e.g. the emulator's in-process port). ``servos`` are in
    ``TrunkConfig.servos`` order; every tick array this class takes or returns is ``(2N,)`` in
    that order. ``limits_ticks`` ``(2N, 2)`` are written into Min/Max Position Limit; by
    default each servo's ``min_ticks``/``max_ticks``.
    """

    def __init__(self, port: str | SdkPort, baud: int, servos: Sequence[ServoSpec], *,
                 return_delay_us: int = 0, watchdog_ms: int = 0, profile_velocity: int = 0,
                 profile_acceleration: int = 0, limits_ticks: np.ndarray | None = None,
                 retries: int = 2, on_hardware_error: str = "stop", on_close: str = "hold",
                 fast_sync_read: bool | None = None, max_reboots: int = 3,
                 rate_hz: float | None = None) -> None:
        if on_hardware_error not in ("stop", "reboot"):
            raise ValueError(f"on_hardware_error must be stop or reboot, not {on_hardware_error}")
        if on_close not in ("hold", "torque_off"):
            raise ValueError(f"on_close must be hold or torque_off, not {on_close}")
        self.servos = tuple(servos)
        self.ids = np.array([s.id for s in self.servos], dtype=np.int64)
        self._id_list = [int(i) for i in self.ids]
        self._blank = dict.fromkeys(self._id_list, b"")
        self.baud = int(baud)
        self.return_delay_us = int(return_delay_us)
        self.watchdog_ms = int(watchdog_ms)
        self.profile_velocity = int(profile_velocity)
        self.profile_acceleration = int(profile_acceleration)
        self.on_hardware_error = on_hardware_error
        self.on_close = on_close
        self.max_reboots = max_reboots
        self.rate_hz = rate_hz  # the control rate, to warn when the bus cannot carry it
        if limits_ticks is None:
            limits_ticks = np.array([[s.min_ticks, s.max_ticks] for s in self.servos])
        self.limits_ticks = np.asarray(limits_ticks, dtype=np.int64).reshape(-1, 2)
        if self.limits_ticks.shape[0] != len(self.servos):
            raise ValueError("limits_ticks must have one row per servo")

        self.stats = BusStats()
        self.link = Transport(port, self.stats, retries)
        self.port_name = self.link.port_name
        self._torque_enabled = False
        self._forced_fast = fast_sync_read
        self.fast_sync_read = bool(fast_sync_read)  # until verify_chain() has looked
        self.warnings: list[str] = []
        self.alerts: set[int] = set()  # ids whose status packets carried the alert bit
        self._reboot_count: dict[int, int] = {}  # health: reboots per id since open
        self._health_step = 0  # health: which register group read_health_step reads next
        self._health_cache: dict[str, np.ndarray] | None = None

        try:
            self._specs = {s.id: ct.model(s.model) for s in self.servos}
        except KeyError as exc:
            raise BusError(f"{exc.args[0]}: fix the servo's model in the config") from None
        self._labels = {s.id: f"servo {s.id} (joint {s.joint} {s.role})" for s in self.servos}
        # An empty servo list is a commissioning bus (scan, assign-id): single-servo access
        # by id only, no group reads.
        self._goal = self._common_register("Goal Position")
        self._present = self._common_register("Present Position")

    # ------------------------------------------------------------------ the link's state

    @property
    def retries(self) -> int:
        """Repeats of a transaction after a lost or corrupt reply."""
        return self.link.retries

    @property
    def latency_ms(self) -> int | None:
        """The adapter's USB latency timer (ms), read at open(); None where unreadable."""
        return self.link.latency_ms

    @property
    def late_reply_ms(self) -> float:
        """The latest a late reply has been seen to come after its request (ms)."""
        return self.link.late_reply_ms

    @late_reply_ms.setter
    def late_reply_ms(self, value: float) -> None:
        self.link.late_reply_ms = float(value)

    # ------------------------------------------------------------------ naming

    def label(self, servo_id: int) -> str:
        """"servo 7 (joint 3 head)" for configured ids, "servo 7" otherwise."""
        return self._labels.get(servo_id, f"servo {servo_id}")

    def _spec_of(self, sid: int) -> ct.ModelSpec:
        """The servo's model, or the XL430-W250 table for an id outside the config (the
        registers commissioning uses sit at the same address on every X-series model)."""
        return self._specs.get(sid) or ct.model("XL430-W250")

    def _common_register(self, name: str) -> ct.Register:
        """A register every model of the chain has at the same address (for group access)."""
        if not self._specs:
            return ct.register("XL430-W250", name)
        regs = {(r.address, r.size) for r in (spec.register(name) for spec in
                                              self._specs.values())}
        if len(regs) != 1:
            raise BusError(f"'{name}' sits at different addresses in this chain's models: "
                           f"group reads need one address; use one model family")
        return next(iter(self._specs.values())).register(name)

    def _load_register(self, spec: ct.ModelSpec) -> ct.Register:
        return spec.register("Present Current" if spec.has_current_sensor else "Present Load")

    # ------------------------------------------------------------------ open / close

    def open(self) -> None:
        """Open the port at the configured baud; read the USB latency timer (Linux)."""
        if self.link.is_open:
            return
        self.link.open(self.baud)
        self._make_groups()
        warning = latency_warning(self.port_name)
        if warning:
            self.warnings.append(warning)
        if self._id_list:
            self.stats.bytes_per_cycle = self.budget().bytes_per_cycle

    def close(self, hold: bool | None = None) -> None:
        """Leave the servos holding (``hold=True``) or limp, then close the port.

        ``hold=None`` follows ``on_close``. Best effort: close() never raises for a servo that
        does not answer any more.
        """
        if not self.link.is_open:
            return
        if hold is None:
            hold = self.on_close == "hold"
        if not hold:
            for sid in self._id_list:
                with contextlib.suppress(BusError):
                    self.write_register(sid, "Torque Enable", 0, tries=1)
            self._torque_enabled = False
        self.link.close()

    def __enter__(self) -> ServoBus:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self.link.is_open

    @property
    def torque_enabled(self) -> bool:
        return self._torque_enabled

    def budget(self, fast_sync_read: bool | None = None) -> BusBudget:
        """The bus budget for this chain, baud, return delay and the measured latency timer."""
        fast = self.fast_sync_read if fast_sync_read is None else fast_sync_read
        return cycle_budget(len(self.servos), self.baud, self.return_delay_us,
                            float(self.latency_ms or 0), fast)

    def _make_groups(self) -> None:
        if not self._id_list:
            return
        # The Sync Write's parameters, one row per servo: its id, then its Goal Position
        # little-endian. write_goals fills the goal bytes in place: one numpy copy a cycle
        # instead of the SDK GroupSyncWrite's dict of 40 entries and its rebuilt list.
        self._goal_params = np.zeros((len(self._id_list), 1 + self._goal.size), np.uint8)
        self._goal_params[:, 0] = self._id_list
        first = next(iter(self._specs.values()))
        err = first.register("Hardware Error Status")
        load = self._load_register(first)
        volt = first.register("Present Input Voltage")
        temp = first.register("Present Temperature")
        torque = first.register("Torque Enable")
        group = self.link.sync_read_group
        ids = self._id_list
        self._g_present = group(self._present.address, self._present.size, ids)
        self._g_goal = group(self._goal.address, self._goal.size, ids)
        self._g_error = group(err.address, err.size, ids)
        self._g_load = group(load.address, load.size, ids)
        self._g_volt_temp = group(volt.address, temp.end - volt.address, ids)
        self._g_torque = group(torque.address, torque.size, ids)

    # ------------------------------------------------------------------ single registers

    def next_command(self, command: str = "check", flags: str = "", lead: str = "then run"
                     ) -> NextCommand:
        """The command that looks into a problem on this port, for an error to carry."""
        return NextCommand(command, self.port_name, flags, lead)

    def _check_status(self, sid: int, error: int, what: str) -> None:
        if error & ALERT_BIT:
            self.alerts.add(sid)  # a hardware error is latched: read_health() says which
        problem = status_error(error)
        if problem is not None:
            name, advice = problem
            raise BusError(f"{self.label(sid)}: {what} was refused with {name}: {advice}")

    def _silent(self, sid: int, what: str, result: int) -> BusError:
        """``what`` names the instruction: "a read of Firmware Version", "REBOOT"."""
        kind = {COMM_RX_TIMEOUT: "no reply", STALE_REPLY: "only late replies"}.get(
            result, "only corrupt replies")
        return ServoFault(
            f"{self.label(sid)}: {kind} to {what} after {self.retries + 1} tries; check its "
            f"cable and power", sid, self.label(sid), next_command=self.next_command())

    def read_register(self, sid: int, name: str, tries: int | None = None) -> int:
        """One register of one servo by its e-manual name (e.g. "Firmware Version")."""
        reg = self._spec_of(sid).register(name)
        what = f"a read of {name}"
        try:
            data, error = self.link.transact(
                what, lambda: self.link.read(sid, reg.address, reg.size), tries)
        except NoReply as exc:
            raise self._silent(sid, what, exc.result) from None
        self._check_status(sid, error, what)
        return reg.decode(bytes(data))

    def write_register(self, sid: int, name: str, value: int, tries: int | None = None
                       ) -> None:
        """Write one register of one servo (acknowledged); the servo's refusal is a BusError
        naming the servo and the e-manual's error (Access Error for EEPROM with torque on)."""
        reg = self._spec_of(sid).register(name)
        data = reg.encode(int(value))
        check_unstuffed(reg.address, data)
        what = f"a write of {name} = {value}"
        try:
            _, error = self.link.transact(
                what, lambda: self.link.write(sid, reg.address, list(data)), tries)
        except NoReply as exc:
            raise self._silent(sid, what, exc.result) from None
        self._check_status(sid, error, what)

    def _ensure_register(self, sid: int, name: str, value: int) -> bool:
        """Write ``value`` only if it differs (EEPROM wears); True when it wrote."""
        if self.read_register(sid, name) == value:
            return False
        self.write_register(sid, name, value)
        return True

    def ping(self, sid: int, tries: int | None = None) -> ServoInfo | None:
        """The servo's model number (PING), or None when it does not answer."""
        try:
            number, error = self.link.transact(f"a ping of id {sid}",
                                               lambda: self.link.ping(sid), tries)
        except NoReply:
            return None
        if error & ALERT_BIT:
            self.alerts.add(sid)
        return ServoInfo(id=sid, model_number=number, model_name=ct.model_name(number))

    # ------------------------------------------------------------------ the control cycle

    def write_goals(self, ticks: np.ndarray) -> None:
        """One Sync Write of every Goal Position; ``ticks`` ``(2N,)`` int, servo order.

        Values outside the position limits are clipped (and counted in
        ``stats.clipped_goals``): the servo would otherwise drop the whole goal.
        """
        t = np.asarray(ticks)
        if t.shape != (len(self._id_list),):
            raise ValueError(f"expected {len(self._id_list)} goal ticks, got shape {t.shape}")
        lo, hi = self.limits_ticks[:, 0], self.limits_ticks[:, 1]
        clipped = np.clip(t, lo, hi).astype("<u4")
        self.stats.clipped_goals += int(np.count_nonzero(clipped != t))
        goal = self._goal
        self._goal_params[:, 1:] = clipped.view(np.uint8).reshape(-1, 4)[:, :goal.size]
        try:
            self.link.transact("a Sync Write of Goal Position", lambda: self.link.sync_write(
                goal.address, goal.size, self._goal_params.ravel().tolist()),
                tries=1, patient=False)
        except NoReply:  # a Sync Write has no reply to lose: only a port failure gets here
            raise BusError(f"{self.port_name}: Sync Write of goals failed") from None
        self.stats.writes += 1

    def _sync_write_byte(self, name: str, value: int) -> None:
        """One Sync Write of a 1-byte register to every servo (no status packets)."""
        reg = self._common_register(name)
        params = [b for sid in self._id_list for b in (sid, int(value) & 0xFF)]
        try:
            self.link.transact(f"a Sync Write of {name} = {value}", lambda: self.link.sync_write(
                reg.address, reg.size, params), tries=1, patient=False)
        except NoReply:
            raise BusError(f"{self.port_name}: Sync Write of {name} failed") from None

    def read_present(self, diagnose: bool = True) -> np.ndarray:
        """Present Position of every servo, ``(2N,)`` int64 ticks in servo order.

        ``diagnose=False`` (the control loop): a read that fails every try raises a plain
        BusError at once, without pinging every servo to find the silent one (which costs
        a reply timeout per silent servo while no goal goes out); the loop rides out a short
        loss and calls `diagnose_silence` only when it gives up.
        """
        ticks = self._read_group(self._g_present, "Present Position", diagnose)
        self.stats.cycles += 1
        return ticks

    def _read_group(self, group: Group, what: str, diagnose: bool = True) -> np.ndarray:
        """One (Fast) Sync Read of ``group``; values as signed little-endian integers."""
        fast = self.fast_sync_read
        kind = "Fast Sync Read" if fast else "Sync Read"
        try:
            self.link.transact(f"{kind} of {what}",
                               lambda: self.link.group_read(group, fast, self._blank),
                               patient=False)
        except NoReply:
            if not diagnose:
                raise BusError(f"{self.port_name}: no complete reply to the {kind} of {what} "
                               f"({self.retries + 1} tries)") from None
            self._diagnose_group_failure(f"{kind} of {what}")
            if not fast:
                raise BusError(f"{self.port_name}: {kind} of {what} keeps failing although "
                               f"every servo answers a ping; check for a noisy bus or lower "
                               f"bus.baud") from None
            # Every servo answers, but the Fast Sync Read does not: do not assume, fall back.
            self.fast_sync_read = False
            self.stats.fast_read_fallbacks += 1
            self.stats.bytes_per_cycle = self.budget().bytes_per_cycle
            self.warnings.append(f"{self.port_name}: Fast Sync Read failed although every "
                                 f"servo answers; using Sync Read from now on")
            return self._read_group(group, what)
        data = group.sdk.data_dict
        # Fast Sync Read leaves bytearrays, Sync Read lists of ints
        raw = b"".join([data[sid] for sid in self._id_list] if fast else
                       [bytes(data[sid]) for sid in self._id_list])
        size = group.size
        if len(raw) != size * len(self._id_list):
            # The SDK accepted a reply that left servos out (it checks membership only).
            k = next(k for k, sid in enumerate(self._id_list) if len(data[sid]) != size)
            raise BusError(f"{self.label(self._id_list[k])}: missing from the {kind} reply "
                           f"of {what}; check its firmware and wiring")
        dtype = {1: "i1", 2: "<i2", 4: "<i4"}.get(size)
        if dtype is not None:
            return np.frombuffer(raw, dtype=dtype).astype(np.int64)
        return np.frombuffer(raw, dtype=np.uint8).reshape(len(self._id_list), size)

    def diagnose_silence(self) -> BusError:
        """Why the servos stopped answering, after the control loop gave up on them.

        Every servo is pinged (every try), and the silent ones once more: the same servos
        silent twice -> ServoFault naming them (a cable, a servo); servos that miss a ping
        and then answer, or every servo answering late, -> the line is failing, not a
        servo; every servo silent -> the power or the adapter's cable.
        """
        stale = self.stats.stale_replies
        first = [sid for sid in self._id_list if self.ping(sid) is None]
        again = [sid for sid in first if self.ping(sid) is None]
        late = self.stats.stale_replies > stale
        if first and len(again) == len(self._id_list):
            return BusError(f"{self.port_name}: no servo answers any more; check the power "
                            f"supply and the cable from the adapter to the first servo",
                            next_command=self.next_command())
        if again and again == first and not late:
            more = ""
            if len(again) > 1:
                more = f" (also silent: {', '.join(self.label(i) for i in again[1:5])})"
            sid = again[0]
            return ServoFault(f"{self.label(sid)}: does not answer{more}; check its cable and "
                              f"power", sid, self.label(sid), next_command=self.next_command())
        if late:
            return BusError(f"{self.port_name}: the servos answer, but too late (replies "
                            f"arrive after the packet timeout): check the USB latency timer "
                            f"and bus.return_delay_us", next_command=self.next_command())
        where = (f" ({', '.join(self.label(i) for i in first[:4])} missed a ping, then "
                 f"answered)" if first else "")
        return BusError(f"{self.port_name}: replies are lost all along the line{where}: the "
                        f"line is failing, not one servo; check the cable, its connectors and "
                        f"the termination, or lower bus.baud", next_command=self.next_command())

    def _diagnose_group_failure(self, what: str) -> None:
        """After a group read failed every try: name the servos that do not answer a ping."""
        # every try of a ping: one lost reply on a noisy line must not single out a servo
        silent = [sid for sid in self._id_list if self.ping(sid) is None]
        if silent:
            more = ""
            if len(silent) > 1:
                more = f" (also silent: {', '.join(self.label(i) for i in silent[1:5])})"
            sid = silent[0]
            raise ServoFault(
                f"{self.label(sid)}: does not answer ({what} failed {self.retries + 1} times)"
                f"{more}; check its cable and power", sid, self.label(sid),
                next_command=self.next_command())
