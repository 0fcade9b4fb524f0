"""The key frames of a PNG are the moments that matter: the ends of the motion's phases."""

from __future__ import annotations

import numpy as np

from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.viz.execution import key_times


def test_key_frames_are_the_phase_ends_then_the_longest_gaps_split():
    phases = (Phase("ease-in", 0.0, 1.5), Phase("rest->food", 1.5, 6.0),
              Phase("food->mouth", 6.0, 9.0), Phase("mouth->rest", 9.0, 12.0))
    traj = Trajectory(np.linspace(0.0, 12.0, 121), np.zeros((121, 3, 2)), phases)
    keys = key_times(traj)
    assert keys[0] == 0.0 and keys[-1] == 12.0
    assert {1.5, 6.0, 9.0} <= set(keys)  # the ease-in done, the grasp, the food in the mouth
    assert len(keys) == 6 and keys == sorted(keys)
    assert 3.75 in keys  # the longest stretch (1.5 .. 6.0) is split first


def test_a_motion_with_many_phases_shows_every_phase_end():
    phases = tuple(Phase(f"p{k}", float(k), float(k + 1)) for k in range(8))
    traj = Trajectory(np.linspace(0.0, 8.0, 81), np.zeros((81, 2, 2)), phases)
    assert key_times(traj) == [float(k) for k in range(9)]
