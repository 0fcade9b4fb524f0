"""What reading users' files costs: the largest motion file the bounds allow, and the refusal of
the bad files issue 11 found (time and peak memory traced by tracemalloc, in one run).

    .venv/bin/python benchmarks/files.py      # writes benchmarks/results/files.md
"""

from __future__ import annotations

import datetime as dt
import os
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe

from trunkbot.behaviors.foods import load_scene
from trunkbot.config import load_config
from trunkbot.errors import TrunkbotError
from trunkbot.motion.motion_file import MotionMeta, MotionWriter, read_motion

OUT = Path(__file__).resolve().parent / "results" / "files.md"


def _call(fn: Callable[[], object]) -> str:
    try:
        fn()
        return "read"
    except TrunkbotError as exc:
        return "refused: " + str(exc).split(": ", 1)[1][:70]


def measure(fn: Callable[[], object]) -> tuple[float, float, str]:
    """(seconds, peak MB, outcome): timed in one call, memory traced in another (tracing
    slows Python down several times)."""
    t0 = time.perf_counter()
    outcome = _call(fn)
    dt_s = time.perf_counter() - t0
    tracemalloc.start()
    _call(fn)
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    return dt_s, peak, outcome


def big_recording(path: Path, seconds: float, joints: int = 20, rate: float = 100.0) -> None:
    rng = np.random.default_rng(0)
    with MotionWriter(path, MotionMeta(joints=joints, rate_hz=rate)) as w:
        for k in range(int(seconds * rate)):
            w.write(k / rate, rng.uniform(-1, 1, (joints, 2)), phase="taught")


def main() -> int:
    d = Path(tempfile.mkdtemp())
    rows: list[tuple[str, float, float, str]] = []
    rec = d / "rec.csv"
    big_recording(rec, 1400.0)  # about 23 minutes at 100 Hz: just under the 64 MiB cap
    size = rec.stat().st_size / 2**20
    rows.append((f"20-joint recording, 1400 s at 100 Hz ({size:.0f} MiB)",
                 *measure(lambda: read_motion(rec))))
    huge = d / "joints.csv"
    huge.write_text('# trunkbot motion v1\n# {"joints": 1000000000}\nt_s\n0\n')
    rows.append(('`"joints": 1000000000`', *measure(lambda: read_motion(huge))))
    slow = d / "slow.csv"
    lines = rec.read_text().splitlines()[:2003]
    slow.write_text("\n".join(lines[:3] + [f"{float(r.split(',', 1)[0]) * 1e6:.6f},"
                                           f"{r.split(',', 1)[1]}" for r in lines[3:]]) + "\n")
    rows.append(("2000 rows, times scaled 10⁶", *measure(lambda: read_motion(slow))))
    bomb = d / "bomb.yaml"
    bomb.write_text("a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 9)))
    rows.append(("YAML alias bomb (10⁹ values expanded)", *measure(lambda: load_scene(bomb))))
    fifo_dir = d / "fifo"
    fifo_dir.mkdir()
    os.mkfifo(fifo_dir / "calib.yaml")
    trunk = fifo_dir / "trunk.yaml"
    trunk.write_text(Path("trunkbot/data/trunk.yaml").read_text() + "\ncalibration: calib.yaml\n")
    rows.append(("calibration that is a FIFO", *measure(lambda: load_config(trunk))))
    rows.append(("the shipped trunk config", *measure(lambda: load_config())))

    when = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    text = ["# Reading files (benchmarks/files.py)\n",
            f"Run {when} on: {describe('pydantic', 'pyyaml')}.\n",
            "Wall time of one call, and the peak memory tracemalloc traced in a second call "
            "(Python allocations, numpy's arrays included); one run, on a machine shared with "
            "other jobs (see the load average). The bounds are in docs/files.md.\n",
            "| input | time (s) | peak memory (MB) | outcome |", "|---|---:|---:|---|"]
    text += [f"| {name} | {t:.3f} | {mb:.1f} | {out} |" for name, t, mb, out in rows]
    OUT.write_text("\n".join(text) + "\n")
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
