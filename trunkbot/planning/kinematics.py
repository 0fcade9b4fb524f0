"""Forward kinematics of many poses at once, and the chain rule back from the points.

The optimiser evaluates a whole path (K poses) per cost call, so the per-pose loops of
`TrunkModel.fk` would dominate. Here every operation is batched over the K poses.

Gradients: joint i (DOF a) rotates everything beyond P_i rigidly about ``axis_ia`` through P_i,
so dP_k/dq_ia = axis_ia × (P_k − P_i) for k > i. For a cost L with dL/dP_k = g_k::

    dL/dq_ia = axis_ia · Σ_(k>i) (P_k − P_i) × g_k
             = axis_ia · (Σ_(k>i) P_k × g_k − P_i × Σ_(k>i) g_k)

two suffix sums, O(N) per pose instead of the O(N²) Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.model import TrunkModel, local_rotations

SEQUENTIAL_FROM = 4  # poses: from this many, the joint-by-joint product is the faster
# (the log-step one does ~N log N small products, that one N)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (3), broadcast: `np.cross` without its axis juggling, which
    costs more than the arithmetic at these sizes."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


@dataclass(frozen=True)
class Chain:
    """Kinematics of K poses: ``points`` (K, N+1, 3) m, ``frames`` (K, N, 3, 3) (R_i),
    ``axes`` (K, N, 2, 3) the unit head and pitch axes of each joint (world frame)."""

    points: np.ndarray
    frames: np.ndarray
    axes: np.ndarray


def chain(model: TrunkModel, angles: np.ndarray) -> Chain:
    """`Chain` of angles (K, N, 2) rad."""
    q = np.asarray(angles, dtype=float)
    k, n = q.shape[0], q.shape[1]
    frames = local_rotations(q.reshape(-1, 2)).reshape(k, n, 3, 3)
    frames[:, 0] = model.base_rotation @ frames[:, 0]
    if k >= SEQUENTIAL_FROM:  # one batched product per joint: N matmuls of K matrices
        for i in range(1, n):
            np.matmul(frames[:, i - 1], frames[:, i], out=frames[:, i])
    else:
        step = 1
        while step < n:  # log-step prefix product: few calls, where per-call cost rules
            frames[:, step:] = np.matmul(frames[:, :-step], frames[:, step:])
            step *= 2
    points = np.empty((k, n + 1, 3))
    points[:, 0] = model.base_position
    points[:, 1:] = model.base_position + np.cumsum(
        frames[:, :, :, 2] * model.lengths[None, :, None], axis=1)
    axes = np.empty((k, n, 2, 3))
    axes[:, 0, 0] = model.base_rotation[:, 1]
    axes[:, 1:, 0] = frames[:, :-1, :, 1]
    axes[:, :, 1] = frames[:, :, :, 0]
    return Chain(points, frames, axes)


def points_of(model: TrunkModel, angles: np.ndarray) -> np.ndarray:
    """P0 … PN (K, N+1, 3) m for angles (K, N, 2)."""
    return chain(model, angles).points


def backprop(c: Chain, grad_points: np.ndarray, extra_points: np.ndarray | None = None,
             extra_grads: np.ndarray | None = None, extra_segment: int = 0) -> np.ndarray:
    """dL/dq (K, N, 2) from dL/dP_k (K, N+1, 3).

    ``extra_points`` (K, 3), ``extra_grads`` (K, 3): a point rigidly attached to segment
    ``extra_segment`` (moved by joints 0 … extra_segment), e.g. a held food.
    """
    crossed = cross(c.points, grad_points)
    s = np.cumsum(crossed[:, ::-1], axis=1)[:, ::-1][:, 1:]  # Σ_(k>i) P_k × g_k, (K, N, 3)
    g = np.cumsum(grad_points[:, ::-1], axis=1)[:, ::-1][:, 1:]  # Σ_(k>i) g_k
    if extra_points is not None and extra_grads is not None:
        h = extra_segment + 1
        s[:, :h] += cross(extra_points, extra_grads)[:, None]
        g[:, :h] += extra_grads[:, None]
    v = s - cross(c.points[:, :-1], g)
    return np.einsum("knaj,knj->kna", c.axes, v)


def attached(c: Chain, segment: int, offset: np.ndarray) -> np.ndarray:
    """A point at ``offset`` (3,) in the frame of ``segment``, fixed at its end P_(segment+1):
    (K, 3) m."""
    return c.points[:, segment + 1] + np.einsum("kij,j->ki", c.frames[:, segment], offset)


def point_jacobians(c: Chain, points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """d point / dq (G, 3, 2N) of one pose's (``c`` of K = 1) ``points`` (G, 3), each fixed to
    segment ``segments[g]`` (moved by joints 0 … segments[g]; −1: by none, like P0)."""
    axes = c.axes[0]  # (N, 2, 3)
    n = axes.shape[0]
    lever = points[:, None, :] - c.points[0, :-1][None]  # (G, N, 3): p − P_i
    lever = lever * (np.arange(n)[None, :] <= segments[:, None])[:, :, None]
    cols = cross(axes[None], lever[:, :, None, :])  # (G, N, 2, 3)
    return cols.reshape(points.shape[0], 2 * n, 3).transpose(0, 2, 1)
