"""The motion file: a CSV of joint angles over time, shared by planning, recording and replay.

Format (version 1)::

    # trunkbot motion v1
    # {"joints": 20, "joint_names": ["j0", ...], "units": {...}, "rate_hz": 100.0, ...}
    t_s,j0_head_deg,j0_pitch_deg,j1_head_deg,j1_pitch_deg,...,phase
    0.000000,0.0000,0.0000,...,rest->food

- line 1 is exactly ``# trunkbot motion v1``;
- line 2 is ``#`` and one JSON object (`MotionMeta`): joint count, joint names, units, rate,
  source, the trunk's fingerprint (`TrunkConfig.fingerprint`), creation time (UTC, ISO 8601);
- line 3 is the header: ``t_s``, then ``<joint>_head_deg,<joint>_pitch_deg`` for each joint in
  order; more columns may follow (trunkbot writes and reads ``gripper_deg``, the tip
  gripper's angle, and ``phase``; a file without ``gripper_deg`` has no gripper channel);
- then one row per sample, times strictly increasing.

`MotionWriter` writes and flushes row by row, so a write that is interrupted (power, Ctrl-C)
leaves every complete row readable; `read_motion` ignores an unterminated last line for that
reason (and says so in ``meta.truncated``). Every other defect is a `ConfigError` naming the
line and column: ``walk.csv: line 12, column 5 (j1_pitch_deg): 'abc' is not a number``.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import stat
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np

from trunkbot import files
from trunkbot.errors import ConfigError
from trunkbot.motion.trajectory import Trajectory, phases_from_names

MAGIC = "# trunkbot motion v1"
UNITS = {"t": "s", "angles": "deg"}
PHASE_COLUMN = "phase"
GRIPPER_COLUMN = "gripper_deg"


def joint_names(n: int) -> list[str]:
    """The default joint names: j0 … j(N−1) (joint i sits at P_i)."""
    return [f"j{i}" for i in range(n)]


def angle_columns(names: list[str]) -> list[str]:
    return [f"{j}_{role}_deg" for j in names for role in ("head", "pitch")]


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


@dataclass
class MotionMeta:
    """The JSON object on line 2. ``extra`` keeps keys this version does not know."""

    joints: int
    joint_names: list[str] = field(default_factory=list)
    rate_hz: float | None = None
    source: str = ""
    fingerprint: str = ""
    created: str = field(default_factory=utc_now)
    units: dict[str, str] = field(default_factory=lambda: dict(UNITS))
    extra: dict[str, Any] = field(default_factory=dict)
    truncated: bool = False  # set by read_motion when an unterminated last line was dropped
    # set by read_motion when line 2 has no fingerprint: the file cannot be checked against
    # a trunk (replay should warn)
    fingerprint_missing: bool = False

    def __post_init__(self) -> None:
        if not self.joint_names:
            self.joint_names = joint_names(self.joints)
        if len(self.joint_names) != self.joints:
            raise ValueError(f"{self.joints} joints but {len(self.joint_names)} joint names")

    @classmethod
    def for_trunk(cls, config: Any, source: str, rate_hz: float | None = None,
                  **extra: Any) -> MotionMeta:
        """Metadata for a motion of the trunk ``config`` (a `TrunkConfig`).

        Besides the fingerprint it always records, in ``extra``, the trunk's name (``trunk``)
        and its segment lengths (``segment_lengths_mm``, rounded to 0.001 mm), so that replay
        can say which segment differs on another trunk; ``extra`` keys given here win.
        """
        known = {"trunk": config.name,
                 "segment_lengths_mm": [round(float(v) * 1000, 3) for v in config.lengths_m]}
        return cls(joints=config.n_joints, rate_hz=rate_hz, source=source,
                   fingerprint=config.fingerprint(), extra={**known, **extra})

    def json_line(self) -> str:
        """The file's second line: this header as one JSON object (a string)."""
        d = asdict(self)
        d.pop("truncated")
        d.pop("fingerprint_missing")
        extra = d.pop("extra")
        # the known keys first, then any others (which may not shadow them)
        d.update({k: v for k, v in extra.items() if k not in d})
        return json.dumps(d, allow_nan=False, separators=(", ", ": "))

    @property
    def columns(self) -> list[str]:
        return ["t_s", *angle_columns(self.joint_names)]


