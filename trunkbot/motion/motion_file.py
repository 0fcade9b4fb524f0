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
  order; more columns may follow (``phase`` is the one trunkbot writes and reads);
- then one row per sample, times strictly increasing.

`MotionWriter` writes and flushes row by row, so a write that is interrupted (power, Ctrl-C)
leaves every complete row readable; `read_motion` keeps an unterminated last row that is
complete and drops one that was cut short (saying so in ``meta.truncated``). A file is bounded
(`MAX_JOINTS`, `MAX_ROWS`, `MAX_VALUES`, `MAX_DURATION_S`). Every other defect is a
`ConfigError` naming the line and column:
``walk.csv: line 12, column 5 (j1_pitch_deg): 'abc' is not a number``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import stat
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np

from trunkbot import files
from trunkbot.errors import ConfigError
from trunkbot.motion.trajectory import Trajectory, phases_from_names
from trunkbot.schema import motion as schema_motion
from trunkbot.schema._base import validate

MAGIC = "# trunkbot motion v1"
UNITS = {"t": "s", "angles": "deg"}
PHASE_COLUMN = "phase"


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


FSYNC_EVERY_S = 0.5  # a power cut loses at most this much of a recording (and the disk cache)


class MotionWriter:
    """Write a motion file sample by sample; use as a context manager::

        with MotionWriter("out.csv", meta) as w:
            w.write(t, angles)            # angles (N, 2) rad
            w.write(t2, angles2, phase="food->mouth")

    Each row is flushed to the operating system as it is written (a killed process loses
    nothing), and forced to the disk (fsync) at least every ``fsync_every_s`` seconds of wall
    time and on close, so a sudden power cut loses at most that much of a recording, plus
    whatever the disk itself had not stored yet. ``fsync=True`` forces every row.
    """

    def __init__(self, path: str | Path, meta: MotionMeta, *, fsync: bool = False,
                 phase_column: bool = True, fsync_every_s: float = FSYNC_EVERY_S) -> None:
        self.path = Path(path)
        self.meta = meta
        self.fsync = fsync
        self.fsync_every_s = fsync_every_s
        self.fsyncs = 0  # how many times the file was forced to the disk
        self._synced_at = -math.inf
        self.phase_column = phase_column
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
        header = self.meta.columns + ([PHASE_COLUMN] if self.phase_column else [])
        self._fh.write(f"{MAGIC}\n# {self.meta.json_line()}\n{','.join(header)}\n")
        self._flush()

    def write(self, t: float, angles: np.ndarray, phase: str | None = None) -> None:
        """Append one sample: time ``t`` s, ``angles`` (N, 2) rad."""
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
        for t, a in zip(traj.times, traj.angles, strict=True):
            self.write(float(t), a, traj.phase_at(float(t)))

    def _flush(self) -> None:
        assert self._fh is not None
        self._fh.flush()
        now = time.monotonic()
        if self.fsync or now - self._synced_at >= self.fsync_every_s:
            self._sync(now)

    def _sync(self, now: float) -> None:
        assert self._fh is not None
        # a file system without fsync (some FUSE mounts): flushed is all it gets
        with contextlib.suppress(OSError):
            os.fsync(self._fh.fileno())
        self._synced_at = now
        self.fsyncs += 1

    def close(self) -> None:
        if self._fh is not None:
            try:
                self._fh.flush()
                self._sync(time.monotonic())
            finally:
                self._fh.close()
                self._fh = None


def write_motion(path: str | Path, meta: MotionMeta, traj: Trajectory) -> Path:
    """Write a whole trajectory (phases in the ``phase`` column)."""
    with MotionWriter(path, meta) as w:
        w.write_trajectory(traj)
    return Path(path)


# ---------------------------------------------------------------------------------------------
# Reading


# Bounds on what a motion file may ask for, checked before anything is allocated or played.
MAX_JOINTS = schema_motion.MAX_JOINTS  # as in a trunk config
MAX_DURATION_S = 3600.0  # one hour: a feed takes ~20 s; a longer recording is split
MAX_ROWS = 1_000_000  # 2.8 h at 100 Hz: beyond MAX_DURATION_S at any sensible rate
MAX_VALUES = 16_000_000  # rows x (1 + 2N) numbers: 128 MB as float64
MAX_META_CHARS = 64 * 1024  # line 2: a few hundred characters in practice

