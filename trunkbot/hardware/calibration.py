"""Calibration files: each servo's offset (and optionally its measured range), per trunk.

``trunkbot calibrate`` writes one; the trunk config refers to it with a top-level
``calibration: FILE`` (relative to the config's directory) and ``load_config`` applies it::

    # trunkbot calibration of thesis-trunk
    trunk: thesis-trunk
    servos:
      - {id: 1, joint: 0, role: head, offset_ticks: 12}
      - {id: 2, joint: 0, role: pitch, offset_ticks: -31, min_ticks: 1290, max_ticks: 2810}

      gripper: {id: 41, closed_deg: -31.2, open_deg: 58.9}

``offset_ticks`` is the present position with the trunk held straight, minus 2048 (so the
straight pose is 0 rad whatever the servo's direction). ``min_ticks``/``max_ticks``, when given,
replace the servo's limits from the config. A servo missing from the file keeps its config
values. ``gripper`` (optional): the tip gripper's angles with its fingers touching and open, as
taught; they replace the config's ``gripper.closed_deg``/``open_deg``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol, TypeVar

from trunkbot import files
from trunkbot.errors import ConfigError
from trunkbot.schema._base import validate
from trunkbot.schema.calibration import CalibrationFile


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


@dataclasses.dataclass(frozen=True)
class GripperCalibration:
    id: int
    closed_deg: float
    open_deg: float


def _fail(source: str, path: str, message: str) -> ConfigError:
    return ConfigError(f"{source}: {path}: {message}" if path else f"{source}: {message}")


def read_calibration(path: Path) -> list[ServoCalibration]:
    """Parse a calibration file; errors name the file and the key path. It is read like every
    other file (`trunkbot.files`): a pipe or a device is refused, not waited on."""
    doc = _read(path)
    return [ServoCalibration(id=e.id, joint=-1 if e.joint is None else e.joint,
                             role=e.role or "", offset_ticks=e.offset_ticks,
                             min_ticks=e.min_ticks, max_ticks=e.max_ticks)
            for e in doc.servos]


def read_gripper_calibration(path: Path) -> GripperCalibration | None:
    """The file's taught gripper angles, or None when it has none."""
    g = _read(path).gripper
    return None if g is None else GripperCalibration(g.id, g.closed_deg, g.open_deg)


def _read(path: Path) -> CalibrationFile:
    source = str(path)
    if not Path(path).exists():
        raise ConfigError(f"{source}: no such calibration file (run 'trunkbot calibrate', or "
                          f"fix the config's calibration key)")
    raw = files.load_yaml(path, "calibration file", source)
    doc: CalibrationFile = validate(CalibrationFile, raw, source, "calibration file")
    return doc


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


def write_calibration(path: Path, trunk_name: str, entries: Sequence[ServoCalibration],
                      gripper: GripperCalibration | None = None) -> None:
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
    if gripper is not None:
        lines.append(f"gripper: {{id: {gripper.id}, closed_deg: {gripper.closed_deg:.1f}, "
                     f"open_deg: {gripper.open_deg:.1f}}}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
