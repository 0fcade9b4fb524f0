"""`python benchmarks/feeding.py --quick` runs from a clean checkout and writes its report:
the benchmark a user is told to run keeps working (its figures are not asserted: speed and
coverage goals live in benchmarks/results/, not in tests)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.timeout(240)
def test_feeding_benchmark_quick_writes_its_report(tmp_path: Path) -> None:
    out = tmp_path / "feeding.md"
    run = subprocess.run([sys.executable, "benchmarks/feeding.py", "--quick", "--workers", "1",
                          "--out", str(out)], cwd=REPO, capture_output=True, text=True,
                         timeout=230)
    assert run.returncode == 0, run.stderr[-2000:]
    text = out.read_text()
    assert "| current | thesis | 3 |" in text  # the summary row: 3 placements planned or not
    assert "Agreement of the planner with the independent solver" in text
    assert "## The grasp-pose solver" in text