class MotionWriter:
    """Write a motion file sample by sample; use as a context manager::

        with MotionWriter("out.csv", meta) as w:
            w.write(t, angles)            # angles (N, 2) rad
            w.write(t2, angles2, phase="food->mouth")

    Each row is flushed as it is written (``fsync=True`` also forces it to the disk).
    """

    def __init__(self, path: str | Path, meta: MotionMeta, *, fsync: bool = False,
                 phase_column: bool = True, gripper_column: bool = False) -> None:
        self.path = Path(path)
        self.meta = meta
        self.fsync = fsync
        self.phase_column = phase_column
        self.gripper_column = gripper_column
        self.rows = 0
        self._last_t: float | None = None
        self._fh: IO[str] | None = None

    def __enter__(self) -> MotionWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def open(self) -> None:
        try:
            mode = self.path.stat().st_mode
        except OSError:
            mode = None  # not there yet (or unreachable: opening it will say why)
        if mode is not None and stat.S_ISDIR(mode):
            raise ConfigError(f"{self.path}: is a directory; give a file name for the motion "
                              f"file")
        if mode is not None and not stat.S_ISREG(mode):
            raise ConfigError(f"{self.path}: is not a regular file (a pipe or a device); give "
                              f"a motion file name on disk")
        try:
            self._fh = self.path.open("w", encoding="utf-8", newline="")
        except OSError as e:
            raise ConfigError(f"{self.path}: cannot write the motion file ({e.strerror})"
                              ) from None
        header = (self.meta.columns + ([GRIPPER_COLUMN] if self.gripper_column else [])
                  + ([PHASE_COLUMN] if self.phase_column else []))
        self._fh.write(f"{MAGIC}\n# {self.meta.json_line()}\n{','.join(header)}\n")
        self._flush()

    def write(self, t: float, angles: np.ndarray, phase: str | None = None,
              gripper: float | None = None) -> None:
        """Append one sample: time ``t`` s, ``angles`` (N, 2) rad, ``gripper`` rad (with a
        gripper column; None there writes an empty cell: the gripper left as it is)."""
        if self._fh is None:
            raise RuntimeError("MotionWriter is not open (use it in a with block)")
        a = np.asarray(angles, dtype=float)
        if a.shape != (self.meta.joints, 2):
            raise ValueError(f"angles must have shape ({self.meta.joints}, 2), got {a.shape}")
        t = float(t)
        if not math.isfinite(t) or not np.all(np.isfinite(a)):
            raise ValueError(f"sample at t={t}: times and angles must be finite")
        stamp = f"{t:.9f}"  # nanoseconds: what is compared is what the reader will see
        if self._last_t is not None and float(stamp) <= self._last_t:
            raise ValueError(f"times must increase: {t} s after {self._last_t} s")
        t = float(stamp)
        cells = [stamp, *(f"{v:.6f}" for v in np.degrees(a).ravel())]
        if self.gripper_column:
            if gripper is not None and not math.isfinite(gripper):
                raise ValueError(f"sample at t={t}: the gripper angle must be finite")
            cells.append("" if gripper is None else f"{math.degrees(gripper):.6f}")
        if self.phase_column:
            name = phase or ""
            if any(c in name for c in ",\n\r\""):
                raise ValueError(f"phase name {name!r} may not contain , \" or line breaks")
            cells.append(name)
        self._fh.write(",".join(cells) + "\n")
        self._flush()
        self._last_t = t
        self.rows += 1

    def write_trajectory(self, traj: Trajectory) -> None:
        grip = traj.gripper if self.gripper_column else None
        for k, (t, a) in enumerate(zip(traj.times, traj.angles, strict=True)):
            self.write(float(t), a, traj.phase_at(float(t)),
                       None if grip is None else float(grip[k]))

    def _flush(self) -> None:
        assert self._fh is not None
        self._fh.flush()
        if self.fsync:
            os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def write_motion(path: str | Path, meta: MotionMeta, traj: Trajectory) -> Path:
    """Write a whole trajectory (phases in the ``phase`` column)."""
    with MotionWriter(path, meta, gripper_column=traj.gripper is not None) as w:
        w.write_trajectory(traj)
    return Path(path)


