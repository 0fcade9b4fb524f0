"""The trunk's flesh as tapered capsules, and its clearance to a table, spheres and itself.

Each segment P_i -> P_(i+1) is a capsule whose radius runs linearly from w_i to w_(i+1). It is
sampled by spheres no farther apart than a third of the smaller radius, so the sampled
surface dips at most 1.4 % of the radius (< 1 mm) below the true capsule between samples.
Sample s of segment i sits at fraction t = (s - i K) / K along it; sample i K is P_i itself.

A table is the slab ``x >= edge, z <= top`` (edge None: a floor filling z <= top).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .spec import TrunkSpec

SELF_ARC_FACTOR = 1.5


@dataclass(frozen=True)
class Flesh:
    """Sample spheres along the trunk: K per segment, plus the tip."""

    k: int  # samples per segment
    seg: np.ndarray  # (S,) segment index of each sample (the tip: N)
    frac: np.ndarray  # (S,) fraction along its segment
    radius: np.ndarray  # (S,) m
    arc: np.ndarray  # (S,) m, arc length from P0
    self_pairs: np.ndarray  # (M, 2) sample pairs that may not touch (far apart along the trunk)

    def centres(self, pts: np.ndarray) -> np.ndarray:
        """(..., N+1, 3) points -> (..., S, 3) sample centres."""
        n = pts.shape[-2] - 1
        i = np.minimum(self.seg, n - 1)
        t = np.where(self.seg >= n, 1.0, self.frac)[:, None]
        return pts[..., i, :] * (1 - t) + pts[..., i + 1, :] * t

    def first_sample_of_point(self, point: int) -> int:
        return point * self.k


def flesh(spec: TrunkSpec, self_arc_factor: float | None = None) -> Flesh:
    w, ll = spec.radii, spec.lengths
    n = spec.n
    k = max(1, max(math.ceil(3 * ll[i] / min(w[i], w[i + 1])) for i in range(n)))
    seg = np.repeat(np.arange(n), k)
    frac = np.tile(np.arange(k) / k, n)
    seg = np.append(seg, n)
    frac = np.append(frac, 0.0)
    i = np.minimum(seg, n - 1)
    f = np.where(seg >= n, 1.0, frac)
    radius = w[i] * (1 - f) + w[i + 1] * f
    cum = np.concatenate([[0.0], np.cumsum(ll)])
    arc = cum[i] + f * ll[i]
    # Two samples are "non-adjacent" flesh when more than 1.5 times their radii of trunk lie
    # between them: nearer ones are the flesh on the inside of a bend, which squeezes (on a
    # thick, short-segmented trunk they overlap even when it is nearly straight); farther
    # ones can meet only where the trunk folds back on itself, and that is a collision.
    factor = SELF_ARC_FACTOR if self_arc_factor is None else self_arc_factor
    a, b = np.triu_indices(seg.size, 1)
    keep = (arc[b] - arc[a]) > factor * (radius[a] + radius[b])
    return Flesh(k, seg, frac, radius, arc, np.stack([a[keep], b[keep]], 1))


def table_distance(c: np.ndarray, top: float, edge: float | None) -> np.ndarray:
    """Signed distance (...,) m from points (..., 3) to the table slab (< 0 inside)."""
    dz = c[..., 2] - top
    if edge is None:
        return dz
    dx = edge - c[..., 0]
    outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dz, 0.0))
    inside = (dx <= 0) & (dz <= 0)
    return np.where(inside, -np.minimum(-dx, -dz), outside)


def sphere_gap(c: np.ndarray, r: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    return np.linalg.norm(c - centre, axis=-1) - r - radius


def self_gaps(fl: Flesh, c: np.ndarray) -> np.ndarray:
    """(..., M) the gap (m) between the flesh of each non-adjacent sample pair."""
    a, b = fl.self_pairs[:, 0], fl.self_pairs[:, 1]
    return np.linalg.norm(c[..., a, :] - c[..., b, :], axis=-1) - fl.radius[a] - fl.radius[b]


def self_gap(fl: Flesh, c: np.ndarray) -> np.ndarray:
    """(...,) the smallest gap (m) between non-adjacent flesh samples (inf: no pairs)."""
    if fl.self_pairs.size == 0:
        return np.full(c.shape[:-2], np.inf)
    return self_gaps(fl, c).min(axis=-1)


@dataclass(frozen=True)
class Scene:
    """What the trunk must keep clear of: a table, items (spheres), the target food."""

    table_top: float
    table_edge: float | None
    food: np.ndarray  # (3,) m, the item being eaten
    food_radius: float
    others: tuple[tuple[np.ndarray, float], ...] = field(default_factory=tuple)


def env_gap(spec: TrunkSpec, fl: Flesh, scene: Scene, c: np.ndarray) -> dict[str, np.ndarray]:
    """Per obstacle: the gap (..., S) m of every flesh sample (table, other items, head)."""
    r = fl.radius
    out = {"table": table_distance(c, scene.table_top, scene.table_edge) - r}
    if scene.others:
        out["items"] = np.min([sphere_gap(c, r, np.asarray(p), rr) for p, rr in scene.others],
                              axis=0)
    if spec.head_radii.size:
        out["head"] = np.min([sphere_gap(c, r, p, rr) for p, rr in
                              zip(spec.head_centres, spec.head_radii, strict=True)], axis=0)
    return out


def wrap_points(n: int) -> tuple[int, int, int]:
    """The thesis's wrapping points P14, P17, P20 of 20, as the same fractions of N."""
    k1 = max(1, min(n - 2, round(14 * n / 20)))
    k2 = max(k1 + 1, min(n - 1, round(17 * n / 20)))
    return k1, k2, n


def contact_from(n: int, grasp: str) -> int:
    """The last point that must keep clear of the food it grasps; the flesh beyond it may
    touch it (pinch: only the last segment and the tip; wrap: from the segment that leads
    to the first wrapping point on)."""
    return n - 1 if grasp == "pinch" else wrap_points(n)[0] - 1