# Columns after the angles that trunkbot reads, by name: "text" columns are kept as strings,
# "number" columns must hold finite numbers (add one here and in `_trajectory`). Other columns
# may follow and are ignored.
EXTRA_COLUMNS: dict[str, str] = {PHASE_COLUMN: "text"}


def _meta_from_json(text: str, fail: Any, source: str) -> MotionMeta:
    if len(text) > MAX_META_CHARS:
        raise fail(2, None, f"the metadata is {len(text)} characters long (at most "
                            f"{MAX_META_CHARS})")
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise fail(2, None, f"the metadata is not valid JSON ({e.msg} at character "
                            f"{e.pos + 3})") from None
    except (ValueError, RecursionError):  # an integer of 5000 digits, [[[[...]]]]
        raise fail(2, None, "the metadata is not a JSON object trunkbot can read") from None
    doc = validate(schema_motion.MotionMetaLine, raw, f"{source}: line 2", "motion metadata "
                   "line (a JSON object)")
    known = set(schema_motion.MotionMetaLine.model_fields)
    return MotionMeta(
        joints=doc.joints, joint_names=list(doc.joint_names or joint_names(doc.joints)),
        rate_hz=doc.rate_hz, source=doc.source, fingerprint=doc.fingerprint or "",
        created=doc.created, units={**UNITS, **(doc.units or {})},
        extra={k: v for k, v in raw.items() if k not in known},
        fingerprint_missing=not doc.fingerprint,
    )


def _decimals(cell: str) -> int:
    return len(cell) - cell.index(".") - 1 if "." in cell else 0