# ---------------------------------------------------------------------------------------------
# Reading


def _meta_from_json(text: str, fail: Any) -> MotionMeta:
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise fail(2, None, f"the metadata is not valid JSON ({e.msg} at character "
                            f"{e.pos + 3})") from None
    if not isinstance(raw, dict):
        raise fail(2, None, "the metadata must be a JSON object")
    joints = raw.get("joints")
    if isinstance(joints, bool) or not isinstance(joints, int) or joints < 1:
        raise fail(2, None, f"'joints' must be a whole number >= 1, got {joints!r}")
    names = raw.get("joint_names") or joint_names(joints)
    if (not isinstance(names, list) or len(names) != joints
            or not all(isinstance(n, str) and n for n in names)):
        raise fail(2, None, f"'joint_names' must list {joints} names")
    rate = raw.get("rate_hz")
    if rate is not None and (isinstance(rate, bool) or not isinstance(rate, int | float)
                             or not math.isfinite(rate) or rate <= 0):
        raise fail(2, None, f"'rate_hz' must be a number > 0 (samples per second) or null, "
                            f"got {rate!r}")
    known = {"joints", "joint_names", "rate_hz", "source", "fingerprint", "created", "units"}
    fingerprint = raw.get("fingerprint")
    return MotionMeta(
        joints=joints, joint_names=list(names), rate_hz=None if rate is None else float(rate),
        source=str(raw.get("source", "")), fingerprint="" if fingerprint is None
        else str(fingerprint),
        created=str(raw.get("created", "")), units=dict(raw.get("units") or UNITS),
        extra={k: v for k, v in raw.items() if k not in known},
        fingerprint_missing=not fingerprint,
    )


