"""Finding and commissioning servos: the chain survey, broadcast ping, Status Return Level, baud.

``CommissioningBus`` adds to ``ServoBus`` what ``trunkbot check``, ``scan`` and ``assign-id``
need, and what ``SetupBus.verify_chain`` builds on: which configured servos answer, with which
model and firmware, and what answers at all on a port.
"""

from __future__ import annotations

import contextlib

from trunkbot.errors import BusError
from trunkbot.hardware import control_table as ct
from trunkbot.hardware.faults import ServoFault
from trunkbot.hardware.ids import id_ranges
from trunkbot.hardware.port import sdk_supports_baud
from trunkbot.hardware.readings import ChainReport, ServoInfo
from trunkbot.hardware.servo_bus import ServoBus
from trunkbot.hardware.transport import NoReply


class CommissioningBus(ServoBus):
    """A ``ServoBus`` that can survey its chain and find servos on a port."""

    sdk_supports_baud = staticmethod(sdk_supports_baud)

    def ping_all(self) -> dict[int, ServoInfo | None]:
        """Ping every configured id: id -> ServoInfo, or None if silent. One retry each, then
        the silent ones once more with every retry, after the others: a host or line busy
        for a moment is not a missing servo."""
        answers = {sid: self.ping(sid, tries=min(2, self.retries + 1)) for sid in self._id_list}
        for sid in [sid for sid, info in answers.items() if info is None]:
            answers[sid] = self.ping(sid)
        return answers

    def survey(self) -> ChainReport:
        """The configured chain against what answers, without raising (``trunkbot check``)."""
        answers = self.ping_all()
        found: dict[int, ServoInfo] = {}
        missing: list[int] = []
        wrong: list[tuple[int, str, ServoInfo]] = []
        problems: list[str] = []
        for spec in self.servos:
            info = answers[spec.id]
            if info is None:
                missing.append(spec.id)
                continue
            self.ensure_status_replies(spec.id)
            firmware = self.read_register(spec.id, "Firmware Version")
            info = ServoInfo(info.id, info.model_number, info.model_name, firmware)
            found[spec.id] = info
            if info.model_number != self._specs[spec.id].model_number:
                wrong.append((spec.id, spec.model, info))
        if len(missing) > 4:
            problems.append(f"missing: {len(missing)} of {len(self.servos)} servos (ids "
                            f"{id_ranges(missing)})")
        elif missing:
            problems.append("missing: " + ", ".join(self.label(i) for i in missing))
        for sid, expected, info in wrong[:4]:
            problems.append(f"{self.label(sid)} is {info.model_name or 'an unknown model'} "
                            f"(model number {info.model_number}), the config says {expected}")
        if len(wrong) > 4:
            problems.append(f"{len(wrong) - 4} more servos of another model (ids "
                            f"{id_ranges([sid for sid, _, _ in wrong[4:]])})")
        if self._forced_fast is not None:
            fast = self._forced_fast
        else:
            fast = bool(found) and all(
                self._specs[sid].supports_fast_read(info.firmware or 0)
                for sid, info in found.items())
        return ChainReport(port=self.port_name, baud=self.baud, found=found,
                           missing=tuple(missing), wrong_model=tuple(wrong),
                           fast_sync_read=fast, problems=tuple(problems))

    def ensure_status_replies(self, sid: int) -> None:
        """Status Return Level 2 (the factory value, a RAM item) on a servo that answers a
        ping: below 2 it acknowledges no write (level 1) or no read either (level 0), and
        every later write would look like a cut cable. A note goes to ``warnings``."""
        try:
            level: int | None = self.read_register(sid, "Status Return Level")
        except BusError:
            level = None  # no reply to any try: level 0 (answers only PING), or a bad line
        if level is not None and level >= 2:
            return
        reg = self._spec_of(sid).register("Status Return Level")
        with contextlib.suppress(NoReply):  # 2 is the factory value: harmless if it was
            self.link.transact("a write of Status Return Level = 2",
                               lambda: self.link.write_no_reply(sid, reg.address,
                                                                list(reg.encode(2))), tries=1)
        try:
            now = self.read_register(sid, "Status Return Level")
        except BusError:
            now = None
        if now != 2:
            if level is None:
                return  # still no reply to a read: not a setting, the caller will see why
            raise ServoFault(f"{self.label(sid)}: answers a ping but its Status Return Level "
                             f"({level}) cannot be set to 2; power-cycle it (2 is the factory "
                             f"value)", sid, self.label(sid))
        said = (f"had Status Return Level {level} (it acknowledged no write)" if level is not None
                else "answered no read until its Status Return Level was set")
        self.warnings.append(f"{self.label(sid)}: {said}; set it to 2, the factory value")

    def switch_baud(self, baud: int) -> None:
        """Talk at another baud rate from now on (scan, assign-id)."""
        self.link.set_baud(baud)
        self.baud = int(baud)

    def broadcast_ping(self) -> tuple[list[ServoInfo], bool]:
        """Every servo answering a broadcast PING at the current baud, and whether garbled
        bytes came back too (servos sharing an id talk over each other on a real bus).

        The list keeps duplicates (two servos with id 1 are two entries); the SDK's own
        ``broadcastPing`` returns a dict and would fold them into one, which is exactly what
        assign-id must not miss, so the reply is split here. Listens for the SDK's window:
        252 ids x (14 bytes + 3 ms) + 16 ms, about 0.8 s at 1 Mbps and 4.4 s at 9600 baud.
        """
        baud = self.baud
        raw, _ = self.link.transact("a broadcast ping",
                                    lambda: self.link.broadcast_ping_raw(baud), tries=1)
        replies, garbled = self.link.split_ping_replies(raw)
        return [ServoInfo(sid, number, ct.model_name(number), firmware)
                for sid, number, firmware in replies], garbled
