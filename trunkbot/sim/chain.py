"""The emulated chain: servos on one bus, instruction dispatch, replies in request order, faults.

A :class:`Chain` takes the bytes a client wrote (at the client's baud rate) and returns the
status packets the servos would put on the wire, each with its timing. Rules from the
e-manual (Protocol 2.0):

- Only servos whose Baud Rate (8) equals the client's baud hear anything: at another baud the
  bytes are garbage to them, so they stay silent.
- Unicast packets are answered by the addressed servo (or not at all); Broadcast (0xFE) WRITE,
  REG_WRITE, ACTION, REBOOT, SYNC_WRITE and BULK_WRITE get no status packet. A broadcast
  PING is answered by every servo, in ascending ID order. SYNC_READ / BULK_READ replies
  come in the order the request names the ids; a missing servo simply does not answer.
- FAST_SYNC_READ / FAST_BULK_READ: one status packet for all, ID 0xFE, blocks
  ``ERR ID DATA CRC`` per servo in request order, not byte-stuffed; each block's CRC is the
  running CRC of the packet so far (the e-manual example's values) and the last one is the
  packet's CRC. Each servo sends its block after hearing the previous one, so a missing
  servo (or one with firmware too old for Fast Sync Read) cuts the packet short.
- Status Return Level (68): 0 answers PING only, 1 also READs, 2 everything.
- The Secondary(Shadow) ID (12) is obeyed but never answered.
- A packet with a bad CRC gets a CRC Error status from the addressed servo.
- The error byte carries the alert bit (0x80) while a hardware error is latched.
- FACTORY_RESET 0xFF sent to the broadcast ID is ignored (newer X firmware refuses it).

Faults (:class:`FaultPlan`) act on the status packets a servo sends, like a bad cable would:
drop, corrupt the CRC, delay; and on the servos: unplug/replug, raise hardware errors.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from trunkbot.hardware.control_table import BAUD_RATES, model
from trunkbot.sim.body import BodyServo
from trunkbot.sim.clock import Clock, VirtualClock
from trunkbot.sim.dual_axis import pair_dual_axis
from trunkbot.sim.faults import (
    FAULT_SYNTAX,
    HARDWARE_ERROR_NAMES,
    LINE_FAULTS,
    FaultPlan,
    FaultSpecError,
    ScheduledFault,
    parse_fault_spec,
)
from trunkbot.sim.grip import Jam
from trunkbot.sim.protocol import (
    BROADCAST_ID,
    HEADER,
    CrcMismatch,
    ErrorCode,
    Instruction,
    Packet,
    PacketParser,
    build_status,
    crc16_buypass,
)
from trunkbot.sim.servo import EmulatedServo

__all__ = ["FAULT_SYNTAX", "Chain", "FaultPlan", "FaultSpecError", "Transmission",
           "parse_fault_spec", "wire_time"]

_READ_INSTRUCTIONS = (Instruction.READ, Instruction.SYNC_READ, Instruction.BULK_READ,
                      Instruction.FAST_SYNC_READ, Instruction.FAST_BULK_READ)


@dataclass(frozen=True)
class Transmission:
    """Bytes a servo (or the fast-read group) puts on the wire, with their timing.

    ``delay_s``: return delay plus injected latency before the first byte; ``wire_s``: the
    bytes' own time on the wire (bytes x 10 / baud).
    """

    data: bytes
    delay_s: float
    wire_s: float
    latency_s: float = 0.0


def wire_time(n_bytes: int, baud: int) -> float:
    """Seconds ``n_bytes`` take on the wire: 10 bits per byte (8N1)."""
    return n_bytes * 10.0 / baud


class Chain:
    """Emulated servos on one bus. All public methods are thread-safe."""

    def __init__(self, servos: Iterable[EmulatedServo], clock: Clock | None = None,
                 faults: FaultPlan | None = None) -> None:
        self.servos: list[EmulatedServo] = list(servos)
        self.clock: Clock = clock if clock is not None else (
            self.servos[0].clock if self.servos else VirtualClock())
        for s in self.servos:
            s.clock = self.clock
            s.on_goal = self._record_goal
        self.faults = faults if faults is not None else FaultPlan()
        self.faults.check_ids(s.id for s in self.servos)
        self.received_goals: dict[int, list[tuple[float, int]]] = {s.id: [] for s in self.servos}
        self.rejected_goals: dict[int, list[tuple[float, int]]] = {s.id: [] for s in self.servos}
        self.packets_received = 0
        self.crc_errors = 0
        self.lock = threading.RLock()
        self._parser = PacketParser()

    @classmethod
    def from_config(cls, cfg: Any, *, clock: Clock | None = None,
                    faults: FaultPlan | None = None,
                    firmware: int | Mapping[int, int] | None = None,
                    positions: Mapping[int, int] | None = None) -> Chain:
        """Exactly the configured trunk: ``cfg.servos`` (ids, models) and the gripper's at
        ``cfg.bus.baud``,
        with the Return Delay Time of ``cfg.bus.return_delay_us`` when it gives one."""
        bus = getattr(cfg, "bus", None)
        servo_map: list[Any] = list(cfg.servos)
        gripper = getattr(cfg, "gripper", None)
        if gripper is not None:  # the tip gripper answers on the same bus
            servo_map.append((gripper.id, gripper.model))
        chain = cls.from_servo_map(servo_map, baud=getattr(bus, "baud", 1_000_000), clock=clock,
                                   firmware=firmware, faults=faults, positions=positions)
        delay_us = getattr(bus, "return_delay_us", None)
        if delay_us is not None:
            for s in chain.servos:
                s.set("Return Delay Time", int(delay_us) // 2)
        return chain

    @classmethod
    def from_servo_map(cls, servo_map: Iterable[tuple[int, str]], *, baud: int = 1_000_000,
                       clock: Clock | None = None, firmware: int | Mapping[int, int] | None = None,
                       faults: FaultPlan | None = None,
                       positions: Mapping[int, int] | None = None) -> Chain:
        """A chain of servos ``[(id, model name), ...]`` (or objects with ``.id`` and
        ``.model``, like a config's servos) at ``baud``, all at 2048 unless ``positions`` says
        otherwise; ``firmware`` is one version or a per-id map."""
        clock = clock if clock is not None else VirtualClock()
        servos = []
        seen: set[int] = set()
        for item in servo_map:
            servo_id, model_name = (item if isinstance(item, tuple)
                                    else (item.id, item.model))  # type: ignore[attr-defined]
            if servo_id in seen:
                raise ValueError(f"servo id {servo_id} is used twice in the servo map")
            seen.add(servo_id)
            fw = firmware.get(servo_id) if isinstance(firmware, Mapping) else firmware
            pos = positions.get(servo_id, 2048) if positions else 2048
            servos.append(BodyServo(model(model_name), servo_id, clock=clock, baud=baud,
                                        firmware=fw, position=pos))
        pair_dual_axis(servos)
        return cls(servos, clock=clock, faults=faults)

    # ------------------------------------------------------------------ lookups / helpers
    @property
    def ids(self) -> list[int]:
        return sorted(s.id for s in self.servos)

    def servo(self, servo_id: int) -> EmulatedServo:
        for s in self.servos:
            if s.id == servo_id:
                return s
        raise KeyError(f"no emulated servo with id {servo_id}")

    def __getitem__(self, servo_id: int) -> EmulatedServo:
        return self.servo(servo_id)

    def unplug(self, *ids: int) -> None:
        with self.lock:
            for i in ids:
                self.servo(i).plugged = False

    def replug(self, *ids: int) -> None:
        """Plug servos back in: like a power cycle, they come back rebooted."""
        with self.lock:
            for i in ids:
                s = self.servo(i)
                if not s.plugged:
                    s.plugged = True
                    s.reboot()

    def raise_hardware_error(self, servo_id: int, bits: int) -> None:
        with self.lock:
            self.servo(servo_id).raise_hardware_error(bits)

    def push_to(self, servo_id: int, ticks: float) -> None:
        with self.lock:
            self.servo(servo_id).push_to(ticks)

    def update(self) -> None:
        """Bring every servo and the scheduled faults up to the clock's time."""
        with self.lock:
            self._run_scheduled()
            for s in self.servos:
                s.update()

    def _record_goal(self, servo: EmulatedServo, t: float, ticks: int, accepted: bool) -> None:
        self.received_goals.setdefault(servo.id, []).append((t, ticks))
        if not accepted:
            self.rejected_goals.setdefault(servo.id, []).append((t, ticks))

    def _run_scheduled(self) -> None:
        now = self.clock.now()
        for event in self.faults.scheduled:
            if event.done or event.at_s > now:
                continue
            event.done = True
            if event.kind in LINE_FAULTS:
                self._start_line_fault(event)
            for i in event.ids:
                try:
                    s = self.servo(i)
                except KeyError:
                    continue
                if event.kind == "unplug":
                    s.plugged = False
                elif event.kind == "replug":
                    if not s.plugged:
                        s.plugged = True
                        s.reboot()
                elif event.kind == "jam":
                    s.update()
                    s.grip = Jam(s._pos)
                else:
                    s.raise_hardware_error(HARDWARE_ERROR_NAMES[event.kind])

    def _start_line_fault(self, event: ScheduledFault) -> None:
        f = self.faults
        if event.kind == "drop":
            f.drop_next += int(event.value)
        elif event.kind == "drop-rate":
            f.drop_rate = event.value
        elif event.kind == "corrupt":
            f.corrupt_next += int(event.value)
        elif event.kind == "corrupt-rate":
            f.corrupt_rate = event.value
        else:
            f.latency_s = event.value

    # ------------------------------------------------------------------ the bus
    def receive(self, data: bytes, client_baud: int | None = None, *,
                after_each: Callable[[bytes, list[Transmission]], None] | None = None
                ) -> list[Transmission]:
        """Feed bytes written by a client at ``client_baud`` (None: always the chain's own);
        return what the servos send back, in order.

        ``after_each(raw, replies)`` is called after each complete packet, before the next one
        is dispatched: a virtual clock advances there by that packet's bus time, so the next
        packet meets the servos at the same time whether the bytes came in one read or two.
        """
        with self.lock:
            out: list[Transmission] = []
            for item in self._parser.feed(data):
                replies = self._dispatch(item, client_baud)
                if after_each is not None:
                    after_each(item.raw, replies)
                out.extend(replies)
            return out

    def discard_partial(self) -> None:
        """Forget a half-received packet (a silence on the line resets the receivers)."""
        with self.lock:
            self._parser.discard_partial()

    def _listeners(self, client_baud: int | None) -> list[EmulatedServo]:
        if client_baud is None:
            return [s for s in self.servos if s.plugged]
        # `s.baud` inline (every packet, every servo; writes keep the register defined)
        return [s for s in self.servos
                if s.plugged and BAUD_RATES[s.memory[s._at.baud_rate]] == client_baud]

    def _dispatch(self, item: Packet | CrcMismatch, client_baud: int | None
                  ) -> list[Transmission]:
        self._run_scheduled()
        listeners = self._listeners(client_baud)
        if not listeners:
            return []
        if isinstance(item, CrcMismatch):
            self.crc_errors += 1
            target = self._unicast_target(listeners, item.id)
            if target is None or not self._answers(target, item.instruction):
                return []
            return self._status(target, ErrorCode.CRC)
        self.packets_received += 1
        pid = item.id
        now = self.clock.now
        for s in listeners:
            if s.plant is not None and s._present_stale:
                s.plant.sync(s._t, force=True)  # every packet brings a plant up to its servos
            mem, at = s.memory, s._at
            if pid == BROADCAST_ID or pid == mem[at.id] or pid == mem[at.shadow_id]:
                # `note_instruction`, inline (every servo, every packet): feeds the watchdog
                if now() > s._t:
                    s.update()
                s._last_instruction_t = now()
        handler = _HANDLERS.get(item.instruction)
        if handler is None:
            target = self._unicast_target(listeners, item.id)
            if target is None or target.status_return_level < 2:
                return []
            return self._status(target, ErrorCode.INSTRUCTION)
        return handler(self, item, listeners)

    # ------------------------------------------------------------------ status packets
    @staticmethod
    def _unicast_target(listeners: Sequence[EmulatedServo], packet_id: int
                        ) -> EmulatedServo | None:
        for s in listeners:
            if s.id == packet_id:
                return s
        return None

    @staticmethod
    def _shadow_targets(listeners: Sequence[EmulatedServo], packet_id: int
                        ) -> list[EmulatedServo]:
        return [s for s in listeners
                if s.id != packet_id and s.memory[s._at.shadow_id] == packet_id]

    @staticmethod
    def _answers(servo: EmulatedServo, instruction: int) -> bool:
        level = servo.status_return_level
        if instruction == Instruction.PING:
            return True
        if instruction in _READ_INSTRUCTIONS:
            return level >= 1
        return level >= 2

    @staticmethod
    def _error_byte(servo: EmulatedServo, code: int) -> int:
        return code | (ErrorCode.ALERT if servo.hardware_error_status else 0)

    def _status(self, servo: EmulatedServo, code: int, params: bytes = b"") -> list[Transmission]:
        packet = build_status(servo.id, self._error_byte(servo, code), params)
        return self._transmit(servo, packet)

    def _transmit(self, servo: EmulatedServo, packet: bytes) -> list[Transmission]:
        if self.faults.take_drop():
            return []
        if self.faults.take_corrupt():
            packet = packet[:-1] + bytes([packet[-1] ^ 0xFF])
        latency = self.faults.latency_s
        return [Transmission(packet, servo.return_delay_s + latency,
                             wire_time(len(packet), servo.baud), latency)]

    # ------------------------------------------------------------------ instructions
    def _ping(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        if p.id == BROADCAST_ID:
            targets = sorted(listeners, key=lambda s: s.id)
        else:
            t = self._unicast_target(listeners, p.id)
            targets = [t] if t is not None else []
        out: list[Transmission] = []
        for s in targets:
            info = s.spec.model_number.to_bytes(2, "little") + bytes([s.firmware])
            out += self._status(s, ErrorCode.NONE, info)
        return out

    def _read(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        target = self._unicast_target(listeners, p.id)
        for shadow in self._shadow_targets(listeners, p.id):
            shadow.update()
        if target is None:
            return []
        if len(p.params) != 4:
            return self._status(target, ErrorCode.DATA_LENGTH) if self._answers(
                target, p.instruction) else []
        address = p.params[0] | (p.params[1] << 8)
        length = p.params[2] | (p.params[3] << 8)
        error, data = target.read(address, length)
        if not self._answers(target, p.instruction):
            return []
        return self._status(target, error, data)

    def _write(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        return self._write_like(p, listeners, register=False)

    def _reg_write(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        return self._write_like(p, listeners, register=True)

    def _write_like(self, p: Packet, listeners: list[EmulatedServo], register: bool
                    ) -> list[Transmission]:
        target = None if p.id == BROADCAST_ID else self._unicast_target(listeners, p.id)
        if p.id == BROADCAST_ID:
            targets = list(listeners)
        else:
            targets = self._shadow_targets(listeners, p.id)
            if target is not None:
                targets.append(target)
        error = ErrorCode.DATA_LENGTH
        for s in targets:
            if len(p.params) < 3:
                result = ErrorCode.DATA_LENGTH
            else:
                address = p.params[0] | (p.params[1] << 8)
                data = p.params[2:]
                result = s.reg_write(address, data) if register else s.write(address, data)
            if s is target:
                error = result
        if target is None or not self._answers(target, p.instruction):
            return []
        # answered with the id the packet was sent to, even when the write changed the ID
        # (the status leaves before the new ID and Baud Rate take effect)
        packet = build_status(p.id, self._error_byte(target, error))
        return self._transmit(target, packet)

    def _action(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        if p.id == BROADCAST_ID:
            for s in listeners:
                if s.registered is not None:
                    s.action()
            return []
        targets = self._shadow_targets(listeners, p.id)
        for s in targets:
            if s.registered is not None:
                s.action()
        target = self._unicast_target(listeners, p.id)
        if target is None:
            return []
        error = target.action()
        return self._status(target, error) if self._answers(target, p.instruction) else []

    def _factory_reset(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        option = p.params[0] if len(p.params) == 1 else None
        if p.id == BROADCAST_ID:
            if option in (0x01, 0x02):
                for s in listeners:
                    s.factory_reset(option)
            return []
        target = self._unicast_target(listeners, p.id)
        if target is None:
            return []
        if option is None:
            return self._status(target, ErrorCode.DATA_LENGTH) if self._answers(
                target, p.instruction) else []
        if option not in (0xFF, 0x01, 0x02):
            return self._status(target, ErrorCode.DATA_RANGE) if self._answers(
                target, p.instruction) else []
        # the status packet leaves before the reset takes effect (old id, old baud)
        out = self._status(target, ErrorCode.NONE) if self._answers(target, p.instruction) else []
        target.factory_reset(option)
        return out

    def _reboot(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        if p.id == BROADCAST_ID:
            for s in listeners:
                s.reboot()
            return []
        target = self._unicast_target(listeners, p.id)
        if target is None:
            return []
        out = self._status(target, ErrorCode.NONE) if self._answers(target, p.instruction) else []
        target.reboot()
        return out

    def _clear(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        targets = list(listeners) if p.id == BROADCAST_ID else [
            s for s in listeners if s.id == p.id]
        results = {}
        for s in targets:
            if p.params == bytes([0x01, 0x44, 0x58, 0x4C, 0x22]):
                results[s.id] = s.clear_multi_turn()
            else:
                results[s.id] = ErrorCode.DATA_RANGE
        if p.id == BROADCAST_ID or not targets:
            return []
        target = targets[0]
        if not self._answers(target, p.instruction):
            return []
        return self._status(target, results[target.id])

    def _sync_write(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        if p.id != BROADCAST_ID or len(p.params) < 4:
            return []
        address = p.params[0] | (p.params[1] << 8)
        length = p.params[2] | (p.params[3] << 8)
        body = p.params[4:]
        if length == 0 or len(body) % (length + 1):
            return []  # malformed: the firmware ignores it
        by_id = {s.id: s for s in listeners}
        for k in range(0, len(body), length + 1):
            s = by_id.get(body[k])
            if s is not None:
                s.write(address, body[k + 1: k + 1 + length])
        return []

    def _bulk_write(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        if p.id != BROADCAST_ID:
            return []
        by_id = {s.id: s for s in listeners}
        body = p.params
        k = 0
        while k + 5 <= len(body):
            servo_id = body[k]
            address = body[k + 1] | (body[k + 2] << 8)
            length = body[k + 3] | (body[k + 4] << 8)
            data = body[k + 5: k + 5 + length]
            if len(data) < length:
                break
            s = by_id.get(servo_id)
            if s is not None:
                s.write(address, data)
            k += 5 + length
        return []

    def _sync_read_requests(self, p: Packet) -> list[tuple[int, int, int]] | None:
        if p.id != BROADCAST_ID or len(p.params) < 5:
            return None
        address = p.params[0] | (p.params[1] << 8)
        length = p.params[2] | (p.params[3] << 8)
        return [(i, address, length) for i in p.params[4:]]

    @staticmethod
    def _bulk_read_requests(p: Packet) -> list[tuple[int, int, int]] | None:
        if p.id != BROADCAST_ID or len(p.params) < 5 or len(p.params) % 5:
            return None
        out = []
        for k in range(0, len(p.params), 5):
            b = p.params[k: k + 5]
            out.append((b[0], b[1] | (b[2] << 8), b[3] | (b[4] << 8)))
        return out

    def _sync_read(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        return self._group_read(self._sync_read_requests(p), listeners, p.instruction)

    def _bulk_read(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        return self._group_read(self._bulk_read_requests(p), listeners, p.instruction)

    def _group_read(self, requests: list[tuple[int, int, int]] | None,
                    listeners: list[EmulatedServo], instruction: int) -> list[Transmission]:
        if not requests:
            return []
        by_id = {s.id: s for s in listeners}
        out: list[Transmission] = []
        for servo_id, address, length in requests:
            s = by_id.get(servo_id)
            if s is None or not self._answers(s, instruction):
                continue  # on hardware: a gap in the replies, the SDK times out for this id
            error, data = s.read(address, length)
            out += self._status(s, error, data)
        return out

    def _fast_sync_read(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        return self._fast_read(self._sync_read_requests(p), listeners, p.instruction)

    def _fast_bulk_read(self, p: Packet, listeners: list[EmulatedServo]) -> list[Transmission]:
        return self._fast_read(self._bulk_read_requests(p), listeners, p.instruction)

    def _fast_read(self, requests: list[tuple[int, int, int]] | None,
                   listeners: list[EmulatedServo], instruction: int) -> list[Transmission]:
        if not requests:
            return []
        # every cycle, every servo: `_answers` (level >= 1 for reads), `_error_byte` inline
        by_id = {s.id: s for s in listeners}
        blocks: list[tuple[EmulatedServo, bytes]] = []
        delay = 0.0
        for servo_id, address, length in requests:
            s = by_id.get(servo_id)
            if (s is None or s.firmware < s.spec.fast_read_min_firmware
                    or s.memory[s._at.status_return_level] < 1):
                break  # the servos after it wait for a block that never comes
            error, data = s.read(address, length)
            err = error | (ErrorCode.ALERT if s.memory[s._at.hardware_error] else 0)
            blocks.append((s, bytes((err, servo_id)) + (bytes(length) if error else data)))
            delay += s.return_delay_s
        if not blocks:
            return []
        full_length = 1 + (sum(len(b) + 2 for _, b in blocks) if len(blocks) == len(requests)
                           else sum(n + 4 for _, _, n in requests))  # announces the whole packet
        packet = bytearray(HEADER + bytes([BROADCAST_ID, full_length & 0xFF, full_length >> 8,
                                           Instruction.STATUS]))
        crc = crc16_buypass(bytes(packet))
        for _, block in blocks:
            packet += block
            crc = crc16_buypass(block, crc)  # running CRC of the packet so far
            packet += (tail := bytes((crc & 0xFF, crc >> 8)))
            crc = crc16_buypass(tail, crc)
        if self.faults.take_drop():
            return []
        if self.faults.take_corrupt():
            packet[-1] ^= 0xFF
        latency = self.faults.latency_s
        return [Transmission(bytes(packet), delay + latency,
                             wire_time(len(packet), blocks[0][0].baud), latency)]


_HANDLERS = {
    Instruction.PING: Chain._ping,
    Instruction.READ: Chain._read,
    Instruction.WRITE: Chain._write,
    Instruction.REG_WRITE: Chain._reg_write,
    Instruction.ACTION: Chain._action,
    Instruction.FACTORY_RESET: Chain._factory_reset,
    Instruction.REBOOT: Chain._reboot,
    Instruction.CLEAR: Chain._clear,
    Instruction.SYNC_READ: Chain._sync_read,
    Instruction.SYNC_WRITE: Chain._sync_write,
    Instruction.FAST_SYNC_READ: Chain._fast_sync_read,
    Instruction.BULK_READ: Chain._bulk_read,
    Instruction.BULK_WRITE: Chain._bulk_write,
    Instruction.FAST_BULK_READ: Chain._fast_bulk_read,
}
