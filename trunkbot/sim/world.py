"""The kinematic simulator: what the servos did, seen as a trunk in a scene.

It turns present positions (from the emulated or real chain) into the trunk's shape (FK) and
checks the scene, sample by sample:

- **grasp** — a pinch holds the food when the tip's sphere touches it (surfaces within
  ``contact_tol_m``); a wrap when at least ``wrap_contacts`` of the wrapping spheres (the
  trunk's end, ``grasp_points``) are within ``wrap_tol_m`` of it — the trunk closes around the
  food, leaving the gaps the planner keeps so as not to crush it. The food is carried (fixed
  in the frame of ``carry_point``: the tip, or the wrap's middle) from the moment the grip
  starts to rise. With a tip gripper (its finger gaps as read) a pinch holds the food only
  while the fingers are closed on it, and lets go where they open;
- **mouth** — reached when the carried food comes within ``mouth_tol_m`` of the mouth; it is
  eaten (left in the mouth) where the trunk stops pushing it in, or where a tip gripper lets
  go of it there;
- **table** — any sphere sunk into the table (top and near edge) by more than ``table_tol_m``;
- **food** — before the grasp, any sphere sunk into the food deeper than ``pass_tol_m``
  (passing through it).

Input is a telemetry trace: times (T,) s and angles (T, N, 2) rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from trunkbot.behaviors.foods import Table
from trunkbot.model import TrunkModel

GRIP_TOL_M = 0.005  # fingers this much wider than the food still hold it
# The simulator's own holding rule (the planner keeps its copy in trunkbot.behaviors.grasp,
# and asks a margin more; tests/test_world.py checks the two agree): a pinch holds when the
# tip's flesh is within PINCH_HOLD_TOL_M of the food's surface, a wrap when at least
# WRAP_HOLD_CONTACTS of the wrapping points are within WRAP_HOLD_TOL_M of it.
PINCH_HOLD_TOL_M = 0.01
WRAP_HOLD_TOL_M = 0.025
WRAP_HOLD_CONTACTS = 3

LIFT_START_M = 1e-4  # the tip rising this much in one sample starts carrying the food


MOUTH_TOL_M = 0.04  # the food (or a replay's tip) this close to the mouth has reached it


@dataclass(frozen=True)
class SceneSpec:
    """One food item in a scene. Positions in metres, world frame."""

    food_position: np.ndarray  # (3,)
    food_radius_m: float
    mouth: np.ndarray  # (3,)
    table: Table | None = None
    grasp: str = "pinch"  # or "wrap"
    grasp_points: tuple[int, ...] | None = None  # wrap: the wrapping points (default: P_k,
    # k >= 2N/3)
    carry_point: int | None = None  # the point whose frame carries the food (default: tip)
    contact_tol_m: float = PINCH_HOLD_TOL_M  # the same rule as the planner's, so they agree
    wrap_tol_m: float = WRAP_HOLD_TOL_M
    food_length_m: float = 0.0  # a long food's length along x (drawn only)
    wrap_contacts: int = WRAP_HOLD_CONTACTS
    mouth_tol_m: float = MOUTH_TOL_M
    table_tol_m: float = 0.003
    pass_tol_m: float = 0.01


@dataclass
class SceneReport:
    grasped: bool = False
    grasp_t_s: float | None = None
    released_t_s: float | None = None  # the gripper let go of the food (at the mouth, or not)
    reached_mouth: bool = False
    mouth_t_s: float | None = None
    tip_to_food_min_m: float = float("inf")
    tip_to_mouth_min_m: float = float("inf")
    food_to_mouth_min_m: float = float("inf")
    table_contact: str | None = None  # "P20 1.2 cm into the table at t=3.10 s"
    through_food: str | None = None  # "P18 2.1 cm inside the food at t=2.00 s"
    food_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (T, 3)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready; a distance never measured (no grasp, no mouth) is None."""

        def metres(v: float) -> float | None:
            return round(v, 5) if np.isfinite(v) else None

        return {
            "grasped": self.grasped, "grasp_t_s": self.grasp_t_s,
            "released_t_s": self.released_t_s,
            "reached_mouth": self.reached_mouth, "mouth_t_s": self.mouth_t_s,
            "tip_to_food_min_m": metres(self.tip_to_food_min_m),
            "tip_to_mouth_min_m": metres(self.tip_to_mouth_min_m),
            "food_to_mouth_min_m": metres(self.food_to_mouth_min_m),
            "table_contact": self.table_contact, "through_food": self.through_food,
        }


