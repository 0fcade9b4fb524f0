"""The trunk's flesh against the world: signed distances and their gradients.

The flesh is a sphere of radius w_i at every point P_i (the thesis's model, THESIS.md §3;
neighbouring spheres overlap, so together they are the tapered trunk). Obstacles:

- the table: the block ``x >= edge_x_m, z <= top_z_m`` (a floor: ``z <= top``);
- spheres: the scene's other items, the food before it is grasped, the elephant's head/body
  (``head:`` in the trunk config);
- the trunk itself: pairs of spheres far enough apart along the trunk (`self_pairs`) that
  they only meet when the trunk curls back onto itself;
- a held food: a sphere fixed in the holding segment's frame, against the table, the items
  and the head.

Every distance is checked against a *requirement*: ``clearance_m`` for everything, except the
grasp's own contact (the grasping spheres may touch, and press `CONTACT_TOL_M` into, the food
they grasp, and come down to the table top beside it). ``margin = distance − requirement``;
a pose is clear when every margin is >= 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trunkbot.behaviors.foods import Table
from trunkbot.model import TrunkModel
from trunkbot.planning import kinematics as kin

CONTACT_TOL_M = 0.003  # a grasping sphere may press this far into its food (soft flesh)
TABLE_TOUCH_TOL_M = 0.001  # a grasping sphere beside the food may come this close to the top
SELF_ARC = 2.0  # spheres this many (w_i + w_j) apart along the trunk are checked for contact
CHECK_TOL_M = 1e-4  # numerical slack of the final checks


@dataclass(frozen=True)
class Ball:
    """A spherical obstacle (m)."""

    name: str
    centre: np.ndarray  # (3,)
    radius: float


@dataclass(frozen=True)
class Held:
    """Food held at ``offset`` in the frame of point ``hold`` (segment hold−1), radius (m)."""

    hold: int
    offset: np.ndarray
    radius: float


def self_pairs(model: TrunkModel) -> np.ndarray:
    """(P, 2) point index pairs (i < j) whose flesh may not meet: at least SELF_ARC·(w_i + w_j)
    apart along the trunk (nearer spheres overlap by construction, or only meet when a joint
    bends past what its servo can)."""
    s = np.concatenate([[0.0], np.cumsum(model.lengths)])
    w = model.radii
    i, j = np.triu_indices(model.n + 1, k=2)
    keep = (s[j] - s[i]) >= SELF_ARC * (w[i] + w[j])
    return np.stack([i[keep], j[keep]], axis=1)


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


@dataclass
class Margins:
    """Margins of K poses: ``table`` (K, B), ``balls`` (K, B, M), ``self_`` (K, P), where B is
    the number of bodies (the N+1 flesh spheres, then the held food if any)."""

    table: np.ndarray
    balls: np.ndarray
    self_: np.ndarray

    def worst(self) -> np.ndarray:
        """The smallest margin of each pose (K,)."""
        parts = [self.table.min(axis=1)]
        if self.balls.size:
            parts.append(self.balls.min(axis=(1, 2)))
        if self.self_.size:
            parts.append(self.self_.min(axis=1))
        return np.min(np.stack(parts), axis=0)


@dataclass
class World:
    """What one stretch of the motion must keep clear of, with its requirements.

    ``contact``: point indices that grasp; ``food``: the index in ``balls`` of the food they
    grasp (they may touch it and the table beside it) or None; ``held``: the food carried.
    """

    model: TrunkModel
    table: Table
    balls: list[Ball]
    clearance: float
    contact: tuple[int, ...] = ()
    food: int | None = None
    held: Held | None = None
    held_on_table: bool = False  # the held food may still rest on the table (the lift)
    pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))

    def __post_init__(self) -> None:
        m = self.model
        if self.pairs.size == 0:
            self.pairs = self_pairs(m)
        b = m.n + 1 + (1 if self.held is not None else 0)
        self.radii = np.concatenate([m.radii, [self.held.radius] if self.held else []])
        self.centres_o = (np.array([x.centre for x in self.balls]).reshape(-1, 3))
        self.radii_o = np.array([x.radius for x in self.balls])
        req_t = np.full(b, self.clearance)
        req_b = np.full((b, len(self.balls)), self.clearance)
        contact = list(self.contact)
        if contact:
            req_t[contact] = -TABLE_TOUCH_TOL_M
            if self.food is not None:
                req_b[contact, self.food] = -CONTACT_TOL_M
        if self.held is not None and self.held_on_table:
            req_t[-1] = -TABLE_TOUCH_TOL_M
        req_t[0] = -np.inf  # P0 is fixed to the head: nothing the planner can change
        req_b[0] = -np.inf
        self.req_t, self.req_b = req_t, req_b
        self.req_p = np.full(self.pairs.shape[0], self.clearance)
        # pair -> body incidence (+1 first, -1 second): the pairs' gradients in one product
        self.incidence = np.zeros((b, self.pairs.shape[0]))
        self.incidence[self.pairs[:, 0], np.arange(self.pairs.shape[0])] = 1.0
        self.incidence[self.pairs[:, 1], np.arange(self.pairs.shape[0])] = -1.0

    def with_(self, **changes: object) -> World:
        kw = {k: getattr(self, k) for k in ("model", "table", "balls", "clearance", "contact",
                                            "food", "held", "held_on_table", "pairs")}
        kw.update(changes)
        return World(**kw)  # type: ignore[arg-type]

    # -- evaluation -------------------------------------------------------------------------

    def bodies(self, c: kin.Chain) -> np.ndarray:
        if self.held is None:
            return c.points
        food = kin.attached(c, self.held.hold - 1, self.held.offset)
        return np.concatenate([c.points, food[:, None]], axis=1)

    def margins(self, angles: np.ndarray) -> Margins:
        """Margins of poses (K, N, 2)."""
        return self._evaluate(kin.chain(self.model, angles), grads=False)[0]

    def worst(self, angles: np.ndarray) -> np.ndarray:
        return self.margins(angles).worst()

    def penalty(self, angles: np.ndarray, buffer: float) -> tuple[float, np.ndarray]:
        """Σ max(0, buffer − margin)² over every pose and pair, and its gradient (K, N, 2)."""
        c = kin.chain(self.model, angles)
        _, parts = self._evaluate(c, grads=True, buffer=buffer)
        value, g_bodies = parts
        n1 = self.model.n + 1
        extra = None if self.held is None else (self.bodies(c)[:, -1], g_bodies[:, -1])
        grad = kin.backprop(c, g_bodies[:, :n1],
                            *(extra if extra else (None, None)),
                            extra_segment=(self.held.hold - 1) if self.held else 0)
        return value, grad

    def _evaluate(self, c: kin.Chain, grads: bool, buffer: float = 0.0
                  ) -> tuple[Margins, tuple[float, np.ndarray]]:
        bodies = self.bodies(c)  # (K, B, 3)
        r = self.radii
        dt, gt = table_distance(self.table, bodies)
        mt = dt - r - self.req_t
        if self.balls:
            diff = bodies[:, :, None, :] - self.centres_o[None, None]
            dist = np.linalg.norm(diff, axis=-1)
            mb = dist - r[None, :, None] - self.radii_o[None, None] - self.req_b
        else:
            mb = np.zeros((bodies.shape[0], bodies.shape[1], 0))
        pi, pj = self.pairs[:, 0], self.pairs[:, 1]
        dp = c.points[:, pi] - c.points[:, pj]
        lp = np.linalg.norm(dp, axis=-1)
        mp = lp - r[pi] - r[pj] - self.req_p
        margins = Margins(mt, mb, mp)
        if not grads:
            return margins, (0.0, np.empty(0))
        g = np.zeros(bodies.shape)
        ht = np.maximum(buffer - mt, 0.0)  # hinges
        ht[~np.isfinite(ht)] = 0.0
        value = float(np.sum(ht * ht))
        g -= 2 * ht[..., None] * gt
        if self.balls:
            hb = np.maximum(buffer - mb, 0.0)
            hb[~np.isfinite(hb)] = 0.0
            value += float(np.sum(hb * hb))
            unit = diff / np.maximum(dist, 1e-12)[..., None]
            g -= 2 * np.einsum("kbm,kbmj->kbj", hb, unit)
        if pi.size:
            hp = np.maximum(buffer - mp, 0.0)
            value += float(np.sum(hp * hp))
            unit = dp / np.maximum(lp, 1e-12)[..., None]
            gp = -2 * hp[..., None] * unit
            g += np.einsum("bp,kpj->kbj", self.incidence, gp)
        return margins, (value, g)

    def margin_rows(self, angle: np.ndarray) -> np.ndarray:
        """Every margin of one pose (N, 2), flattened: table (B), balls (B·M), self (P)."""
        m = self.margins(angle[None])
        return np.concatenate([m.table[0], m.balls[0].ravel(), m.self_[0]])

    def margin_jacobian(self, angle: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """d margin / dq (R, 2N) of the ``rows`` of `margin_rows` (infinite rows: zero)."""
        c = kin.chain(self.model, angle[None])
        bodies = self.bodies(c)[0]  # (B, 3)
        nb = bodies.shape[0]
        nm = len(self.balls)
        segs = np.arange(-1, self.model.n)  # P_k moves with joints 0 … k−1
        if self.held is not None:
            segs = np.append(segs, self.held.hold - 1)
        jb = kin.point_jacobians(c, bodies, segs)  # (B, 3, 2N)
        _, gt = table_distance(self.table, bodies)  # (B, 3)
        r = np.asarray(rows, dtype=int)
        out = np.zeros((r.size, jb.shape[2]))
        t = r < nb
        out[t] = np.einsum("rj,rjd->rd", gt[r[t]], jb[r[t]])
        b = (r >= nb) & (r < nb + nb * nm)
        if b.any():
            bi, oi = np.divmod(r[b] - nb, nm)
            diff = bodies[bi] - self.centres_o[oi]
            u = diff / np.maximum(np.linalg.norm(diff, axis=1), 1e-12)[:, None]
            out[b] = np.einsum("rj,rjd->rd", u, jb[bi])
        p = r >= nb + nb * nm
        if p.any():
            pk = r[p] - nb - nb * nm
            pi, pj = self.pairs[pk, 0], self.pairs[pk, 1]
            d = c.points[0, pi] - c.points[0, pj]
            u = d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]
            out[p] = np.einsum("rj,rjd->rd", u, jb[pi] - jb[pj])
        return out

    # -- reports ----------------------------------------------------------------------------

    def explain(self, angle: np.ndarray) -> str:
        """The worst pair of one pose in words: 'P12 12 mm inside the table' or 'P3 4.0 mm
        from P20 (the trunk itself; 10 mm needed)'."""
        margin, what = self.describe_worst(angle)
        a, _, b = what.partition(" and ")
        gap = margin + self.clearance
        if gap < 0:
            return f"{a} {-gap * 1000:.0f} mm inside {b}"
        return f"{a} {gap * 1000:.1f} mm from {b} ({self.clearance * 1000:.0f} mm needed)"

    def explain_path(self, angles: np.ndarray) -> str:
        """`explain` of the worst pose of a path (K, N, 2)."""
        return self.explain(angles[int(np.argmin(self.worst(angles)))])

    def describe_worst(self, angle: np.ndarray) -> tuple[float, str]:
        """(margin, what) of the worst pair of one pose (N, 2): e.g. 'P7 and the table'."""
        m = self.margins(angle[None])
        n = self.model.n

        def body(k: int) -> str:
            return "the held food" if k > n else f"P{k}"

        cands = [(float(m.table[0].min()), f"{body(int(np.argmin(m.table[0])))} and the "
                                           f"table")]
        if m.balls.size:
            b, o = np.unravel_index(int(np.argmin(m.balls[0])), m.balls[0].shape)
            cands.append((float(m.balls[0, b, o]), f"{body(int(b))} and {self.balls[o].name}"))
        if m.self_.size:
            p = int(np.argmin(m.self_[0]))
            cands.append((float(m.self_[0, p]), f"P{self.pairs[p, 0]} and P{self.pairs[p, 1]} "
                                                f"(the trunk itself)"))
        return min(cands)
