"""Keyframes: named trunk shapes and the sequences that take food to the mouth (THESIS.md §6).

Shapes live in ``trunkbot/data/keyframes/*.yaml`` in degrees. A shape is defined along the
trunk's length, not per joint, so that it fits a trunk with any joint count: for each axis a
``total_deg`` of bend is spread along s ∈ [0, 1] (0 = root, 1 = tip, by length) with a
piecewise-linear density ``profile: [[s, weight], ...]``. Joint i gets the share of the bend
that falls on its part of the trunk, from the middle of the segment before it to the middle of
the segment after it. ``root_head_deg`` adds to the first joint only; ``root: hang`` sets the
first joint so that the straight trunk hangs plumb (it cancels the base tilt).

Shapes are written for food on the elephant's **left**; `mirror` gives the right side (pitch
changes sign: reflecting y leaves Ry(head) alone and turns Rx(pitch) into Rx(−pitch), and the base
frame is symmetric).

Between key poses every joint's rotation is blended by quaternions (nlerp, THESIS.md (3.9), or
slerp) and projected back onto Ry(head)·Rx(pitch) (`trunkbot.motion.quat`). At a pose inside a
sequence the two neighbouring blends are themselves blended over a short window (``corner``):
the path passes exactly through the pose, but its direction turns smoothly, so the joints
never see a velocity step there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from trunkbot import files
from trunkbot.errors import ConfigError
from trunkbot.model import TrunkModel
from trunkbot.motion import quat
from trunkbot.schema import keyframes as kfs
from trunkbot.schema._base import validate

SIDES = ("left", "right")
DEFAULT_CORNER = 0.45  # corner window: this fraction of the shorter neighbouring leg


@dataclass(frozen=True)
class AxisBend:
    """The bend of one axis along the trunk: ``total_deg`` spread by ``profile`` (s, weight)."""

    total_deg: float = 0.0
    profile: tuple[tuple[float, float], ...] = ((0.0, 1.0), (1.0, 1.0))

    def shares(self, bounds: np.ndarray) -> np.ndarray:
        """Degrees for the parts [bounds[k], bounds[k+1]] of the trunk, (len(bounds)−1,)."""
        s = np.array([p[0] for p in self.profile])
        w = np.array([p[1] for p in self.profile])
        # cumulative integral of the piecewise-linear density, at the profile's knots
        cum = np.concatenate([[0.0], np.cumsum(np.diff(s) * (w[1:] + w[:-1]) / 2)])
        fine = np.linspace(0.0, 1.0, 2001)
        dens = np.interp(fine, s, w)
        cum_fine = np.concatenate([[0.0], np.cumsum(np.diff(fine) * (dens[1:] + dens[:-1]) / 2)])
        total = cum[-1]
        if total <= 0:
            return np.zeros(len(bounds) - 1)
        at = np.interp(bounds, fine, cum_fine)
        return self.total_deg * np.diff(at) / total


@dataclass(frozen=True)
class Shape:
    """A named trunk shape (for food on the left)."""

    name: str
    head: AxisBend
    pitch: AxisBend
    root_head_deg: float = 0.0
    hang: bool = False

    def angles(self, model: TrunkModel) -> np.ndarray:
        """This shape on ``model``: (N, 2) rad, clipped to the joint limits."""
        a = np.zeros((model.n, 2))
        bounds = joint_bounds(model.lengths)
        a[:, 0] = np.radians(self.head.shares(bounds))
        a[:, 1] = np.radians(self.pitch.shares(bounds))
        a[0, 0] += math.radians(self.root_head_deg)
        if self.hang:
            a[0, 0] += model.config.base_tilt_rad  # φ = tilt − head: head = tilt hangs plumb
        return model.clip(a)


def joint_bounds(lengths: np.ndarray) -> np.ndarray:
    """Where each joint's part of the trunk starts and ends, as length fractions, (N+1,).

    Joint i sits at P_i (s_i); its part runs from the middle of segment i−1 to the middle of
    segment i (the first from the root, the last to the tip).
    """
    s = np.concatenate([[0.0], np.cumsum(lengths)]) / float(np.sum(lengths))
    mids = (s[:-1] + s[1:]) / 2  # (N,) middles of the segments
    return np.concatenate([[0.0], mids[:-1], [1.0]])


def mirror(angles: np.ndarray) -> np.ndarray:
    """The mirror image across the sagittal plane (y -> −y): pitch changes sign. (..., N, 2)."""
    out = np.array(angles, dtype=float, copy=True)
    out[..., 1] *= -1.0
    return out


def for_side(angles: np.ndarray, side: str) -> np.ndarray:
    """Shapes are written for the left; the right is their mirror image."""
    if side not in SIDES:
        raise ValueError(f"side must be left or right, got {side!r}")
    return np.array(angles, dtype=float) if side == "left" else mirror(angles)


@dataclass(frozen=True)
class KeySequence:
    """The key poses after the grasp: to the mouth (the last one is in the mouth) and back."""

    name: str
    to_mouth: tuple[str, ...]
    to_rest: tuple[str, ...]


@dataclass(frozen=True)
class KeyframeSet:
    source: str
    shapes: dict[str, Shape]
    sequences: dict[str, KeySequence]
    rest: str = "rest"
    ready: str | None = None  # a raised pose the reach may pass through to clear a table

    def shape(self, name: str) -> Shape:
        try:
            return self.shapes[name]
        except KeyError:
            raise ConfigError(f"{self.source}: no shape named '{name}' "
                              f"(shapes: {', '.join(sorted(self.shapes))})") from None

    def sequence(self, name: str) -> KeySequence:
        try:
            return self.sequences[name]
        except KeyError:
            raise ConfigError(f"{self.source}: no sequence named '{name}' "
                              f"(sequences: {', '.join(sorted(self.sequences))})") from None

    def pose(self, model: TrunkModel, name: str, side: str = "left") -> np.ndarray:
        return for_side(self.shape(name).angles(model), side)

    def rest_pose(self, model: TrunkModel) -> np.ndarray:
        return self.pose(model, self.rest)


# ---------------------------------------------------------------------------------------------
# Loading


def default_keyframes_path() -> Path:
    return Path(str(resources.files("trunkbot") / "data" / "keyframes" / "thesis.yaml"))


def _axis(raw: kfs.AxisBendFile | None) -> AxisBend:
    if raw is None:
        return AxisBend()
    return AxisBend(raw.total_deg, tuple((p[0], p[1]) for p in raw.profile))


def parse_keyframes(raw: Any, source: str) -> KeyframeSet:
    """Validate a parsed keyframe file (`trunkbot.schema.keyframes.KeyframesFile`)."""
    doc = validate(kfs.KeyframesFile, raw, source, "trunkbot keyframe file")
    shapes = {name: Shape(name, _axis(s.head), _axis(s.pitch), s.root_head_deg,
                          hang=s.root == "hang") for name, s in doc.shapes.items()}
    sequences = {name: KeySequence(name, tuple(q.to_mouth), tuple(q.to_rest))
                 for name, q in doc.sequences.items()}
    return KeyframeSet(source, shapes, sequences, doc.rest, doc.ready)


def load_keyframes(path: str | Path | None = None) -> KeyframeSet:
    p = default_keyframes_path() if path is None else Path(path)
    source = str(path) if path is not None else "keyframes/thesis.yaml (built-in)"
    raw = files.load_yaml(p, "keyframe file", source)
    return parse_keyframes(raw, source)


# ---------------------------------------------------------------------------------------------
# Blended paths through key poses


def smoothstep(x: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero first and second derivatives at both ends (quintic)."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x * x)


@dataclass
class BlendedPath:
    """A geometric path through key poses (K, N, 2) rad, parameterised by s ∈ [0, 1].

    Knots are spaced by the largest joint rotation between neighbouring poses, so the path runs
    at a roughly even pace. Call it with s (S,) -> angles (S, N, 2); ``residual(s)`` is the twist
    dropped by the projection onto head/pitch (S, N) rad.
    """

    poses: np.ndarray
    method: str = "nlerp"
    corner: float = DEFAULT_CORNER

    def __post_init__(self) -> None:
        self.poses = np.asarray(self.poses, dtype=float)
        if self.poses.ndim != 3 or self.poses.shape[0] < 1:
            raise ValueError(f"poses must be (K, N, 2), got {self.poses.shape}")
        if self.method not in quat.BLENDS:
            raise ValueError(f"blend must be one of {', '.join(quat.BLENDS)}")
        self.quats = quat.from_head_pitch(self.poses)  # (K, N, 4)
        k = self.poses.shape[0]
        if k == 1:
            self.knots = np.array([0.0])
            return
        legs = np.array([float(quat.angle_between(self.quats[j], self.quats[j + 1]).max())
                         for j in range(k - 1)])
        legs = np.maximum(legs, 1e-9) + 1e-3 * legs.sum() + 1e-12  # no zero-length legs
        self.knots = np.concatenate([[0.0], np.cumsum(legs)]) / legs.sum()
        self.windows = np.zeros(k)
        for j in range(1, k - 1):
            self.windows[j] = self.corner * min(legs[j - 1], legs[j]) / legs.sum()

    def _leg(self, j: int, s: np.ndarray) -> np.ndarray:
        """Quaternions of leg j (pose j -> j+1) at s, extrapolated beyond its ends: (S, N, 4)."""
        u = (s - self.knots[j]) / (self.knots[j + 1] - self.knots[j])
        blend = quat.BLENDS[self.method]
        qa = np.broadcast_to(self.quats[j], (s.size, *self.quats[j].shape))
        qb = np.broadcast_to(self.quats[j + 1], qa.shape)
        return blend(qa, qb, np.broadcast_to(u[:, None], (s.size, qa.shape[1])))

    def quaternions(self, s: np.ndarray) -> np.ndarray:
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, 1.0)
        k = self.poses.shape[0]
        if k == 1:
            return np.broadcast_to(self.quats[0], (s.size, *self.quats[0].shape)).copy()
        leg = np.clip(np.searchsorted(self.knots, s, side="right") - 1, 0, k - 2)
        out = np.empty((s.size, self.quats.shape[1], 4))
        for j in range(k - 1):
            m = leg == j
            if m.any():
                out[m] = self._leg(j, s[m])
        for j in range(1, k - 1):
            d = self.windows[j]
            m = np.abs(s - self.knots[j]) < d
            if d <= 0 or not m.any():
                continue
            a = self._leg(j - 1, s[m])
            b = self._leg(j, s[m])
            w = smoothstep((s[m] - self.knots[j] + d) / (2 * d))
            out[m] = quat.nlerp(a, b, np.broadcast_to(w[:, None], a.shape[:2]))
        return out

    def __call__(self, s: np.ndarray) -> np.ndarray:
        return quat.to_head_pitch(self.quaternions(s))[0]

    def residual(self, s: np.ndarray) -> np.ndarray:
        return quat.to_head_pitch(self.quaternions(s))[1]


def sequence_poses(keys: KeyframeSet, model: TrunkModel, names: Sequence[str], side: str
                   ) -> np.ndarray:
    """The key poses (K, N, 2) rad of named shapes, for food on ``side``."""
    return np.stack([keys.pose(model, n, side) for n in names])
