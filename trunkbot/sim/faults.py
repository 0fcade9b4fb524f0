"""Faults of the emulated chain: what a bad cable or a tired servo does, on a schedule.

A :class:`FaultPlan` drops or corrupts status packets (per servo, a count or a rate), delays
replies, and at chain times unplugs/replugs servos, jams a servo's gear train (``jam:41@1``:
the gripper's fingers stay where they are from 1 s on), latches hardware errors or starts any
of the line faults (``drop:20@5``: twenty replies lost from 5 s on).
``parse_fault_spec`` reads the ``--fault SPEC`` syntax of ``virtual-bus``, ``feed`` and
``replay`` (``FAULT_SYNTAX``).
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterable
from dataclasses import dataclass, field

from trunkbot.hardware.control_table import HardwareError
from trunkbot.hardware.ids import id_ranges

HARDWARE_ERROR_NAMES: dict[str, int] = {
    "voltage": HardwareError.INPUT_VOLTAGE,
    "overheat": HardwareError.OVERHEATING,
    "encoder": HardwareError.MOTOR_ENCODER,
    "shock": HardwareError.ELECTRICAL_SHOCK,
    "overload": HardwareError.OVERLOAD,
}

class FaultSpecError(ValueError):
    """A --fault SPEC that does not parse; the message shows the accepted syntax."""


@dataclass
class ScheduledFault:
    """A fault that happens at chain time ``at_s``: ``kind`` in unplug/replug/<error name>."""

    at_s: float
    kind: str
    ids: tuple[int, ...]
    done: bool = False
    spec: str = ""  # the --fault SPEC it came from, for messages
    value: float = 0.0  # line faults (drop, corrupt, latency-ms, ...): their argument


@dataclass
class FaultPlan:
    """What goes wrong on the bus. Tests change the fields at any time (under the chain lock
    if a pty server is running: use the Chain's helpers)."""

    drop_next: int = 0  # drop the next n status packets
    drop_rate: float = 0.0  # drop each status packet with this probability
    corrupt_next: int = 0  # corrupt the CRC of the next n status packets
    corrupt_rate: float = 0.0
    latency_s: float = 0.0  # extra delay before every status packet
    seed: int = 0
    scheduled: list[ScheduledFault] = field(default_factory=list)
    dropped: int = 0  # counters, for tests and the CLI's summary
    corrupted: int = 0
    _rng: random.Random | None = field(default=None, repr=False)

    def check_ids(self, ids: Iterable[int]) -> None:
        """Refuse a scheduled fault naming a servo that is not on the chain (``ids``): it
        would silently never happen. FaultSpecError names the id and the chain's ids."""
        present = set(ids)
        for event in self.scheduled:
            absent = [i for i in event.ids if i not in present]
            if absent:
                spec = event.spec or f"{event.kind}:{','.join(map(str, event.ids))}"
                which = (f"servo {absent[0]} is" if len(absent) == 1 else
                         f"servos {id_ranges(absent)} are")
                chain = f"its ids are {id_ranges(sorted(present))}" if present else "it is empty"
                raise FaultSpecError(f"--fault {spec}: {which} not on the chain ({chain}); "
                                     f"name servos of the chain")

    @property
    def rng(self) -> random.Random:
        if self._rng is None:
            self._rng = random.Random(self.seed)
        return self._rng

    def take_drop(self) -> bool:
        if self.drop_next > 0:
            self.drop_next -= 1
            self.dropped += 1
            return True
        if self.drop_rate > 0 and self.rng.random() < self.drop_rate:
            self.dropped += 1
            return True
        return False

    def take_corrupt(self) -> bool:
        if self.corrupt_next > 0:
            self.corrupt_next -= 1
            self.corrupted += 1
            return True
        if self.corrupt_rate > 0 and self.rng.random() < self.corrupt_rate:
            self.corrupted += 1
            return True
        return False


FAULT_SYNTAX = (
    "drop:N[@S] | drop-rate:P[@S] | corrupt:N[@S] | corrupt-rate:P[@S] | latency-ms:MS[@S] | "
    "seed:N | unplug:IDS[@S] | replug:IDS[@S] | jam:IDS[@S] | "
    "overload|overheat|voltage|shock|encoder:IDS[@S] "
    "(IDS like 7 or 3,5 or 1-4; @S = seconds after start)"
)
LINE_FAULTS = ("drop", "drop-rate", "corrupt", "corrupt-rate", "latency-ms")


def _parse_ids(text: str, spec: str) -> tuple[int, ...]:
    ids: list[int] = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = (int(v) for v in part.split("-", 1))
            if lo > hi:
                raise FaultSpecError(f"--fault {spec}: the id range {part} is reversed; "
                                     f"write it low to high ({hi}-{lo})")
            ids.extend(range(lo, hi + 1))
        else:
            ids.append(int(part))
    bad = [i for i in ids if not 0 <= i <= 252]
    if bad:
        raise FaultSpecError(f"--fault {spec}: servo id {bad[0]} is outside 0..252; use "
                             f"{FAULT_SYNTAX}")
    if not ids:
        raise ValueError(text)
    return tuple(ids)


def parse_fault_spec(spec: str, plan: FaultPlan | None = None) -> FaultPlan:
    """Add one ``--fault`` SPEC to ``plan`` (a new one if None); see :data:`FAULT_SYNTAX`."""
    plan = plan if plan is not None else FaultPlan()
    kind, sep, arg = spec.strip().partition(":")
    kind = kind.lower()
    try:
        if not sep or not arg:
            raise ValueError(spec)
        if kind in LINE_FAULTS and "@" in arg:
            # from S seconds after the start: parsed into a plan of its own, applied then
            value_text, _, at = arg.partition("@")
            try:
                later = parse_fault_spec(f"{kind}:{value_text}")
            except FaultSpecError as exc:  # name the SPEC as it was given
                raise FaultSpecError(str(exc).replace(f"{kind}:{value_text}", spec.strip(), 1)
                                     ) from None
            value = {"drop": later.drop_next, "drop-rate": later.drop_rate,
                     "corrupt": later.corrupt_next, "corrupt-rate": later.corrupt_rate,
                     "latency-ms": later.latency_s}[kind]
            plan.scheduled.append(ScheduledFault(_at_seconds(at, spec), kind, (),
                                                 spec=spec.strip(), value=float(value)))
        elif kind == "drop":
            plan.drop_next += _count(arg, spec)
        elif kind == "drop-rate":
            plan.drop_rate = _probability(arg, spec)
        elif kind == "corrupt":
            plan.corrupt_next += _count(arg, spec)
        elif kind == "corrupt-rate":
            plan.corrupt_rate = _probability(arg, spec)
        elif kind == "latency-ms":
            latency_ms = float(arg)
            if not 0.0 <= latency_ms < math.inf:
                raise FaultSpecError(f"--fault {spec}: the latency must be 0 ms or more "
                                     f"(e.g. latency-ms:5); use {FAULT_SYNTAX}")
            plan.latency_s = latency_ms / 1000.0
        elif kind == "seed":
            plan.seed = int(arg)
            plan._rng = None
        elif kind in ("unplug", "replug", "jam", *HARDWARE_ERROR_NAMES):
            ids_text, _, at = arg.partition("@")
            at_s = _at_seconds(at, spec) if at else 0.0
            plan.scheduled.append(ScheduledFault(at_s, kind, _parse_ids(ids_text, spec),
                                                 spec=spec.strip()))
        else:
            raise FaultSpecError(f"unknown fault {kind!r} in {spec!r}; use {FAULT_SYNTAX}")
    except FaultSpecError:
        raise
    except ValueError:
        raise FaultSpecError(f"cannot read fault {spec!r}; use {FAULT_SYNTAX}") from None
    return plan


def _at_seconds(text: str, spec: str) -> float:
    at_s = float(text)
    if not 0.0 <= at_s < math.inf:
        raise FaultSpecError(f"--fault {spec}: @S is seconds after the start, 0 or more; use "
                             f"{FAULT_SYNTAX}")
    return at_s


def _probability(text: str, spec: str) -> float:
    p = float(text)
    if not 0.0 <= p <= 1.0:
        raise FaultSpecError(f"--fault {spec}: a rate is a probability from 0 to 1 (0.05: one "
                             f"reply in 20), not {text}; use {FAULT_SYNTAX}")
    return p


def _count(text: str, spec: str) -> int:
    n = int(text)
    if n < 0:
        raise FaultSpecError(f"--fault {spec}: the count must be 0 or more, not {n}; use "
                             f"{FAULT_SYNTAX}")
    return n
