"""The trunk's flesh against the world: signed distances and their gradients.

The flesh is a tapered capsule along every segment P_i -> P_(i+1), sampled by spheres
(`trunkbot.planning.flesh`); the distance primitives are in `trunkbot.planning.distances`.
Obstacles:

- the table: the block ``x >= edge_x_m, z <= top_z_m`` (a floor: ``z <= top``);
- spheres: the scene's other items, the food before it is grasped, the elephant's head/body
  (``head:`` in the trunk config);
- the trunk itself: pairs of samples far enough apart along the trunk (`Flesh.pairs`) that
  they only meet when the trunk folds back onto itself;
- a held food: a sphere fixed in the holding segment's frame, against the table, the items
  and the head;
- the gripper's pads (a config with ``gripper:``): the box they stay inside at any opening
  (`trunkbot.gripper_geometry`), fixed to the last segment beyond P_N, against the table, the
  items, the head and the flesh far enough back along the trunk (`World.pad_self`). Its table
  distance is a lower bound from its corners (exact against the top; by the larger of the
  distances to the top and to the edge's plane near the edge); its distance to a sphere is
  exact (the sphere's centre clamped into the box).

Every distance is checked against a *requirement*: ``clearance_m`` for everything, except the
grasp's own contact (the grasping flesh may touch, and press `CONTACT_TOL_M` into, the food
it grasps; the held food may still rest on the table while it is lifted; the pads' box is not
checked against the food it grasps, nor against the held food: a pinch's pads surround it,
a wrap's open pads go round it with the tip; a pinch's pads need only `PAD_TABLE_TOUCH_M`
above the table from above the food to the lift: the tip rests on the food there, which sets
its height).
``margin = distance − requirement``;
a pose is clear when every margin is >= 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.behaviors.foods import Table
from trunkbot.gripper_geometry import pads_of
from trunkbot.model import TrunkModel
from trunkbot.planning import kinematics as kin
from trunkbot.planning.distances import box_points, box_table, mix, table_distance
from trunkbot.planning.flesh import SELF_ARC, flesh_of

CONTACT_TOL_M = 0.003  # a grasping sphere may press this far into its food (soft flesh)
TABLE_TOUCH_TOL_M = 0.001  # the held food may sink this far into the table as it is lifted
CHECK_TOL_M = 1e-4  # numerical slack of the final checks
PAD_TABLE_TOUCH_M = 0.002  # a pinch's pads above the table while the tip rests on the food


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


@dataclass
class Margins:
    """Margins of K poses: ``table`` (K, B), ``balls`` (K, B, M), ``self_`` (K, P),
    ``pad_self`` (K, Q), where B is the number of bodies (the flesh samples, then the
    gripper's pads if any, then the held food if any) and Q the flesh samples the pads keep
    clear of (`World.pad_self`)."""

    table: np.ndarray
    balls: np.ndarray
    self_: np.ndarray
    pad_self: np.ndarray | None = None

    def worst(self) -> np.ndarray:
        """The smallest margin of each pose (K,)."""
        parts = [self.table.min(axis=1)]
        if self.balls.size:
            parts.append(self.balls.min(axis=(1, 2)))
        if self.self_.size:
            parts.append(self.self_.min(axis=1))
        if self.pad_self is not None and self.pad_self.size:
            parts.append(self.pad_self.min(axis=1))
        return np.min(np.stack(parts), axis=0)


@dataclass
class World:
    """What one stretch of the motion must keep clear of, with its requirements.

    ``contact_from``: the first segment whose flesh grasps (it may touch the food; its own
    point P_contact_from may not; the table it keeps clear of like all flesh); ``food``: the
    index in ``balls`` of the food it grasps, or None; ``held``: the food carried.
    """

    model: TrunkModel
    table: Table
    balls: list[Ball]
    clearance: float
    contact_from: int | None = None
    food: int | None = None
    held: Held | None = None
    held_on_table: bool = False  # the held food may still rest on the table (the lift)
    # (table, balls (M,), self) m: each obstacle's requirement lowered by this much (`relaxed_at`)
    slack: tuple[float, np.ndarray, float] | None = None

    def __post_init__(self) -> None:
        m = self.model
        fl = flesh_of(m)
        self.flesh = fl
        self.pairs = fl.pairs
        ns = fl.seg.size
        self.pads = pads_of(m.config) if hasattr(m, "config") else None
        pad = self.pads is not None
        self.pad_body = ns if pad else None  # the pads' index among the bodies
        b = ns + int(pad) + (1 if self.held is not None else 0)
        # the pads' box: a sphere body of radius 0 at its centre where a sphere is asked for
        self.radii = np.concatenate([fl.radius, [0.0] if pad else [],
                                     [self.held.radius] if self.held else []])
        self.centres_o = (np.array([x.centre for x in self.balls]).reshape(-1, 3))
        self.radii_o = np.array([x.radius for x in self.balls])
        dip = np.concatenate([fl.dip, [0.0] if pad else [], [0.0] if self.held else []])
        req_t = np.full(b, self.clearance)  # the table's top is a plane: no dip (see _evaluate)
        self.dip_t = dip
        req_b = np.repeat((self.clearance + dip)[:, None], len(self.balls), axis=1)
        if self.contact_from is not None:
            cf = self.contact_from
            contact = np.flatnonzero((fl.seg > cf) | ((fl.seg == cf) & (fl.frac > 0)))
            if self.food is not None:
                req_b[contact, self.food] = -CONTACT_TOL_M
            if pad and self.food is not None:  # the pads go round the food they grasp
                req_b[ns, self.food] = -np.inf
            if pad and self.contact_from >= m.n - 1:  # a pinch: the tip rests on the food
                req_t[ns] = PAD_TABLE_TOUCH_M
        if self.held is not None and self.held_on_table:
            req_t[-1] = -TABLE_TOUCH_TOL_M
        req_t[0] = -np.inf  # P0 is fixed to the head: nothing the planner can change
        req_b[0] = -np.inf
        self.req_t, self.req_b = req_t, req_b
        self.req_p = self.clearance + fl.dip[self.pairs[:, 0]] + fl.dip[self.pairs[:, 1]]
        if pad:
            # the flesh far enough back along the trunk that the pads meet it only when the
            # trunk curls back onto its tip (the rule of `flesh`'s pairs, with the tip's radius)
            self.pad_self = np.flatnonzero(
                fl.arc[-1] - fl.arc > SELF_ARC * (fl.radius + m.radii[-1]))
            self.req_q = self.clearance + fl.dip[self.pad_self]
            self.pad_corners = self.pads.envelope_corners_m()
            self.pad_centre = self.pads.envelope_centre_m
            self.pad_half = self.pads.envelope_half_m
            self.pad_reach = float(np.linalg.norm(self.pad_corners, axis=1).max())
        else:
            self.pad_self = np.zeros(0, dtype=int)
            self.req_q = np.zeros(0)
        # the pairs' centre differences straight from the points: (P, N+1), one product
        self.pair_mix = fl.mix[self.pairs[:, 0]] - fl.mix[self.pairs[:, 1]]
        self.pair_radii = fl.radius[self.pairs[:, 0]] + fl.radius[self.pairs[:, 1]]
        if self.slack is not None:
            st, sb, sp = self.slack
            self.req_t = self.req_t - st
            self.req_b = self.req_b - np.asarray(sb)[None, :]
            self.req_p = self.req_p - sp
            self.req_q = self.req_q - sp

    def with_(self, **changes: object) -> World:
        kw = {k: getattr(self, k) for k in ("model", "table", "balls", "clearance",
                                            "contact_from", "food", "held", "held_on_table",
                                            "slack")}
        kw.update(changes)
        return World(**kw)  # type: ignore[arg-type]

    def relaxed_at(self, angle: np.ndarray) -> World:
        """This world with each obstacle (the table, each ball, the trunk itself) asking no
        more than pose ``angle`` (N, 2) keeps from it: a motion clear in it comes no closer
        to any obstacle than that pose is (the obstacles it keeps the clearance from, it
        still must). The resting trunk within the clearance of a table moves away from it."""
        m = self.margins(np.asarray(angle, float)[None])
        st = max(0.0, -float(m.table[0].min()))
        sb = (np.maximum(0.0, -m.balls[0].min(axis=0)) if m.balls.size
              else np.zeros(len(self.balls)))
        sp = max(0.0, -float(m.self_[0].min())) if m.self_.size else 0.0
        if m.pad_self is not None and m.pad_self.size:  # the pads near the trunk's flesh
            sp = max(sp, -float(m.pad_self[0].min()))
        return self.with_(slack=(st, sb, sp))

    # -- evaluation -------------------------------------------------------------------------

    def bodies(self, c: kin.Chain) -> np.ndarray:
        """Centres (K, B, 3): the flesh samples, then the pads' box if any, then the held food
        if any."""
        parts = [mix(self.flesh.mix, c.points)]
        if self.pads is not None:
            parts.append(kin.attached(c, self.model.n - 1, self.pad_centre)[:, None])
        if self.held is not None:
            parts.append(kin.attached(c, self.held.hold - 1, self.held.offset)[:, None])
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

    def margins(self, angles: np.ndarray) -> Margins:
        """Margins of poses (K, N, 2)."""
        return self._evaluate(kin.chain(self.model, angles), grads=False)[0]

    def worst(self, angles: np.ndarray) -> np.ndarray:
        return self.margins(angles).worst()

    def penalty(self, angles: np.ndarray, buffer: float) -> tuple[float, np.ndarray]:
        """Σ max(0, buffer − margin)² over every pose and pair, and its gradient (K, N, 2)."""
        c = kin.chain(self.model, angles)
        _, parts, bodies = self._evaluate(c, grads=True, buffer=buffer)
        value, (g_bodies, g_pairs, g_pads) = parts
        ns = self.flesh.seg.size
        extra = None if self.held is None else (bodies[:, -1], g_bodies[:, -1])
        g_points = mix(self.flesh.mix.T, g_bodies[:, :ns])
        if g_pairs is not None:
            g_points += mix(self.pair_mix.T, g_pairs)
        torque = None
        if g_pads is not None:
            # points of the pads' box (K, E, 3) with gradients: moved by every joint, as P_N,
            # plus the turn of the last segment about it
            at, g_at = g_pads
            g_points[:, -1] += g_at.sum(axis=1)
            torque = kin.cross(at - c.points[:, -1:], g_at).sum(axis=1)
        grad = kin.backprop(c, g_points,
                            *(extra if extra else (None, None)),
                            extra_segment=(self.held.hold - 1) if self.held else 0)
        if torque is not None:
            grad += np.einsum("knaj,kj->kna", c.axes, torque)
        return value, grad

    def _pads(self, c: kin.Chain, bodies: np.ndarray) -> dict[str, np.ndarray]:
        """The pads' box against the table, the balls and the flesh of `pad_self` (K poses):
        distances (before requirements), nearest box points and gradient directions."""
        frames, centre = c.frames[:, -1], bodies[:, self.pad_body]
        corners = c.points[:, -1, None] + np.einsum("kij,vj->kvi", frames, self.pad_corners)
        out: dict[str, np.ndarray] = {}
        out["t"], out["t_at"], out["t_grad"] = box_table(self.table, corners)
        # the balls and the bodies in one call (fewer, larger array operations)
        m = len(self.balls)
        others = np.concatenate([np.broadcast_to(self.centres_o, (c.points.shape[0], m, 3)),
                                 bodies[:, self.pad_self]], axis=1)
        dist, near, unit = box_points(frames, centre, self.pad_half, others)
        out["b"], out["b_at"], out["b_unit"] = dist[:, :m], near[:, :m], unit[:, :m]
        out["q"], out["q_at"], out["q_unit"] = dist[:, m:], near[:, m:], unit[:, m:]
        return out

    def _evaluate(self, c: kin.Chain, grads: bool, buffer: float = 0.0
                  ) -> tuple[Margins, tuple[float, tuple[np.ndarray, np.ndarray | None]],
                             np.ndarray]:
        """Margins, with ``grads`` the penalty and its gradient with respect to the bodies
        (K, B, 3) and to the pairs' differences (K, P, 3), and the bodies (K, B, 3)."""
        bodies = self.bodies(c)  # (K, B, 3)
        r = self.radii
        dt, gt = table_distance(self.table, bodies)
        mt = dt - r - self.req_t
        if self.table.edge_x_m is not None:
            # Against a plane the capsule's lowest point is a sample (z − r is linear along
            # a segment); near the table's edge it can dip between samples.
            mt = mt - self.dip_t * (bodies[..., 0] < self.table.edge_x_m)
        if self.balls:
            diff = bodies[:, :, None, :] - self.centres_o[None, None]
            dist = np.sqrt(np.einsum("kbmj,kbmj->kbm", diff, diff))
            mb = dist - r[None, :, None] - self.radii_o[None, None] - self.req_b
        else:
            mb = np.zeros((bodies.shape[0], bodies.shape[1], 0))
        dp = mix(self.pair_mix, c.points)  # (K, P, 3)
        lp = np.sqrt(np.einsum("kpj,kpj->kp", dp, dp))
        mp = lp - self.pair_radii - self.req_p
        mq = None
        if self.pads is not None:  # the pads' box: its own distances in place of a sphere's
            pb, pads = self.pad_body, self._pads(c, bodies)
            mt[:, pb] = pads["t"] - self.req_t[pb]
            if self.balls:
                mb[:, pb] = pads["b"] - self.radii_o[None] - self.req_b[pb][None]
            mq = pads["q"] - self.radii[self.pad_self] - self.req_q
        margins = Margins(mt, mb, mp, mq)
        if not grads:
            return margins, (0.0, (np.empty(0), None, None)), bodies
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
        gp = None
        if self.pairs.size:
            hp = np.maximum(buffer - mp, 0.0)
            value += float(np.sum(hp * hp))
            gp = (-2 * hp / np.maximum(lp, 1e-12))[..., None] * dp
        g_pads = None
        if self.pads is not None:
            g[:, pb] = 0.0  # the box's gradients act at its own points (g_pads)
            at = [pads["t_at"][:, None]]
            g_at = [-2 * ht[:, pb, None, None] * pads["t_grad"][:, None]]
            if self.balls:
                at.append(pads["b_at"])
                g_at.append(2 * hb[:, pb, :, None] * pads["b_unit"])
            if mq is not None and mq.size:
                hq = np.maximum(buffer - mq, 0.0)
                value += float(np.sum(hq * hq))
                g[:, self.pad_self] -= 2 * hq[..., None] * pads["q_unit"]
                at.append(pads["q_at"])
                g_at.append(2 * hq[..., None] * pads["q_unit"])
            g_pads = (np.concatenate(at, axis=1), np.concatenate(g_at, axis=1))
        return margins, (value, (g, gp, g_pads)), bodies

    def margin_rows(self, angle: np.ndarray) -> np.ndarray:
        """Every margin of one pose (N, 2), flattened: table (B), balls (B·M), self (P), the
        pads against the flesh (Q)."""
        m = self.margins(angle[None])
        rows = [m.table[0], m.balls[0].ravel(), m.self_[0]]
        if m.pad_self is not None:
            rows.append(m.pad_self[0])
        return np.concatenate(rows)

    def margin_jacobian(self, angle: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """d margin / dq (R, 2N) of the ``rows`` of `margin_rows` (infinite rows: zero)."""
        c = kin.chain(self.model, angle[None])
        bodies = self.bodies(c)[0]  # (B, 3)
        nb = bodies.shape[0]
        nm = len(self.balls)
        segs = np.arange(-1, self.model.n)  # P_k moves with joints 0 … k−1
        jp = kin.point_jacobians(c, c.points[0], segs)  # (N+1, 3, 2N)
        jb = np.einsum("sp,pjd->sjd", self.flesh.mix, jp)
        if self.held is not None:
            jh = kin.point_jacobians(c, bodies[-1:], np.array([self.held.hold - 1]))
            jb = np.concatenate([jb, jh])
        ns = self.flesh.seg.size
        if self.pads is not None:  # the box's own rows are set below; a zero row here
            jb = np.concatenate([jb[:ns], np.zeros((1, *jb.shape[1:])), jb[ns:]])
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
        np_ = len(self.pairs)
        p = (r >= nb + nb * nm) & (r < nb + nb * nm + np_)
        if p.any():
            pk = r[p] - nb - nb * nm
            pi, pj = self.pairs[pk, 0], self.pairs[pk, 1]
            d = bodies[pi] - bodies[pj]
            u = d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]
            out[p] = np.einsum("rj,rjd->rd", u, jb[pi] - jb[pj])
        if self.pads is not None:
            pb, pads = self.pad_body, self._pads(c, bodies[None])
            last = np.array([self.model.n - 1])

            def jac(at: np.ndarray) -> np.ndarray:  # d point / dq (G, 3, 2N), on the box
                return kin.point_jacobians(c, at, np.repeat(last, at.shape[0]))

            t = np.flatnonzero(r == pb)
            if t.size:
                out[t] = pads["t_grad"][0] @ jac(pads["t_at"])[0]
            b = np.flatnonzero((r >= nb) & (r < nb + nb * nm) & ((r - nb) // max(nm, 1) == pb))
            if b.size:
                oi = r[b] - nb - pb * nm
                out[b] = -np.einsum("rj,rjd->rd", pads["b_unit"][0, oi], jac(pads["b_at"][0, oi]))
            q = np.flatnonzero(r >= nb + nb * nm + np_)
            if q.size:
                qi = r[q] - nb - nb * nm - np_
                u = pads["q_unit"][0, qi]
                out[q] = np.einsum("rj,rjd->rd", u, jb[self.pad_self[qi]]
                                   - jac(pads["q_at"][0, qi]))
        return out

    # -- between poses ----------------------------------------------------------------------

    def levers(self) -> np.ndarray:
        """(N, B) m: an upper bound on the distance of each body from joint i's pivot P_i, for
        the joints that move it (the arc length along the trunk; 0 for joints that do not)."""
        m, fl = self.model, self.flesh
        arc_p = np.concatenate([[0.0], np.cumsum(m.lengths)])[:-1]  # (N,) P_i's arc
        arcs, segs = fl.arc, np.minimum(fl.seg, m.n - 1)
        if self.pads is not None:  # every point of the box within pad_reach of P_N
            arcs = np.append(arcs, fl.arc[-1] + self.pad_reach)
            segs = np.append(segs, m.n - 1)
        if self.held is not None:
            h = self.held
            arcs = np.append(arcs, arc_p[h.hold - 1] + m.lengths[h.hold - 1]
                             + float(np.linalg.norm(h.offset)))
            segs = np.append(segs, h.hold - 1)
        lever = arcs[None, :] - arc_p[:, None]
        return np.where(np.arange(m.n)[:, None] <= segs[None, :], np.maximum(lever, 0.0), 0.0)

    def travel_bound(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(K, B) m: an upper bound on how far each body travels as the joints move linearly
        from poses ``a`` to ``b`` (K, N, 2): Σ_i (|Δhead_i| + |Δpitch_i|) · lever_i (a point
        turned by an angle about an axis through P_i moves at most angle × its distance)."""
        step = np.abs(np.asarray(b) - np.asarray(a)).sum(axis=2)  # (K, N)
        return step @ self.levers()

    def interval_bound(self, m0: Margins, m1: Margins, travel: np.ndarray) -> np.ndarray:
        """(K,) a lower bound on every margin along the linear joint motions between poses
        whose margins are ``m0`` and ``m1`` and whose bodies travel ``travel`` (K, B): a
        margin changes by at most the travel of its bodies (of both, for a pair), so along a
        motion it stays above (m0 + m1 − travel) / 2."""
        parts = [((m0.table + m1.table - travel) / 2).min(axis=1)]
        if m0.balls.size:
            parts.append(((m0.balls + m1.balls - travel[:, :, None]) / 2).min(axis=(1, 2)))
        if m0.self_.size:
            tp = travel[:, self.pairs[:, 0]] + travel[:, self.pairs[:, 1]]
            parts.append(((m0.self_ + m1.self_ - tp) / 2).min(axis=1))
        if m0.pad_self is not None and m0.pad_self.size and m1.pad_self is not None:
            tq = travel[:, self.pad_body, None] + travel[:, self.pad_self]
            parts.append(((m0.pad_self + m1.pad_self - tq) / 2).min(axis=1))
        return np.min(np.stack(parts), axis=0)

    def take(self, m: Margins, rows: np.ndarray) -> Margins:
        """The margins of poses ``rows`` of ``m``."""
        return Margins(m.table[rows], m.balls[rows], m.self_[rows],
                       None if m.pad_self is None else m.pad_self[rows])

    # -- reports ----------------------------------------------------------------------------

    def explain(self, angle: np.ndarray) -> str:
        """The worst pair of one pose in words: 'P12 12 mm inside the table' or 'P3 4.0 mm
        from P20 (the trunk itself) (10 mm needed)'."""
        margin, a, b = self._worst_pair(angle)
        gap = margin + self.clearance
        if gap < 0:
            return f"{a} {-gap * 1000:.0f} mm into {b}"
        return f"{a} {gap * 1000:.1f} mm from {b} ({self.clearance * 1000:.0f} mm needed)"

    def explain_path(self, angles: np.ndarray) -> str:
        """`explain` of the worst pose of a path (K, N, 2)."""
        return self.explain(angles[int(np.argmin(self.worst(angles)))])

    def describe_worst(self, angle: np.ndarray) -> tuple[float, str]:
        """(margin, what) of the worst pair of one pose (N, 2): e.g. 'P7 and the table'."""
        margin, a, b = self._worst_pair(angle)
        return margin, f"{a} and {b}"

    def _worst_pair(self, angle: np.ndarray) -> tuple[float, str, str]:
        m = self.margins(angle[None])
        ns = self.flesh.seg.size

        def body(k: int) -> str:
            if k == self.pad_body:
                return "the gripper's pads"
            return "the held food" if k >= ns else self.flesh.name(k)

        cands = [(float(m.table[0].min()), body(int(np.argmin(m.table[0]))), "the table")]
        if m.balls.size:
            b, o = np.unravel_index(int(np.argmin(m.balls[0])), m.balls[0].shape)
            cands.append((float(m.balls[0, b, o]), body(int(b)), self.balls[o].name))
        if m.self_.size:
            p = int(np.argmin(m.self_[0]))
            a, b = (self.flesh.name(int(x)) for x in self.pairs[p])
            cands.append((float(m.self_[0, p]), a, f"{b} (the trunk itself)"))
        if m.pad_self is not None and m.pad_self.size:
            q = int(np.argmin(m.pad_self[0]))
            what = int(self.pad_self[q])
            cands.append((float(m.pad_self[0, q]), "the gripper's pads",
                          body(what) + ("" if what >= ns else " (the trunk itself)")))
        return min(cands)
