"""`Trajectory`: joint angles over time — what planners produce, recordings hold and the
controller consumes (DESIGN.md, central types).

- ``times`` (T,) s, strictly increasing (the first need not be 0).
- ``angles`` (T, N, 2) rad, ``[:, :, 0]`` head, ``[:, :, 1]`` pitch.
- ``phases``: named, contiguous parts (`Phase`), e.g. "rest->food", covering the time span.
- ``gripper``: optional (T,) rad, the tip gripper servo's goal angle at each sample (None: no
  gripper channel; whoever builds a Trajectory from a Trajectory passes it through).

Between samples the angles are interpolated linearly: planners sample densely (the bus rate),
so a linear interpolant is what a position-controlled servo would follow anyway.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Phase:
    """One named part of a trajectory, from ``start_s`` to ``end_s`` (seconds)."""

    name: str
    start_s: float
    end_s: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True)
class Trajectory:
    times: np.ndarray  # (T,) s
    angles: np.ndarray  # (T, N, 2) rad
    phases: tuple[Phase, ...] = field(default_factory=tuple)
    gripper: np.ndarray | None = None  # (T,) rad

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        a = np.asarray(self.angles, dtype=float)
        if t.ndim != 1 or t.size == 0:
            raise ValueError(f"times must be a non-empty 1-D array, got shape {t.shape}")
        if a.ndim != 3 or a.shape[0] != t.size or a.shape[2] != 2:
            raise ValueError(f"angles must have shape ({t.size}, N, 2), got {a.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a))):
            raise ValueError("times and angles must be finite")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise ValueError(f"times must increase: sample {k + 1} at {t[k + 1]} s follows "
                             f"{t[k]} s")
        if self.gripper is not None:
            g = np.asarray(self.gripper, dtype=float)
            if g.shape != t.shape or not np.all(np.isfinite(g)):
                raise ValueError(f"gripper must be {t.size} finite angles, got shape {g.shape}")
            g.setflags(write=False)
            object.__setattr__(self, "gripper", g)
        t.setflags(write=False)
        a.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "angles", a)
        object.__setattr__(self, "phases", tuple(self.phases))

    # -- construction ----------------------------------------------------------------------

    @classmethod
    def hold(cls, angles: np.ndarray, duration_s: float = 0.0, name: str = "hold"
             ) -> Trajectory:
        """Stay at one pose (N, 2) for ``duration_s`` (one sample when 0)."""
        a = np.asarray(angles, dtype=float)
        if duration_s <= 0:
            return cls(np.zeros(1), a[None], (Phase(name, 0.0, 0.0),))
        return cls(np.array([0.0, duration_s]), np.stack([a, a]),
                   (Phase(name, 0.0, duration_s),))

    @classmethod
    def concatenate(cls, parts: Sequence[Trajectory]) -> Trajectory:
        """Play ``parts`` one after another; each is shifted to start where the previous ends.

        Where a part's first sample repeats the previous part's last pose at the joint time it
        is dropped (the usual case: scenes meet at a shared pose), otherwise it is kept.
        """
        if not parts:
            raise ValueError("nothing to concatenate")
        times: list[np.ndarray] = []
        angles: list[np.ndarray] = []
        phases: list[Phase] = []
        end = None
        for part in parts:
            t = part.times - part.times[0]
            a = part.angles
            offset = 0.0 if end is None else end
            if end is not None:
                if np.allclose(a[0], angles[-1][-1], atol=1e-12, rtol=0):
                    t, a = t[1:], a[1:]
                else:
                    # a jump: give the new first sample a (tiny) later time of its own
                    offset = end + 1e-6
            shift = offset - part.times[0]
            for ph in part.phases:
                phases.append(Phase(ph.name, ph.start_s + shift, ph.end_s + shift))
            if t.size:
                times.append(t + offset)
                angles.append(a)
            end = offset + float(part.times[-1] - part.times[0])
        return cls(np.concatenate(times), np.concatenate(angles), tuple(phases))

    def then(self, other: Trajectory) -> Trajectory:
        return Trajectory.concatenate([self, other])

    # -- queries ---------------------------------------------------------------------------

    @property
    def n_joints(self) -> int:
        return int(self.angles.shape[1])

    @property
    def start_s(self) -> float:
        return float(self.times[0])

    @property
    def end_s(self) -> float:
        return float(self.times[-1])

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def sample(self, t: float | np.ndarray) -> np.ndarray:
        """Angles at time(s) ``t``: (N, 2) for a scalar, (K, N, 2) for an array.

        Linear between samples; held at the first/last pose outside the time span.
        """
        # One searchsorted and one blend for every servo at once: the controller samples every
        # cycle, and a per-servo np.interp costs 40 calls there.
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.times[0], self.times[-1])
        hi = np.clip(np.searchsorted(self.times, ts, side="right"), 1, self.times.size - 1)
        lo = hi - 1
        if self.times.size == 1:
            out = np.repeat(self.angles[:1], ts.size, axis=0)
        else:
            span = self.times[hi] - self.times[lo]
            w = ((ts - self.times[lo]) / span)[:, None, None]
            out = self.angles[lo] + w * (self.angles[hi] - self.angles[lo])
        return out[0] if np.ndim(t) == 0 else out

    def resample(self, rate_hz: float) -> Trajectory:
        """Evenly spaced samples at ``rate_hz`` from start to end (the end sample included)."""
        if rate_hz <= 0:
            raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
        n = max(1, round(self.duration_s * rate_hz))
        ts = self.start_s + np.arange(n + 1) / rate_hz
        ts[-1] = self.end_s
        if n >= 1 and ts[-1] <= ts[-2]:
            ts = ts[:-1]
        return Trajectory(ts, self.sample(ts), self.phases, self.sample_gripper(ts))

    def sample_gripper(self, t: float | np.ndarray) -> np.ndarray | None:
        """The gripper's angle (rad) at time(s) ``t`` (linear between samples), or None."""
        if self.gripper is None:
            return None
        return np.interp(np.asarray(t, dtype=float), self.times, self.gripper)

    def phase_at(self, t: float) -> str | None:
        """The name of the phase playing at ``t`` (the later one at a boundary), or None."""
        found = None
        for ph in self.phases:
            if ph.start_s <= t <= ph.end_s:
                found = ph.name
        return found

    def phase(self, name: str) -> Phase:
        for ph in self.phases:
            if ph.name == name:
                return ph
        raise KeyError(f"no phase named {name!r} (phases: {[p.name for p in self.phases]})")

    def velocities(self) -> np.ndarray:
        """Joint speeds (T−1, N, 2) rad/s by finite differences between samples."""
        if self.times.size < 2:
            return np.zeros((0, *self.angles.shape[1:]))
        return np.diff(self.angles, axis=0) / np.diff(self.times)[:, None, None]

    def accelerations(self) -> np.ndarray:
        """(T−2, N, 2) rad/s² by finite differences of `velocities` (at interval midpoints)."""
        v = self.velocities()
        if v.shape[0] < 2:
            return np.zeros((0, *self.angles.shape[1:]))
        mid = (self.times[1:] + self.times[:-1]) / 2
        return np.diff(v, axis=0) / np.diff(mid)[:, None, None]

    def max_joint_speed(self) -> float:
        """The largest |dq/dt| over every servo and sample, rad/s (finite differences)."""
        v = self.velocities()
        return float(np.abs(v).max()) if v.size else 0.0

    def slice(self, start_s: float, end_s: float) -> Trajectory:
        """The samples with start_s <= t <= end_s (times kept as they are)."""
        keep = (self.times >= start_s - 1e-12) & (self.times <= end_s + 1e-12)
        phases = tuple(p for p in self.phases if p.end_s >= start_s and p.start_s <= end_s)
        grip = None if self.gripper is None else self.gripper[keep]
        return Trajectory(self.times[keep], self.angles[keep], phases, grip)


def phases_from_names(times: np.ndarray, names: list[str]) -> tuple[Phase, ...]:
    """Contiguous runs of the same non-empty phase name -> Phases.

    A phase ends where the next begins (its last sample is the next phase's first time), so the
    phases written by `MotionWriter.write_trajectory` come back with the same boundaries.
    """
    phases: list[Phase] = []
    k = 0
    while k < len(names):
        j = k
        while j + 1 < len(names) and names[j + 1] == names[k]:
            j += 1
        if names[k]:
            start = float(times[k])
            end = float(times[j + 1]) if j + 1 < len(names) else float(times[j])
            phases.append(Phase(names[k], start, end))
        k = j + 1
    return tuple(phases)
