"""Calibration files: each servo's offset (and optionally its measured range), per trunk.

``trunkbot calibrate`` writes one; the trunk config refers to it with a top-level
``calibration: FILE`` (relative to the config's directory) and ``load_config`` applies it::

    # trunkbot calibration of thesis-trunk
    trunk: thesis-trunk
    servos:
      - {id: 1, joint: 0, role: head, offset_ticks: 12}
      - {id: 2, joint: 0, role: pitch, offset_ticks: -31, min_ticks: 1290, max_ticks: 2810}

``offset_ticks`` is the present position with the trunk held straight, minus 2048 (so the
straight pose is 0 rad whatever the servo's direction). ``min_ticks``/``max_ticks``, when given,
replace the servo's limits from the config. A servo missing from the file keeps its config
values.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, TypeVar

import yaml

from trunkbot.errors import ConfigError


class _Servo(Protocol):
    """What a calibration is applied to: ``trunkbot.config.ServoSpec`` (a frozen dataclass;
    named by its fields here, so that the config, which applies calibrations, is not
    imported back)."""

    @property
    def id(self) -> int: ...

    @property
    def joint(self) -> int: ...

    @property
    def role(self) -> str: ...


S = TypeVar("S", bound=_Servo)


@dataclasses.dataclass(frozen=True)
class ServoCalibration:
    id: int
    joint: int
    role: str
    offset_ticks: int
    min_ticks: int | None = None
    max_ticks: int | None = None


def _fail(source: str, path: str, message: str) -> ConfigError:
    return ConfigError(f"{source}: {path}: {message}" if path else f"{source}: {message}")


def _int(source: str, value: Any, path: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(source, path, f"expected a whole number, got {value!r}")
    if not lo <= value <= hi:
        raise _fail(source, path, f"must be within {lo}..{hi}, got {value}")
    return value


def read_calibration(path: Path) -> list[ServoCalibration]:
    """Parse a calibration file; errors name the file and the key path."""
    source = str(path)
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{source}: no such calibration file (run 'trunkbot calibrate', or "
                          f"fix the config's calibration key)") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{source}: cannot read the calibration file ({exc.__class__.__name__})"
                          f"; run 'trunkbot calibrate' again") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("servos"), list):
        raise _fail(source, "servos", "expected a list of {id, offset_ticks, ...}")
    unknown_top = sorted(set(raw) - {"trunk", "servos"})
    if unknown_top:
        raise _fail(source, unknown_top[0], "unknown key (allowed: trunk, servos)")
    out = []
    keys = {"id", "joint", "role", "offset_ticks", "min_ticks", "max_ticks"}
    for k, entry in enumerate(raw["servos"]):
        p = f"servos[{k}]"
        if not isinstance(entry, dict):
            raise _fail(source, p, "expected a mapping {id, offset_ticks, ...}")
        extra = sorted(set(entry) - keys)
        if extra:
            raise _fail(source, f"{p}.{extra[0]}", f"unknown key (allowed: {', '.join(keys)})")
        for req in ("id", "offset_ticks"):
            if req not in entry:
                raise _fail(source, p, f"missing key '{req}'")
        lo = hi = None
        if ("min_ticks" in entry) != ("max_ticks" in entry):
            raise _fail(source, p, "give both min_ticks and max_ticks, or neither")
        if "min_ticks" in entry:
            lo = _int(source, entry["min_ticks"], f"{p}.min_ticks", 0, 4095)
            hi = _int(source, entry["max_ticks"], f"{p}.max_ticks", 0, 4095)
            if lo >= hi:
                raise _fail(source, p, f"min_ticks {lo} >= max_ticks {hi}")
        out.append(ServoCalibration(
            id=_int(source, entry["id"], f"{p}.id", 0, 252),
            joint=_int(source, entry.get("joint", -1), f"{p}.joint", -1, 100),
            role=str(entry.get("role", "")),
            offset_ticks=_int(source, entry["offset_ticks"], f"{p}.offset_ticks", -4095, 4095),
            min_ticks=lo, max_ticks=hi,
        ))
    return out


def apply_calibration(path: Path, servos: Sequence[S], config_source: str) -> tuple[S, ...]:
    """``servos`` with the file's offsets and ranges; every id must be one of the config's."""
    entries = read_calibration(path)
    by_id = {s.id: s for s in servos}
    updated = dict(by_id)
    for k, e in enumerate(entries):
        p = f"servos[{k}]"
        spec = by_id.get(e.id)
        if spec is None:
            raise _fail(str(path), f"{p}.id", f"servo {e.id} is not in {config_source}: "
                                              f"calibrate again with this config")
        if (e.joint >= 0 and e.joint != spec.joint) or (e.role and e.role != spec.role):
            raise _fail(str(path), p, f"servo {e.id} is joint {spec.joint} {spec.role} in "
                                      f"{config_source}, not joint {e.joint} {e.role}: "
                                      f"calibrate again with this config")
        changes: dict[str, int] = {"offset_ticks": e.offset_ticks}
        if e.min_ticks is not None and e.max_ticks is not None:
            changes.update(min_ticks=e.min_ticks, max_ticks=e.max_ticks)
        updated[e.id] = dataclasses.replace(spec, **changes)  # type: ignore[type-var]
    return tuple(updated[s.id] for s in servos)


def write_calibration(path: Path, trunk_name: str, entries: Sequence[ServoCalibration]) -> None:
    """Write a calibration file (one flow-style line per servo, so it reads like a table)."""
    lines = [f"# trunkbot calibration of {trunk_name}",
             "# offset_ticks: present position with the trunk held straight, minus 2048.",
             f"trunk: {trunk_name}", "servos:"]
    for e in entries:
        fields = [f"id: {e.id}", f"joint: {e.joint}", f"role: {e.role}",
                  f"offset_ticks: {e.offset_ticks}"]
        if e.min_ticks is not None and e.max_ticks is not None:
            fields += [f"min_ticks: {e.min_ticks}", f"max_ticks: {e.max_ticks}"]
        lines.append("  - {" + ", ".join(fields) + "}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
