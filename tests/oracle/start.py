"""Can a feed start at all? The resting trunk against the scene.

Every feed starts at rest (``spec.rest``). When the resting trunk already breaks the
clearance — the `--at` convention puts the food's table edge 3 cm in front of the food, so for
food near the root the table reaches under the resting trunk — the first sample of every
motion breaks it, and no plan can pass `motion.check`. Such a placement is impossible for the
scene itself, whether or not a grasp pose exists there; the benchmark counts it apart.
"""

from __future__ import annotations

import numpy as np

from . import collision as co
from . import pads as pd
from .kinematics import frames_points
from .spec import TrunkSpec


def rest_why_not(spec: TrunkSpec, scene: co.Scene) -> str:
    """'' when the resting trunk (its gripper's pads too, `pads`) is ``clearance_m`` clear of
    the table, the items, the head, the food and itself; else what it is not clear of, and by
    how much."""
    fl = co.flesh(spec)
    frames, pts = frames_points(spec, np.asarray(spec.rest, float)[None])
    c = fl.centres(pts)
    need = spec.clearance_m - 1e-6
    gaps = dict(co.env_gap(spec, fl, scene, c))
    gaps["food"] = co.sphere_gap(c, fl.radius, scene.food, scene.food_radius)
    gaps["self"] = co.self_gap(fl, c)[..., None]
    for name, gap in pd.pad_gaps(spec, fl, scene, frames[:, -1], pts, c, food=True).items():
        gaps[f"{name} (the gripper's pads)"] = gap
    for name, gap in gaps.items():
        worst = float(np.min(gap))
        if worst < need:
            return (f"the resting trunk {-worst * 1000:.0f} mm into the {name}" if worst < 0
                    else f"the resting trunk {worst * 1000:.1f} mm from the {name} "
                         f"({spec.clearance_m * 1000:.0f} mm needed)")
    return ""
