"""The trunk's flesh as sample spheres: where they lie along the trunk, their radii, and the
pairs of them that may not touch (the trunk folding back onto itself).

The flesh is a tapered capsule along every segment P_i -> P_(i+1), its radius running from w_i
to w_(i+1) (THESIS.md §3), sampled by spheres: P_i itself and, between, as many as keep the
sampled surface within about 1 % of the radius of the capsule's (`sampling_dip`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.model import TrunkModel

SELF_ARC = 1.5  # samples more than this many (r_a + r_b) apart along the trunk may not touch
SAMPLE_SPACING = 0.5  # flesh samples at most this many times the smaller radius apart
PAIR_SLACK = 0.5  # of each sample's half spacing: pairs this far inside SELF_ARC still count


@dataclass(frozen=True)
class Flesh:
    """Sample spheres of the trunk's flesh: ``seg`` (S,) the segment of each (N: the tip),
    ``frac`` (S,) how far along it, ``radius`` (S,) m, ``arc`` (S,) m from P0, ``mix``
    (S, N+1): sample centres = mix @ points; ``pairs`` (P, 2) samples that may not touch;
    ``dip`` (S,) m: how far the capsule's surface can reach beyond the union of the sample
    spheres near each sample (`sampling_dip`), added to every requirement so that a sampled
    margin >= 0 holds for the whole capsule."""

    seg: np.ndarray
    frac: np.ndarray
    radius: np.ndarray
    arc: np.ndarray
    mix: np.ndarray
    pairs: np.ndarray
    dip: np.ndarray

    def first_of(self, point: int) -> int:
        """The index of the sample at P_point."""
        return int(np.flatnonzero((self.seg == point) & (self.frac == 0.0))[0])

    def name(self, s: int) -> str:
        i, f = int(self.seg[s]), float(self.frac[s])
        return f"P{i}" if f == 0.0 else f"the flesh between P{i} and P{i + 1}"


def sampling_dip(r0: float, r1: float, h: float) -> float:
    """How far (m) the tapered capsule between two sample spheres of radii r0, r1 whose
    centres are h apart reaches beyond the two spheres: at axial offset u from the first
    centre its radius is r0 + (r1 − r0) u / h, and the nearer sphere covers
    sqrt(r² − d²) of it there (evaluated finely, the largest shortfall)."""
    u = np.linspace(0.0, h, 65)
    r = r0 + (r1 - r0) * u / h
    cover = np.maximum(np.sqrt(np.maximum(r0 * r0 - u * u, 0.0)),
                       np.sqrt(np.maximum(r1 * r1 - (h - u) ** 2, 0.0)))
    return float(max(0.0, (r - cover).max()))


def flesh(model: TrunkModel) -> Flesh:
    w, ll, n = model.radii, model.lengths, model.n
    k = max(1, max(int(np.ceil(ll[i] / (SAMPLE_SPACING * min(w[i], w[i + 1]))))
                   for i in range(n)))
    seg = np.append(np.repeat(np.arange(n), k), n)
    frac = np.append(np.tile(np.arange(k) / k, n), 0.0)
    i = np.minimum(seg, n - 1)
    f = np.where(seg >= n, 1.0, frac)
    mix = np.zeros((seg.size, n + 1))
    mix[np.arange(seg.size), i] = 1 - f
    mix[np.arange(seg.size), i + 1] += f
    radius = mix @ w
    arc = mix @ np.concatenate([[0.0], np.cumsum(ll)])
    # the spacing of the samples around each one, and the capsule's reach beyond them
    gaps = np.diff(arc)
    dips = np.array([sampling_dip(radius[j], radius[j + 1], gaps[j]) for j in range(gaps.size)])
    dip = np.maximum(np.append(dips, 0.0), np.insert(dips, 0, 0.0))
    half = np.maximum(np.append(gaps, 0.0), np.insert(gaps, 0, 0.0)) / 2
    # Non-adjacent flesh: more than SELF_ARC (r_a + r_b) apart along the trunk. A pair up to
    # a quarter spacing on each side inside that rule is kept too: a denser sampling (the
    # continuum) pairs flesh there, and on a tight curl it meets.
    a, b = np.triu_indices(seg.size, 1)
    keep = (arc[b] - arc[a]) + PAIR_SLACK * (half[a] + half[b]) \
        > SELF_ARC * (radius[a] + radius[b])
    return Flesh(seg, frac, radius, arc, mix, np.stack([a[keep], b[keep]], axis=1), dip)


_FLESH: dict[int, Flesh] = {}


def flesh_of(model: TrunkModel) -> Flesh:
    """`flesh` of a model, built once per model (it is a pure function of its geometry)."""
    key = id(model)
    if key not in _FLESH or _FLESH[key].mix.shape[1] != model.n + 1:
        if len(_FLESH) > 32:
            _FLESH.clear()
        _FLESH[key] = flesh(model)
    return _FLESH[key]


def self_pairs(model: TrunkModel) -> np.ndarray:
    """(P, 2) flesh sample pairs that may not touch (see `flesh`)."""
    return flesh(model).pairs