def read_motion(path: str | Path) -> tuple[MotionMeta, Trajectory]:
    """Read and validate a motion file -> (meta, Trajectory in radians).

    Raises `ConfigError` ("file: line L, column C (name): what is wrong") on any defect. A
    UTF-8 BOM and blank lines at the end are accepted (spreadsheets and editors add them); a
    file without a fingerprint is read with ``meta.fingerprint_missing`` set.
    """
    name = str(path)

    def fail(line: int, col: int | None, msg: str, column: str | None = None) -> ConfigError:
        where = f"{name}: line {line}"
        if col is not None:
            where += f", column {col}" + (f" ({column})" if column else "")
        return ConfigError(f"{where}: {msg}")

    # a regular text file only: a pipe or a device would block or never end (BOM removed)
    text = files.read_text(path, "motion file")

    lines = text.split("\n")
    truncated = False
    if lines and not lines[-1].strip():
        lines.pop()  # the file ends with a newline: no partial row
    elif len(lines) > 3:
        lines.pop()  # an unterminated last row: an interrupted write; keep what is complete
        truncated = True
    lines = [ln.rstrip("\r") for ln in lines]
    while len(lines) > 3 and not lines[-1].strip():
        lines.pop()  # blank lines at the end (an editor's, a spreadsheet's): nothing missing

    if not lines or lines[0].strip() != MAGIC:
        first = lines[0][:40] if lines else ""
        raise fail(1, None, f"expected '{MAGIC}', got {first!r} (not a trunkbot motion file)")
    if len(lines) < 2 or not lines[1].startswith("#"):
        raise fail(2, None, "expected '# {...}': the JSON metadata line")
    meta = _meta_from_json(lines[1][1:].strip(), fail)
    meta.truncated = truncated
    if len(lines) < 3:
        raise fail(3, None, "missing the header row (t_s,<joint>_head_deg,...)")
    header = [h.strip() for h in lines[2].split(",")]
    expected = meta.columns
    for k, want in enumerate(expected):
        got = header[k] if k < len(header) else None
        if got != want:
            shown = "nothing" if got is None else repr(got)
            raise fail(3, k + 1, f"expected column '{want}', got {shown} "
                                 f"({meta.joints} joints in the metadata)", want)
    extra_cols = header[len(expected):]
    phase_col = extra_cols.index(PHASE_COLUMN) + len(expected) if PHASE_COLUMN in extra_cols \
        else None
    grip_col = extra_cols.index(GRIPPER_COLUMN) + len(expected) \
        if GRIPPER_COLUMN in extra_cols else None
    grip: list[float] = []

    n_angle = 2 * meta.joints
    times: list[float] = []
    rows: list[list[float]] = []
    phase_names: list[str] = []
    for ln_no, line in enumerate(lines[3:], start=4):
        if not line.strip():
            raise fail(ln_no, None, "empty line (every row needs a sample)")
        cells = line.split(",")
        if len(cells) < len(expected):
            raise fail(ln_no, len(cells) + 1,
                       f"row has {len(cells)} values, the header needs {len(header)}",
                       header[len(cells)] if len(cells) < len(header) else None)
        if len(cells) > len(header):
            raise fail(ln_no, len(header) + 1,
                       f"row has {len(cells)} values, the header has {len(header)} columns")
        values = []
        for c in range(1 + n_angle):
            cell = cells[c].strip()
            try:
                v = float(cell)
            except ValueError:
                raise fail(ln_no, c + 1, f"{cell!r} is not a number", header[c]) from None
            if not math.isfinite(v):
                raise fail(ln_no, c + 1, f"{cell!r} is not a finite number", header[c])
            values.append(v)
        t = values[0]
        if not times and t < 0:
            raise fail(ln_no, 1, f"the first time {cell_repr(t)} s is negative (a motion "
                                 f"starts at t >= 0 s)", "t_s")
        if times and t <= times[-1]:
            raise fail(ln_no, 1, f"time {cell_repr(t)} s does not increase (previous row "
                                 f"{cell_repr(times[-1])} s)", "t_s")
        times.append(t)
        rows.append(values[1:])
        phase_names.append(cells[phase_col].strip() if phase_col is not None
                           and phase_col < len(cells) else "")
        if grip_col is not None:
            cell = cells[grip_col].strip() if grip_col < len(cells) else ""
            try:
                g = float(cell) if cell else math.nan  # empty: left as it is
            except ValueError:
                raise fail(ln_no, grip_col + 1, f"{cell!r} is not a number",
                           GRIPPER_COLUMN) from None
            if math.isinf(g):
                raise fail(ln_no, grip_col + 1, f"{cell!r} is not a finite number",
                           GRIPPER_COLUMN)
            grip.append(g)
    if not rows:
        raise fail(len(lines) + 1, None, "no samples after the header")
    angles = np.radians(np.array(rows)).reshape(len(rows), meta.joints, 2)
    tarr = np.array(times)
    channel = _gripper_channel(tarr, grip) if grip_col is not None else None
    return meta, Trajectory(tarr, angles, phases_from_names(tarr, phase_names), channel)


def _gripper_channel(times: np.ndarray, degrees: list[float]) -> np.ndarray | None:
    """Radians; empty cells between given angles are interpolated, before the first or after
    the last they take that one; a column empty throughout is no channel at all."""
    g = np.array(degrees)
    known = np.isfinite(g)
    if not known.any():
        return None
    return np.radians(np.interp(times, times[known], g[known], left=g[known][0]))


def cell_repr(v: float) -> str:
    return f"{v:g}"
