"""The tip gripper's pads against the scene and the trunk, from docs/building.md (not from
trunkbot's code).

In the last segment's frame, from the tip P_N: two plates as wide as the tip (x within ±w_N),
4 mm thick, reaching 1.5 w_N beyond P_N (z from 0 to 1.5 w_N), their inner faces opening_m/2
either side of the axis when open and touching when closed. At any opening they lie in the box
|x| <= w_N, |y| <= opening_m/2 + 4 mm, 0 <= z <= 1.5 w_N. That box's surface is sampled by a
grid at most `PAD_GRID_M` apart, its corners and edges included (`pad_points`), and distances
are measured from those points: against a plane exactly, against a sphere of radius r
overstating a distance d by at most about PAD_GRID_M² / (4 (r + d)) (< 0.3 mm here). Where the
box's bounding sphere is more than `PAD_EXACT_WITHIN_M` from something, that lower bound is the
gap (nothing there comes near the clearance).

The flesh the pads may not touch is the flesh more than 1.5 (r_s + w_N) of trunk behind the tip
(the rule of the flesh's own pairs, with the tip's radius).
"""

from __future__ import annotations

import math

import numpy as np

from .collision import SELF_ARC_FACTOR, Flesh, Scene, table_distance
from .spec import TrunkSpec

PAD_REACH_TIP_RADII = 1.5  # docs/building.md: the pads reach 1.5 tip radii beyond P_N
PAD_THICKNESS_M = 0.004
PAD_GRID_M = 0.004
PAD_EXACT_WITHIN_M = 0.05


def pad_points(spec: TrunkSpec) -> np.ndarray:
    """(G, 3) points on the surface of the box the pads stay within, in the last segment's
    frame from P_N (empty: no gripper)."""
    if spec.gripper_opening_m is None:
        return np.zeros((0, 3))
    w = float(spec.radii[-1])
    lo = np.array([-w, -(spec.gripper_opening_m / 2 + PAD_THICKNESS_M), 0.0])
    hi = np.array([w, spec.gripper_opening_m / 2 + PAD_THICKNESS_M, PAD_REACH_TIP_RADII * w])
    axes = [np.linspace(lo[j], hi[j], max(2, math.ceil((hi[j] - lo[j]) / PAD_GRID_M) + 1))
            for j in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    on_face = np.any(np.isclose(grid, lo) | np.isclose(grid, hi), axis=1)
    return grid[on_face]


def pad_far_samples(spec: TrunkSpec, fl: Flesh) -> np.ndarray:
    """The flesh samples the pads may not touch: those more than 1.5 (r_s + w_N) of trunk
    behind the tip (the rule of the flesh's own pairs, with the tip's radius)."""
    return np.flatnonzero(fl.arc[-1] - fl.arc > SELF_ARC_FACTOR * (fl.radius + spec.radii[-1]))


def pad_gaps(spec: TrunkSpec, fl: Flesh, scene: Scene, frames: np.ndarray, pts: np.ndarray,
             c: np.ndarray, food: bool = False) -> dict[str, np.ndarray]:
    """The pads' gap (K,) m to the table, the other items, the head and the far flesh (with
    ``food``, to the food too), for K poses: last frames (K, 3, 3), points (K, N+1, 3) and
    flesh sample centres (K, S, 3). Empty without a gripper."""
    local = pad_points(spec)
    if local.size == 0:
        return {}
    centre_l = (local.min(axis=0) + local.max(axis=0)) / 2
    reach = float(np.linalg.norm(local - centre_l, axis=1).max())  # the box's bounding sphere
    centre = pts[:, -1] + frames @ centre_l  # (K, 3)

    def grid(rows: np.ndarray) -> np.ndarray:  # the surface points of poses ``rows`` (R, G, 3)
        return pts[rows, -1, None, :] + np.einsum("kij,gj->kgi", frames[rows], local)

    def gap_to(bound: np.ndarray, exact) -> np.ndarray:
        """``bound`` (K,) a lower bound from the bounding sphere; where it is under
        PAD_EXACT_WITHIN_M the exact gap over the surface points (``exact(rows, points)``)."""
        out = bound.copy()
        rows = np.flatnonzero(bound < PAD_EXACT_WITHIN_M)
        if rows.size:
            out[rows] = exact(rows, grid(rows))
        return out

    out = {"table": gap_to(
        table_distance(centre, scene.table_top, scene.table_edge) - reach,
        lambda rows, g: table_distance(g, scene.table_top, scene.table_edge).min(axis=1))}
    spheres = [("items", np.asarray(p), rr) for p, rr in scene.others]
    if food:
        spheres.append(("food", np.asarray(scene.food), scene.food_radius))
    spheres += [("head", p, rr) for p, rr in zip(spec.head_centres, spec.head_radii,
                                                   strict=True)]
    for name, p, rr in spheres:
        gap = gap_to(np.linalg.norm(centre - p, axis=-1) - reach - rr,
                     lambda rows, g, p=p, rr=rr: (np.linalg.norm(g - p, axis=-1) - rr).min(1))
        out[name] = np.minimum(out[name], gap) if name in out else gap
    far = pad_far_samples(spec, fl)
    gaps = [gap_to(np.linalg.norm(centre - c[:, s], axis=-1) - reach - fl.radius[s],
                   lambda rows, g, s=s: (np.linalg.norm(g - c[rows, s, None, :], axis=-1)
                                         ).min(axis=1) - fl.radius[s]) for s in far]
    if gaps:
        out["self"] = np.min(gaps, axis=0)
    return out