def read_motion(path: str | Path) -> tuple[MotionMeta, Trajectory]:
    """Read and validate a motion file -> (meta, Trajectory in radians).

    Raises `ConfigError` ("file: line L, column C (name): what is wrong") on any defect, and on
    a file beyond the bounds above (joints, rows, values, duration) before allocating for it.
    A UTF-8 BOM and blank lines at the end are accepted (spreadsheets and editors add them); a
    file without a fingerprint is read with ``meta.fingerprint_missing`` set. A last row
    without a final newline is kept when it is complete; one cut short by an interrupted
    write (too few values, a value that is not a number, or a last number with fewer decimals
    than the row before has) is dropped and ``meta.truncated`` is set.
    """
    name = str(path)

    def fail(line: int, col: int | None, msg: str, column: str | None = None) -> ConfigError:
        where = f"{name}: line {line}"
        if col is not None:
            where += f", column {col}" + (f" ({column})" if column else "")
        return ConfigError(f"{where}: {msg}")

    # a regular text file only: a pipe or a device would block or never end (BOM removed)
    text = files.read_text(path, "motion file")
    if text.count("\n") > MAX_ROWS + 3:
        raise fail(MAX_ROWS + 4, None, f"more than {MAX_ROWS} rows; split the motion")

    lines = text.split("\n")
    del text
    unterminated: str | None = None
    if lines and not lines[-1].strip():
        lines.pop()  # the file ends with a newline: no partial row
    elif len(lines) > 3:
        unterminated = lines.pop().rstrip("\r")  # complete, or an interrupted write
    lines = [ln.rstrip("\r") for ln in lines]
    while unterminated is None and len(lines) > 3 and not lines[-1].strip():
        lines.pop()  # blank lines at the end (an editor's, a spreadsheet's): nothing missing

    if not lines or lines[0].strip() != MAGIC:
        first = lines[0][:40] if lines else ""
        raise fail(1, None, f"expected '{MAGIC}', got {first!r} (not a trunkbot motion file)")
    if len(lines) < 2 or not lines[1].startswith("#"):
        raise fail(2, None, "expected '# {...}': the JSON metadata line")
    meta = _meta_from_json(lines[1][1:].strip(), fail, name)
    if len(lines) < 3:
        raise fail(3, None, "missing the header row (t_s,<joint>_head_deg,...)")
    header = [h.strip() for h in lines[2].split(",")]
    expected = meta.columns
    for k, want in enumerate(expected):
        got = header[k] if k < len(header) else None
        if got != want:
            shown = "nothing" if got is None else repr(got)[:60]
            raise fail(3, k + 1, f"expected column '{want}', got {shown} "
                                 f"({meta.joints} joints in the metadata)", want)
    extras = {h: k for k, h in enumerate(header) if k >= len(expected) and h in EXTRA_COLUMNS}
    width = len(expected)
    n_rows = len(lines) - 3 + (unterminated is not None)
    if n_rows * width > MAX_VALUES:
        raise fail(4, None, f"{n_rows} rows of {width} values is more than {MAX_VALUES} "
                            f"values; split the motion")

    values = np.empty((max(n_rows, 1), width))
    texts: dict[str, list[str]] = {h: [] for h, k in extras.items()
                                   if EXTRA_COLUMNS[h] == "text"}
    numbers: dict[str, list[float]] = {h: [] for h, k in extras.items()
                                       if EXTRA_COLUMNS[h] == "number"}

    def number(cell: str, ln_no: int, c: int) -> float:
        try:
            v = float(cell)
        except ValueError:
            raise fail(ln_no, c + 1, f"{cell[:40]!r} is not a number", header[c]) from None
        if not math.isfinite(v):
            raise fail(ln_no, c + 1, f"{cell!r} is not a finite number", header[c])
        return v

    def parse(row: int, ln_no: int, line: str) -> None:
        if not line.strip():
            raise fail(ln_no, None, "empty line (every row needs a sample)")
        cells = line.split(",")
        if len(cells) < width:
            raise fail(ln_no, len(cells) + 1,
                       f"row has {len(cells)} values, the header needs {len(header)}",
                       header[len(cells)] if len(cells) < len(header) else None)
        if len(cells) > len(header):
            raise fail(ln_no, len(header) + 1,
                       f"row has {len(cells)} values, the header has {len(header)} columns")
        out = values[row]
        for c in range(width):
            out[c] = number(cells[c].strip(), ln_no, c)
        t = out[0]
        if row == 0 and t < 0:
            raise fail(ln_no, 1, f"the first time {cell_repr(t)} s is negative (a motion "
                                 f"starts at t >= 0 s)", "t_s")
        if row > 0 and t <= values[row - 1, 0]:
            raise fail(ln_no, 1, f"time {cell_repr(t)} s does not increase (previous row "
                                 f"{cell_repr(values[row - 1, 0])} s)", "t_s")
        if t > MAX_DURATION_S:
            raise fail(ln_no, 1, f"time {cell_repr(t)} s: a motion lasts at most "
                                 f"{MAX_DURATION_S:g} s (are the times in seconds?)", "t_s")
        for h, k in extras.items():
            cell = cells[k].strip() if k < len(cells) else ""
            if h in texts:
                texts[h].append(cell)
            else:
                numbers[h].append(number(cell, ln_no, k) if cell else math.nan)

    rows = 0
    for ln_no, line in enumerate(lines[3:], start=4):
        parse(rows, ln_no, line)
        rows += 1
    if unterminated is not None:
        if _complete(unterminated, lines[-1] if rows else None, len(header), width):
            parse(rows, len(lines) + 1, unterminated)
            rows += 1
        else:
            meta.truncated = True
    for column in (*texts.values(), *numbers.values()):
        del column[rows:]  # a dropped last row's cells
    if not rows:
        why = " (the last line, without a newline, is cut short)" if meta.truncated else ""
        raise fail(len(lines) + 1, None, f"no samples after the header{why}")
    tarr = values[:rows, 0].copy()
    angles = np.radians(values[:rows, 1:]).reshape(rows, meta.joints, 2)
    return meta, _trajectory(tarr, angles, texts, numbers)


def _complete(line: str, previous: str | None, n_header: int, width: int) -> bool:
    """Is an unterminated last row whole? It has a value for every column, and when it ends
    in a number that number has as many decimals as the row before's (a writer writes a fixed
    number of decimals; a cut keeps fewer)."""
    cells = line.split(",")
    if len(cells) < width or len(cells) < n_header:
        return False
    if previous is None or len(cells) > width:
        return True  # a text column last (phase): a cut there loses at most part of a name
    prev = previous.split(",")
    return len(prev) != len(cells) or _decimals(cells[-1].strip()) >= _decimals(
        prev[-1].strip())


def _trajectory(times: np.ndarray, angles: np.ndarray, texts: dict[str, list[str]],
                numbers: dict[str, list[float]]) -> Trajectory:
    """The Trajectory from the parsed columns (the place to map a new extra column)."""
    names = texts.get(PHASE_COLUMN, [""] * times.size)
    return Trajectory(times, angles, phases_from_names(times, names))


def cell_repr(v: float) -> str:
    return f"{v:g}"
