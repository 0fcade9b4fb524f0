"""The plant interface of an emulated servo: what moves its horn instead of the ideal loop.

`trunkbot.sim.servo.EmulatedServo.plant` is None (the horn follows the profile exactly) or an
object like `trunkbot.sim.physics.PhysicsWorld`: the servo keeps its control table and profile
generator, and the plant turns the profile into motion and owns the Present* registers.
"""

from __future__ import annotations

from typing import Protocol


class Plant(Protocol):
    # True: it also steps when a servo's motion is merely updated (real time); False: only
    # before reads and after writes (virtual time, where packets are the only clock)
    follows_clock: bool

    def sync(self, now: float, force: bool = False) -> None:
        """Bring the plant up to ``now`` (``force``: before a read, however small the lag)."""

    def write_present(self, servo) -> None:
        """Write ``servo``'s Present* registers (after syncing up to the servo's time)."""
