"""Servo ticks <-> joint angles for one servo: trunkbot's convention, in one place.

A servo with ``direction`` (±1) and calibration ``offset_ticks`` reads::

    angle_rad = direction * (ticks - CENTER_TICK - offset_ticks) * RAD_PER_TICK
    ticks     = CENTER_TICK + offset_ticks + direction * angle_rad * TICKS_PER_RAD

with ``CENTER_TICK`` 2048 and 4096 ticks a turn (the control table's figures). The functions
take floats or numpy arrays (broadcast element-wise); ``JointMap`` applies them to a whole
chain, ``load_config`` to narrow the joint limits to each servo's own tick range.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np

from trunkbot.hardware.control_table import CENTER_TICK, TICKS_PER_TURN

RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_TURN
TICKS_PER_RAD = TICKS_PER_TURN / (2.0 * math.pi)
MAX_TICK = TICKS_PER_TURN - 1  # the highest position a servo's Min/Max Position Limit allows

Num = TypeVar("Num", float, np.ndarray)


def ticks_to_angle(direction: Num, offset_ticks: Num, ticks: Num) -> Num:
    """The joint angle (rad) at which a servo reads ``ticks``."""
    return direction * (ticks - CENTER_TICK - offset_ticks) * RAD_PER_TICK


def angle_to_ticks(direction: Num, offset_ticks: Num, angle_rad: Num) -> Num:
    """The (unrounded) ticks a servo reads at the joint angle ``angle_rad``."""
    return CENTER_TICK + offset_ticks + direction * angle_rad * TICKS_PER_RAD
