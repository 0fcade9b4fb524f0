"""Grasp goals: where the trunk's points must go to pinch or wrap a food (THESIS.md §2, §5).

- Pinch from above: the tip first goes to a point above the food, then comes down onto it; the
  grasp point puts the tip's flesh sphere on the top of the food (touching, not through it).
- Wrap from the side: three points of the trunk — P14, P17, P20 on the thesis trunk, the same
  fractions 14/20, 17/20, 20/20 of another — go to three goals around the food at once.

The thesis's own goals (`thesis_wrap_goals`, §5 read in trunkbot's frame) sit 2–2.5 food radii
away in a horizontal ring, clockwise seen from above for food on the left. Read literally they
ask the trunk for the impossible: on the thesis trunk the three segments between P14 and P17
are 7 cm long while Q1 and Q2 are 5 radii (20 cm for an apple) apart, and the ring ignores the
trunk's own thickness (the flesh spheres at P14…P20 are 3–5 cm), so some spheres must cut into
the food or the table. A solver chasing goals that cannot all be met trades one error against
another from iteration to iteration — the shaking the thesis reports.

`wrap_goals` keeps the thesis's arrangement — the same three points, the middle one (Q2) on the
side of the food away from the wrap's start, the order clockwise seen from above for food on the
left, mirrored for the right — but places each goal where the trunk can put it: on a circle of
radius r + w_k + gap around the food (w_k: the flesh radius at that point), spaced by what the
segments between the points can span (a taut chord), and raised clear of the table. All three
are met at once, so the solver converges without trading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trunkbot.behaviors.foods import Table
from trunkbot.ik import Goal
from trunkbot.model import TrunkModel

WRAP_FRACTIONS = (14 / 20, 17 / 20, 20 / 20)  # THESIS.md (3.8): P14, P17, P20 of 20
CHORD_SLACK = 0.92  # goals a little closer than the segments between them are long: no strain
# The thesis's angular spacing of Q1→Q2 and Q2→Q3 around the food, the most we spread ours.
THESIS_SPAN_12 = math.degrees(math.atan2(2.5, 2.0)) + 90.0  # 141.3°
THESIS_SPAN_23 = 180.0 - math.degrees(math.atan2(0.5, 1.8)) - 90.0  # 74.5°
# When a grasp holds its food: the same rule as the kinematic simulator (trunkbot.sim.world),
# so that a plan the planner accepts is one the simulator sees grasped. A pinch: the tip's
# flesh within PINCH_HOLD_TOL_M of the food's surface; a wrap: at least WRAP_HOLD_CONTACTS of
# the wrapping points (`contact_points`) within WRAP_HOLD_TOL_M of it.
PINCH_HOLD_TOL_M = 0.01
WRAP_HOLD_TOL_M = 0.025
WRAP_HOLD_CONTACTS = 3
# The planner asks this much more (tolerances this much tighter): the simulator picks the food
# up only once the grip rises, and a grip that barely touches lets go while it starts to rise.
PLAN_HOLD_MARGIN_M = 0.005


def side_of(position: np.ndarray) -> str:
    """THESIS.md §2: food left of the midline (y > 0) is taken from the left (y = 0: left)."""
    return "left" if float(position[1]) >= 0.0 else "right"


def _mirror_y(v: np.ndarray, side: str) -> np.ndarray:
    out = np.array(v, dtype=float, copy=True)
    if side == "right":
        out[..., 1] *= -1.0
    return out


def wrap_points(n: int) -> tuple[int, int, int]:
    """The three point indices that wrap (P14, P17, P20 for N = 20), increasing, last = tip."""
    k = [max(1, min(n, round(f * n))) for f in WRAP_FRACTIONS]
    k[2] = n
    k[1] = min(max(k[1], k[0] + 1), n - 1) if n >= 3 else k[1]
    k[0] = min(k[0], k[1] - 1) if n >= 3 else k[0]
    return k[0], k[1], k[2]


def thesis_wrap_goals(model: TrunkModel, position: np.ndarray, radius_m: float, side: str
                      ) -> list[Goal]:
    """THESIS.md §5 literally, in trunkbot's frame: Q1 = p + r(2, 2.5, 0),
    Q2 = p + r(0, −2.1, 0), Q3 = p + r(−1.8, −0.5, 0), mirrored (y) for food on the right."""
    p = np.asarray(position, dtype=float)
    offsets = np.array([[2.0, 2.5, 0.0], [0.0, -2.1, 0.0], [-1.8, -0.5, 0.0]]) * radius_m
    ks = wrap_points(model.n)
    return [Goal(k, p + _mirror_y(o, side)) for k, o in zip(ks, offsets, strict=True)]


def _span(ra: float, rb: float, chord: float, cap_deg: float) -> float:
    """The angle (rad) between two points on circles ra, rb around the food ``chord`` apart."""
    cos = (ra * ra + rb * rb - chord * chord) / (2 * ra * rb)
    return min(math.acos(max(-1.0, min(1.0, cos))), math.radians(cap_deg))


@dataclass(frozen=True)
class WrapLayout:
    """Our wrap goals and what they were built from (for pictures and tests)."""

    goals: list[Goal]
    radii_m: tuple[float, float, float]  # distance of each goal from the food's centre axis
    angles_deg: tuple[float, float, float]  # bearing of each goal around the food (x = 0°)


def wrap_layout(model: TrunkModel, position: np.ndarray, radius_m: float, side: str,
                table: Table | None = None, gap_m: float = 0.004,
                table_gap_m: float | None = None) -> WrapLayout:
    """Feasible thesis-shaped wrap goals (see the module docstring); ``table_gap_m`` (default
    ``gap_m``): how far above the table top the wrapping flesh stays."""
    p = np.asarray(position, dtype=float)
    ks = wrap_points(model.n)
    w = model.radii
    ring = [radius_m + float(w[k]) + gap_m for k in ks]
    seg = np.concatenate([[0.0], np.cumsum(model.lengths)])
    chord12 = CHORD_SLACK * float(seg[ks[1]] - seg[ks[0]])
    chord23 = CHORD_SLACK * float(seg[ks[2]] - seg[ks[1]])
    d12 = _span(ring[0], ring[1], chord12, THESIS_SPAN_12)
    d23 = _span(ring[1], ring[2], chord23, THESIS_SPAN_23)
    # For food on the left: the middle point on the food's right (-90°, where the thesis puts
    # Q2), the first ahead of it, the tip behind it: clockwise seen from above.
    bearings = [-math.pi / 2 + d12, -math.pi / 2, -math.pi / 2 - d23]
    goals = []
    for k, rr, b in zip(ks, ring, bearings, strict=True):
        off = np.array([rr * math.cos(b), rr * math.sin(b), 0.0])
        g = p + _mirror_y(off, side)
        if table is not None and (table.edge_x_m is None or g[0] >= table.edge_x_m - w[k]):
            lift = gap_m if table_gap_m is None else table_gap_m
            g[2] = max(g[2], table.top_z_m + float(w[k]) + lift)  # the flesh stays on top
        goals.append(Goal(k, g))
    sign = 1.0 if side == "left" else -1.0
    return WrapLayout(goals, (ring[0], ring[1], ring[2]),
                      tuple(sign * math.degrees(b) for b in bearings))  # type: ignore[arg-type]


def wrap_goals(model: TrunkModel, position: np.ndarray, radius_m: float, side: str,
               table: Table | None = None, gap_m: float = 0.004,
               table_gap_m: float | None = None) -> list[Goal]:
    return wrap_layout(model, position, radius_m, side, table, gap_m, table_gap_m).goals


def lifted(goals: list[Goal], lift_m: float) -> list[Goal]:
    """The same goals raised by ``lift_m`` (THESIS.md §5: raise the food, recompute, solve)."""
    up = np.array([0.0, 0.0, lift_m])
    return [Goal(g.point, g.position + up) for g in goals]


def pinch_goals(model: TrunkModel, position: np.ndarray, radius_m: float, approach_m: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """(above, grasp) tip targets (3,) m: the tip's flesh sphere resting on top of the food,
    and ``approach_m`` higher for the way down."""
    top = np.asarray(position, dtype=float) + np.array([0.0, 0.0, radius_m + model.radii[-1]])
    return top + np.array([0.0, 0.0, approach_m]), top


def from_above(model: TrunkModel, tip_at: np.ndarray) -> list[Goal]:
    """Tip goals for a pinch from above: the tip at ``tip_at`` and the point two segments
    back straight above it, so the last two segments come down vertically onto the food."""
    k = max(1, model.n - 2)
    rise = 0.98 * float(model.lengths[k:].sum())  # a hair short of straight: no strain
    tip_at = np.asarray(tip_at, dtype=float)
    return [Goal(k, tip_at + np.array([0.0, 0.0, rise])), Goal(model.n, tip_at)]


def contact_points(model: TrunkModel, grasp: str) -> np.ndarray:
    """Indices of the points whose flesh may touch the food they grasp (pinch: the tip; wrap:
    from the first wrap point to the tip)."""
    if grasp == "pinch":
        return np.array([model.n])
    k1 = wrap_points(model.n)[0]
    return np.arange(k1, model.n + 1)


@dataclass(frozen=True)
class Hold:
    """Whether a pose holds its food (`holds`), and the gaps (m) from each grasping point's
    flesh to the food's surface (< 0: pressed in)."""

    grasp: str
    points: np.ndarray  # (K,) point indices (`contact_points`)
    gaps_m: np.ndarray  # (K,)
    tol_m: float
    needed: int

    @property
    def touching(self) -> int:
        return int(np.count_nonzero(self.gaps_m <= self.tol_m))

    @property
    def holds(self) -> bool:
        return self.touching >= self.needed

    def describe(self) -> str:
        k = int(np.argmin(self.gaps_m))
        names = (f"P{self.points[0]}" if self.points.size == 1
                 else f"P{self.points[0]}–P{self.points[-1]}")
        return (f"{self.touching} of {names} within {self.tol_m * 1000:.0f} mm of its surface "
                f"({self.needed} needed; the closest, P{self.points[k]}, "
                f"{self.gaps_m[k] * 1000:.1f} mm away)")


def hold_check(model: TrunkModel, angles: np.ndarray, grasp: str, food_at: np.ndarray,
               radius_m: float, margin_m: float = 0.0) -> Hold:
    """Does the pose ``angles`` hold a food of ``radius_m`` centred at ``food_at``? (The
    simulator's rule: see PINCH_HOLD_TOL_M, WRAP_HOLD_TOL_M, WRAP_HOLD_CONTACTS; with
    ``margin_m`` the tolerances are that much tighter.)"""
    ks = contact_points(model, grasp)
    pts = model.fk(angles)[ks]
    gaps = np.linalg.norm(pts - np.asarray(food_at, dtype=float), axis=1) \
        - model.radii[ks] - radius_m
    if grasp == "pinch":
        return Hold(grasp, ks, gaps, PINCH_HOLD_TOL_M - margin_m, 1)
    return Hold(grasp, ks, gaps, WRAP_HOLD_TOL_M - margin_m, min(WRAP_HOLD_CONTACTS, ks.size))
