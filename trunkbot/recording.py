"""Teach by hand: torque off, present positions sampled at a fixed rate into a motion file.

Every sample is written and flushed as soon as it is read, so an interrupted recording (Ctrl-C,
a lost bus, a killed process) keeps every complete sample. Ctrl-C ends a recording cleanly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from trunkbot.config import GripperConfig
from trunkbot.controller import LoopClock, StopRequest
from trunkbot.errors import BusError
from trunkbot.gripper import to_deg
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.joint_map import JointMap
from trunkbot.motion.motion_file import MotionWriter

GRIPPER_EVERY = 5  # samples between reads of the gripper (one more round trip each)


@dataclass
class RecordingReport:
    samples: int
    duration_s: float
    stopped: str | None  # None when it ran to --duration; else why it ended
    missed: int  # samples that came later than their slot
    # the first sample beyond its limits, per joint axis: replay refuses the file there
    beyond_limits: list[str] = field(default_factory=list)


def record_by_hand(bus: DynamixelBus, joint_map: JointMap, clock: LoopClock, writer: MotionWriter,
                   *, rate_hz: float, duration_s: float | None, stop: StopRequest,
                   on_sample: Callable[[int, float], None] | None = None,
                   limits_rad: np.ndarray | None = None,
                   gripper: GripperConfig | None = None) -> RecordingReport:
    """Torque off, then one sample per ``1 / rate_hz`` until ``duration_s`` or ``stop``.

    ``limits_rad`` (N, 2, 2): what replay will accept (the config's); a sample beyond them is
    kept as taught and reported once per joint axis in ``beyond_limits``. With ``gripper`` its
    torque is off too and its angle goes into the writer's gripper column.
    """
    bus.torque_off()
    if gripper is not None:
        bus.add_servo(gripper.id, gripper.model, "the gripper")
        bus.write_register(gripper.id, "Torque Enable", 0)
    dt = 1.0 / rate_hz
    t0 = clock.now()
    k = missed = slot = 0
    why: str | None = None
    lim = joint_map.limits_rad if limits_rad is None else np.asarray(limits_rad)
    seen: set[tuple[int, int]] = set()
    first = last = 0.0
    beyond: list[str] = []
    while True:
        t = clock.now() - t0
        if duration_s is not None and t > duration_s + 1e-9:
            break
        if stop.is_set():
            why = stop.reason or "stopped"
            break
        try:
            angles = joint_map.to_angles(bus.read_present())
            # stamped when the trunk was read: a loop that falls behind must not squeeze the
            # motion (the gripper's read after it must not shift the trunk's time either)
            stamp = clock.now() - t0
            grip = None  # an empty cell: the reader interpolates between the ones read
            if gripper is not None and k % GRIPPER_EVERY == 0:
                grip = math.radians(to_deg(bus.read_register(gripper.id, "Present Position")))
        except BusError as exc:
            why = f"{exc} (the {k} samples so far are kept)"
            break
        writer.write(stamp, angles, gripper=grip)
        first = stamp if k == 0 else first
        last = stamp
        for j, axis in zip(*np.nonzero((angles < lim[..., 0]) | (angles > lim[..., 1])),
                           strict=True):
            if (int(j), int(axis)) not in seen:  # kept as taught, and said once
                seen.add((int(j), int(axis)))
                a, (lo, hi) = angles[j, axis], lim[j, axis]
                beyond.append(f"joint {j} {('head', 'pitch')[axis]} at {math.degrees(a):.1f}° "
                              f"(t={stamp:.2f} s), beyond its limits {math.degrees(lo):.1f}.."
                              f"{math.degrees(hi):.1f}°: replay will refuse the file there")
        k += 1
        slot += 1
        if on_sample is not None:
            on_sample(k, stamp)
        now = clock.now()
        if t0 + slot * dt <= now:
            # behind: wait for the next slot instead of reading again at once; samples much
            # closer together than the rate make one tick's step look like a jump to replay
            missed += 1
            slot = math.floor((now - t0) / dt) + 1
        clock.sleep(t0 + slot * dt - now)
    return RecordingReport(samples=k, duration_s=last - first if k else 0.0, stopped=why,
                           missed=missed,
                           beyond_limits=beyond)
