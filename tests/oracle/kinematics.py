"""Forward kinematics for batches of poses, derived from docs/DESIGN.md (not trunkbot.model).

Base frame R_B: +z along the straight trunk, (sin tilt, 0, -cos tilt); +y world +y; +x = y × z.
R_i = R_(i-1) · Ry(head_i) · Rx(pitch_i), R_(-1) = R_B; P_(i+1) = P_i + R_i (0, 0, l_i).
"""

from __future__ import annotations

import numpy as np

from .spec import TrunkSpec


def base_frame(tilt_rad: float) -> np.ndarray:
    z = np.array([np.sin(tilt_rad), 0.0, -np.cos(tilt_rad)])
    y = np.array([0.0, 1.0, 0.0])
    return np.column_stack([np.cross(y, z), y, z])


def frames_points(spec: TrunkSpec, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q (..., N, 2) rad -> segment frames (..., N, 3, 3) and points P0..PN (..., N+1, 3) m."""
    q = np.asarray(q, dtype=float)
    lead = q.shape[:-2]
    n = spec.n
    h, p = q[..., 0], q[..., 1]
    ch, sh, cp, sp = np.cos(h), np.sin(h), np.cos(p), np.sin(p)
    zero, one = np.zeros_like(h), np.ones_like(h)
    ry = np.stack([np.stack([ch, zero, sh], -1), np.stack([zero, one, zero], -1),
                   np.stack([-sh, zero, ch], -1)], -2)  # (..., N, 3, 3)
    rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cp, -sp], -1),
                   np.stack([zero, sp, cp], -1)], -2)
    local = ry @ rx
    frames = np.empty((*lead, n, 3, 3))
    r = np.broadcast_to(base_frame(spec.tilt_rad), (*lead, 3, 3))
    for i in range(n):
        r = r @ local[..., i, :, :]
        frames[..., i, :, :] = r
    steps = frames[..., :, 2] * spec.lengths[:, None]  # (..., N, 3): R_i e_z l_i
    points = np.empty((*lead, n + 1, 3))
    points[..., 0, :] = spec.base_position
    points[..., 1:, :] = spec.base_position + np.cumsum(steps, axis=-2)
    return frames, points


def points(spec: TrunkSpec, q: np.ndarray) -> np.ndarray:
    return frames_points(spec, q)[1]
