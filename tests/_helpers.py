"""Helpers for tests (imported as ``from _helpers import …``; pytest puts tests/ on the path)."""

from __future__ import annotations

import contextlib
import io
import signal
from collections.abc import Callable, Iterator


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
