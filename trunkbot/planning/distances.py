"""Signed distances between the planner's primitive shapes (points, spheres' centres, boxes)
and the table, with their gradients; and the batched point mixing the flesh samples use."""

from __future__ import annotations

import numpy as np

from trunkbot.behaviors.foods import Table


def table_distance(table: Table, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (...,) from points to the table (< 0 inside), and its gradient (..., 3)."""
    x, z = centres[..., 0], centres[..., 2]
    grad = np.zeros(centres.shape)
    if table.edge_x_m is None:
        grad[..., 2] = 1.0
        return z - table.top_z_m, grad
    dx = table.edge_x_m - x  # > 0: in front of the edge
    dz = z - table.top_z_m  # > 0: above the top
    ox, oz = np.maximum(dx, 0.0), np.maximum(dz, 0.0)
    outside = np.hypot(ox, oz)
    inside = (dx <= 0) & (dz <= 0)
    dist = np.where(inside, -np.minimum(-dx, -dz), outside)
    safe = np.maximum(outside, 1e-12)
    gx = np.where(inside, np.where(-dx < -dz, -1.0, 0.0), -ox / safe)
    gz = np.where(inside, np.where(-dx < -dz, 0.0, 1.0), oz / safe)
    grad[..., 0], grad[..., 2] = gx, gz
    return dist, grad


def box_table(table: Table, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A lower bound (K,) on the signed distance from boxes of corners (K, 8, 3) to the table,
    the corner that sets it (the mean of tied corners) (K, 3) and the bound's gradient there
    (K, 3). Every point of a box is at least as far from the table as from the top's plane
    or, with an edge, as the larger of that and its distance to the edge's plane (exact off
    the edge's corner; inside: exact), and over a box each is smallest at a corner."""
    def lowest(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # the smallest value and the mean of the corners that share it: a pose and its
        # mirror image get mirrored gradients (an argmin would favour the first of a tie)
        low = d.min(axis=1)
        tied = d <= low[:, None] + 1e-12
        return low, np.einsum("kv,kvj->kj", tied / tied.sum(axis=1, keepdims=True), corners)

    dist, at = lowest(corners[..., 2] - table.top_z_m)
    grad = np.zeros(at.shape)
    grad[:, 2] = 1.0
    if table.edge_x_m is not None:
        dx, at_x = lowest(table.edge_x_m - corners[..., 0])
        use = dx > dist
        dist = np.where(use, dx, dist)
        at = np.where(use[:, None], at_x, at)
        grad[use] = [-1.0, 0.0, 0.0]
    return dist, at, grad


def box_points(frames: np.ndarray, centres: np.ndarray, half: np.ndarray, points: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distances (K, M) from boxes (axes ``frames`` (K, 3, 3), ``centres`` (K, 3), half
    sizes ``half`` (3,) in their frames) to points (K, M, 3) (< 0 inside), the boxes' nearest
    points (K, M, 3) and the unit directions from there to the points (K, M, 3)."""
    local = np.matmul(points - centres[:, None], frames)  # R^T (p − c), (K, M, 3)
    near = np.clip(local, -half, half)
    out = local - near
    dist = np.sqrt(np.einsum("kmj,kmj->km", out, out))
    u_local = out / np.maximum(dist, 1e-12)[..., None]
    inside = dist <= 0.0
    if inside.any():  # the point inside: the nearest face, and how deep
        depth = half - np.abs(local[inside])
        axis = np.argmin(depth, axis=-1)
        dist[inside] = -depth.min(axis=-1)
        u_local[inside] = (np.arange(3) == axis[:, None]) * np.where(local[inside] >= 0, 1.0,
                                                                        -1.0)
    back = frames.transpose(0, 2, 1)
    unit = np.matmul(u_local, back)
    nearest = centres[:, None] + np.matmul(near, back)
    return dist, nearest, unit


def mix(weights: np.ndarray, points: np.ndarray) -> np.ndarray:
    """weights (R, P) applied to each of K sets of points (K, P, 3): (K, R, 3). One matrix
    product over all K (a broadcast matmul makes K small ones, several times slower)."""
    k, p = points.shape[0], points.shape[1]
    flat = np.ascontiguousarray(points.transpose(1, 0, 2)).reshape(p, -1)
    return (weights @ flat).reshape(weights.shape[0], k, 3).transpose(1, 0, 2)
