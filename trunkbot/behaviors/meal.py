"""Eat every item of a scene in turn (`trunkbot plan all` / `feed all`).

The items are eaten in the scene file's order. Each feed is planned in the scene as it is
then: the items eaten before it are gone, every other item (refused ones too: they stay on the
table) is an obstacle. An item that cannot be fed (out of reach, no clear path, ...) is
reported with its reason and left on the table; the others are still planned. Every feed
starts and ends at rest, so the planned feeds play one after another as one motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from trunkbot.behaviors.feeding import FeedOptions, FeedPlan, plan_feed
from trunkbot.behaviors.foods import FoodBook, Scene, check_scene, load_foods
from trunkbot.errors import PlanError, UsageError
from trunkbot.model import TrunkModel
from trunkbot.motion import keyframes as kf
from trunkbot.motion.trajectory import Phase, Trajectory


@dataclass
class Course:
    """One item of the meal: its plan, or why it has none."""

    index: int  # in the scene's items
    kind: str
    position_m: np.ndarray  # (3,)
    plan: FeedPlan | None = None
    error: str | None = None
    reason: str | None = None
    start_s: float = 0.0  # when its feed starts in the meal's trajectory

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"index": self.index, "food": self.kind,
                               "food_m": [round(float(v), 6) for v in self.position_m],
                               "ok": self.plan is not None}
        if self.plan is None:
            out.update({"error": self.error, "reason": self.reason})
        else:
            out.update({"start_s": round(self.start_s, 6),
                        "duration_s": round(self.plan.duration_s, 6),
                        "grasp": self.plan.grasp, "side": self.plan.side,
                        "min_clearance_m": self.plan.min_clearance_m,
                        "warnings": self.plan.warnings})
        return out


@dataclass
class Meal:
    courses: list[Course]
    trajectory: Trajectory | None  # the planned feeds one after another (None: none planned)
    warnings: list[str] = field(default_factory=list)

    @property
    def planned(self) -> list[Course]:
        return [c for c in self.courses if c.plan is not None]

    def to_json(self) -> dict[str, Any]:
        return {"ok": all(c.plan is not None for c in self.courses),
                "planned": len(self.planned), "items": [c.to_json() for c in self.courses],
                "duration_s": self.trajectory.duration_s if self.trajectory else 0.0}


def plan_meal(model: TrunkModel, scene: Scene, options: FeedOptions | None = None,
              foods: FoodBook | None = None, keys: kf.KeyframeSet | None = None) -> Meal:
    """Plan eating every item of ``scene`` in turn (see the module docstring)."""
    opt = options or FeedOptions()
    foods = foods or load_foods()
    keys = keys or kf.load_keyframes()
    check_scene(scene, foods)
    if not scene.items:
        raise UsageError(f"{scene.source}: the scene has no items to eat")
    eaten: set[int] = set()
    courses = []
    for k, item in enumerate(scene.items):
        left = tuple((it.kind, it.position_m) for j, it in enumerate(scene.items)
                     if j != k and j not in eaten)
        course = Course(k, item.kind, np.asarray(item.position_m, float))
        try:
            course.plan = plan_feed(model, item.kind, item.position_m, scene,
                                    FeedOptions(**{**opt.__dict__, "others": left}),
                                    foods=foods, keys=keys)
            eaten.add(k)
        except PlanError as exc:
            course.error, course.reason = str(exc), exc.reason
        courses.append(course)
    parts = []
    t = 0.0
    for c in courses:
        if c.plan is None:
            continue
        c.start_s = t
        traj = c.plan.trajectory
        t += traj.duration_s
        # phases named after the item, so that each feed's scenes can be found
        parts.append(replace(traj, phases=tuple(
            Phase(f"{c.kind}#{c.index} {p.name}", p.start_s, p.end_s) for p in traj.phases)))
    return Meal(courses, Trajectory.concatenate(parts) if parts else None)
