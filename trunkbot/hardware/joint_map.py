"""Joint angles (radians) <-> servo ticks, for the whole chain at once.

Every servo of the chain has a direction (±1), an offset and its own tick limits; every joint
axis has angle limits. One servo's mapping is ``trunkbot.hardware.ticks``.

Both limits hold: the joint's angle limits are turned into ticks (rounded inward, so a clipped
command never lies outside the joint limit) and intersected with the servo's
``[min_ticks, max_ticks]``; the tighter bound wins on each side.

Shapes: angles are ``(N, 2)`` (``[:, 0]`` head, ``[:, 1]`` pitch, radians); ticks are
``(2N,)`` integers ordered like ``TrunkConfig.servos`` (joint by joint, head then pitch), so
``angles.reshape(-1)`` and ``ticks`` line up element by element.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.config import TrunkConfig
from trunkbot.errors import ConfigError
from trunkbot.hardware.ticks import angle_to_ticks, ticks_to_angle

# Float slack when comparing a command with a limit: IK output clipped exactly onto a limit
# must not count as a violation because of rounding in the tick conversion.
_EPS_TICKS = 1e-6


@dataclass(frozen=True)
class JointMap:
    """The radians <-> ticks map of one chain. Arrays are read-only, shape ``(2N,)`` unless noted.

    - ``ids``: servo ids; ``directions``: ±1; ``offsets_ticks``: calibration offsets.
    - ``bounds_ticks`` (2N, 2) float: the exact tighter-of-both limits ``[lo, hi]`` in ticks.
    - ``limits_ticks`` (2N, 2) int: the integer tick range a command is clipped to.
    - ``labels``: "joint 3 head" for each servo, for messages.
    """

    ids: np.ndarray
    directions: np.ndarray
    offsets_ticks: np.ndarray
    bounds_ticks: np.ndarray
    limits_ticks: np.ndarray
    labels: tuple[str, ...]

    @classmethod
    def from_config(cls, cfg: TrunkConfig) -> JointMap:
        servos = cfg.servos
        ids = np.array([s.id for s in servos], dtype=np.int64)
        directions = np.array([s.direction for s in servos], dtype=np.int64)
        offsets = np.array([s.offset_ticks for s in servos], dtype=np.int64)
        servo_lo = np.array([s.min_ticks for s in servos], dtype=float)
        servo_hi = np.array([s.max_ticks for s in servos], dtype=float)

        # Joint limits (N, 2, 2) -> one (min, max) angle pair per servo, in servo order.
        joint_lim = np.asarray(cfg.limits_rad, dtype=float).reshape(-1, 2)
        a = angle_to_ticks(directions[:, None], offsets[:, None], joint_lim)
        joint_lo, joint_hi = a.min(axis=1), a.max(axis=1)  # direction -1 swaps the ends

        lo = np.maximum(joint_lo, servo_lo)
        hi = np.minimum(joint_hi, servo_hi)
        lo_i = np.ceil(lo - _EPS_TICKS).astype(np.int64)
        hi_i = np.floor(hi + _EPS_TICKS).astype(np.int64)
        labels = tuple(f"joint {s.joint} {s.role}" for s in servos)
        for k, s in enumerate(servos):
            if lo_i[k] > hi_i[k]:
                raise ConfigError(
                    f"{cfg.source}: servos[{k}] (id {s.id}, {labels[k]}): the joint limits "
                    f"map to ticks {joint_lo[k]:.0f}..{joint_hi[k]:.0f}, outside the servo's "
                    f"min_ticks..max_ticks {s.min_ticks}..{s.max_ticks}: widen one of them "
                    f"or fix offset_ticks")
        bounds = np.stack([lo, hi], axis=1)
        limits = np.stack([lo_i, hi_i], axis=1)
        for arr in (ids, directions, offsets, bounds, limits):
            arr.setflags(write=False)
        return cls(ids=ids, directions=directions, offsets_ticks=offsets, bounds_ticks=bounds,
                   limits_ticks=limits, labels=labels)

    @property
    def n_servos(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_joints(self) -> int:
        return self.n_servos // 2

    @property
    def limits_rad(self) -> np.ndarray:
        """The effective (tighter) limits as angles, ``(N, 2, 2)``: [joint, axis, (min|max)]."""
        ends = self.to_angles_float(self.limits_ticks.astype(float))  # (2N, 2) as angles
        return np.sort(ends, axis=1).reshape(self.n_joints, 2, 2)

    # -- conversions --------------------------------------------------------------------------

    def raw_ticks(self, angles: np.ndarray) -> np.ndarray:
        """Unclipped, unrounded ticks ``(2N,)`` for angles ``(N, 2)`` rad."""
        flat = np.asarray(angles, dtype=float).reshape(-1)
        if flat.shape[0] != self.n_servos:
            raise ValueError(f"expected angles of shape ({self.n_joints}, 2), "
                             f"got {np.shape(angles)}")
        if not np.all(np.isfinite(flat)):
            bad = int(np.flatnonzero(~np.isfinite(flat))[0])
            raise ValueError(f"angle for {self.labels[bad]} is not finite: {flat[bad]}")
        return angle_to_ticks(self.directions, self.offsets_ticks, flat)

    def to_ticks_checked(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ticks ``(2N,)`` int64 clipped to the limits, and ``clamped`` ``(N, 2)`` bool.

        ``clamped[j, axis]`` is True where the command lay beyond the tighter limit (not merely
        on it): the controller counts these as limit violations.
        """
        raw = self.raw_ticks(angles)
        lo, hi = self.bounds_ticks[:, 0], self.bounds_ticks[:, 1]
        clamped = (raw < lo - _EPS_TICKS) | (raw > hi + _EPS_TICKS)
        ticks = np.clip(np.rint(raw).astype(np.int64),
                        self.limits_ticks[:, 0], self.limits_ticks[:, 1])
        return ticks, clamped.reshape(self.n_joints, 2)

    def to_ticks(self, angles: np.ndarray) -> np.ndarray:
        """Ticks ``(2N,)`` int64 for angles ``(N, 2)`` rad, clipped to the tighter limits."""
        return self.to_ticks_checked(angles)[0]

    def to_angles_float(self, ticks: np.ndarray) -> np.ndarray:
        """Angles for ticks of any shape whose first axis is the servo axis ``(2N, ...)``."""
        t = np.asarray(ticks, dtype=float)
        shape = (-1,) + (1,) * (t.ndim - 1)
        d = self.directions.reshape(shape)
        off = self.offsets_ticks.reshape(shape)
        return ticks_to_angle(d, off, t)

    def to_angles(self, ticks: np.ndarray) -> np.ndarray:
        """Angles ``(N, 2)`` rad for ticks ``(2N,)`` (e.g. present positions)."""
        t = np.asarray(ticks)
        if t.shape != (self.n_servos,):
            raise ValueError(f"expected ticks of shape ({self.n_servos},), got {t.shape}")
        return self.to_angles_float(t).reshape(self.n_joints, 2)

    def within_limits(self, ticks: np.ndarray) -> np.ndarray:
        """``(2N,)`` bool: which tick values lie inside the integer limits."""
        t = np.asarray(ticks)
        return (t >= self.limits_ticks[:, 0]) & (t <= self.limits_ticks[:, 1])
