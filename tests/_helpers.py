"""Helpers for tests (imported as ``from _helpers import …``; pytest puts tests/ on the path)."""

from __future__ import annotations

import contextlib
import io
import signal
from collections.abc import Callable, Iterator
from pathlib import Path


@contextlib.contextmanager
def deadline(seconds: int = 5) -> Iterator[None]:
    """Fail (instead of hanging the suite) when the body blocks, e.g. opening a FIFO."""

    def expired(*_: object) -> None:
        raise TimeoutError(f"still blocked after {seconds} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


class ScriptedPerson(io.StringIO):
    """stdin of a person at the trunk: before answering each prompt, do what they would do."""

    def __init__(self, *steps: tuple[Callable[[], None] | None, str]) -> None:
        super().__init__()
        self.steps = list(steps)

    def readline(self, size: int | None = -1) -> str:  # type: ignore[override]
        if not self.steps:
            return ""
        action, answer = self.steps.pop(0)
        if action is not None:
            action()
        return answer + "\n"


SEGMENT_KG, LENGTH_M = 0.6, 0.20  # one_joint's segment: heavy enough to load an XM430


def one_joint(tmp_path: Path, tilt_deg: float, mass_kg: float = SEGMENT_KG,
              model: str = "XM430-W350", extra: str = "") -> Path:
    """A trunk config of one segment (ids 1 head, 2 pitch) whose straight pose points
    ``tilt_deg`` from straight down; ``extra`` is appended YAML (e.g. a ``gains:`` section)."""
    p = tmp_path / f"one-{tilt_deg:g}-{mass_kg:g}-{model}-{abs(hash(extra))}.yaml"
    p.write_text(f"""name: one-joint
geometry:
  segments: [{{length_m: {LENGTH_M}, radius_m: 0.03}}]
  tip_radius_m: 0.02
base: {{position_m: [0, 0, 0], tilt_deg: {tilt_deg}}}
mouth_m: [-0.05, 0, -0.2]
joints: {{default_limits: {{head_deg: [-90, 90], pitch_deg: [-90, 90]}}}}
servos:
  - {{joint: 0, role: head, id: 1, model: {model}}}
  - {{joint: 0, role: pitch, id: 2, model: {model}}}
mass: {{segments_kg: [{mass_kg}]}}
bus: {{baud: 1000000}}
{extra}
""")
    return p