def simulate(model: TrunkModel, times: np.ndarray, angles: np.ndarray, scene: SceneSpec,
             gripper: tuple[np.ndarray, np.ndarray] | None = None) -> SceneReport:
    """Replay a trace through the scene; see the module docstring for the rules.

    ``gripper`` (times s, finger gaps m): with a tip gripper a pinch holds the food only while
    the fingers are closed on it (gap at most its width + ``GRIP_TOL_M``); opened, they let go.
    """
    report = SceneReport()
    radii = model.radii
    if scene.grasp == "wrap":
        holding = np.zeros(model.n + 1, dtype=bool)
        holding[list(scene.grasp_points or range((2 * model.n) // 3, model.n + 1))] = True
        tol, needed = scene.wrap_tol_m, scene.wrap_contacts
    else:
        holding = np.arange(model.n + 1) == model.n
        tol, needed = scene.contact_tol_m, 1
    food = np.asarray(scene.food_position, dtype=float).copy()
    attach: np.ndarray | None = None  # food position in the tip frame, once lifted
    last_tip_z: float | None = None
    carry = model.n if scene.carry_point is None else int(scene.carry_point)
    path = np.empty((len(times), 3))
    pinch_grip = gripper is not None and scene.grasp != "wrap"
    for k, (t, q) in enumerate(zip(times, angles, strict=True)):
        closed_on = True
        if pinch_grip:
            assert gripper is not None
            j = int(np.searchsorted(gripper[0], t, side="right")) - 1
            gap = float(gripper[1][j]) if j >= 0 else math.inf
            closed_on = gap <= 2 * scene.food_radius_m + GRIP_TOL_M
            if attach is not None and not closed_on and not report.reached_mouth:
                report.released_t_s = float(t)
                if report.food_to_mouth_min_m <= scene.mouth_tol_m:
                    # let go at the mouth: eaten there (it stays, and is no obstacle)
                    report.reached_mouth, report.mouth_t_s = True, float(t)
                else:
                    attach = None  # the fingers opened: the food stays where it is
        pose = model.pose(q)
        pts = pose.points
        tip = pts[-1]
        carrier = pts[carry]
        carrier_frame = pose.frames[carry - 1]
        if attach is not None and not report.reached_mouth:
            food = carrier + carrier_frame @ attach
        gap = np.linalg.norm(pts - food, axis=1) - radii - scene.food_radius_m
        if attach is None:
            depth = -gap.min()
            if depth > scene.pass_tol_m and report.through_food is None:
                i = int(np.argmin(gap))
                report.through_food = (f"P{i} {depth * 100:.1f} cm inside the food at "
                                       f"t={t:.2f} s")
            touching = np.count_nonzero(holding & (gap <= tol)) >= needed and closed_on
            if touching and not report.grasped and report.released_t_s is None:
                report.grasped, report.grasp_t_s = True, float(t)
            # The food stays where it lies while the trunk closes on it and goes with the
            # trunk from the moment the grip starts to rise.
            if report.grasped and touching and last_tip_z is not None and \
                    tip[2] > last_tip_z + LIFT_START_M:
                attach = carrier_frame.T @ (food - carrier)
        if scene.table is not None and report.table_contact is None:
            below = -scene.table.clearance(pts, radii)
            if below.max() > scene.table_tol_m:
                i = int(np.argmax(below))
                report.table_contact = (f"P{i} {below[i] * 100:.1f} cm into the table at "
                                        f"t={t:.2f} s")
        report.tip_to_food_min_m = min(report.tip_to_food_min_m,
                                       float(np.linalg.norm(tip - food)))
        report.tip_to_mouth_min_m = min(report.tip_to_mouth_min_m,
                                        float(np.linalg.norm(tip - scene.mouth)))
        if attach is not None and not report.reached_mouth:
            d = float(np.linalg.norm(food - scene.mouth))
            # Eaten where the trunk stops pushing it in: inside the tolerance, at the sample
            # after which it would come out again (or at the end of the motion).
            if report.food_to_mouth_min_m <= scene.mouth_tol_m and (
                    d > report.food_to_mouth_min_m):
                report.reached_mouth, report.mouth_t_s = True, float(t)
                food = path[k - 1]
            report.food_to_mouth_min_m = min(report.food_to_mouth_min_m, d)
        path[k] = food
        last_tip_z = float(tip[2])
    if not report.reached_mouth and report.food_to_mouth_min_m <= scene.mouth_tol_m:
        report.reached_mouth, report.mouth_t_s = True, float(times[-1])
    report.food_path = path
    return report
