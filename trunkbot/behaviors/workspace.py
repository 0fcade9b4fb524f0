"""The feeding workspace as poses with their load: what a trunk's servos must hold.

`sample_workspace` plans every feed of a set of placements (the shipped scenes and the feeding
benchmark's grid of food positions, relative to the trunk's length) with the public planner
(`plan_feed`) as a feed plans it — preferring the paths the trunk's servos hold, but not
refusing one that they do not — and keeps every ``every``-th sample of each motion: the pose,
the food held at that moment (kg) and where its centre is. The servo sizing
(`trunkbot.behaviors.sizing`) and anything else that asks "what must this trunk hold?" read
these samples; placements the planner refuses (out of reach, no
path) are counted and named, not sampled.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from trunkbot.behaviors.feeding import FeedOptions, FeedPlan, plan_feed
from trunkbot.behaviors.foods import FoodBook, builtin_scenes, load_foods, load_scene
from trunkbot.errors import TrunkbotError
from trunkbot.model import TrunkModel

log = logging.getLogger(__name__)

SAMPLE_EVERY = 5
GRASP_POSES = ("grasp", "wrapped")  # the key pose at which the food is taken
# The feeding benchmark's grid of food centres (benchmarks/feeding.py: GRID_X, GRID_Y, GRID_Z),
# in units of the trunk's length L, every food at every point. One side only: the trunk and the
# planner's side rule are symmetric about y = 0, so y = -0.25 L loads the servos as y = 0.25 L.
GRID_X = (0.2, 0.3, 0.4, 0.5, 0.6)
GRID_Y = (0.0, 0.25)
GRID_Z = (-0.45, -0.6, -0.75, -0.9)
THESIS_LENGTH_M = 0.8277  # the thesis trunk's length (the default trunk_length_m)


@dataclass(frozen=True)
class Placement:
    """One feed to plan: ``kind`` from a built-in scene (``scene``) or at ``position_m``.
    ``grid``: a point of the benchmark's grid, which a trunk may be unable to hold (the sizing
    then leaves it out and says so); the scenes and the user's own placements must be held."""

    kind: str
    scene: str | None = None
    position_m: tuple[float, float, float] | None = None
    grid: bool = False

    def describe(self) -> str:
        if self.scene is not None:
            return f"{self.kind} on the {self.scene} scene"
        x, y, z = self.position_m or (0.0, 0.0, 0.0)
        return f"{self.kind} at ({x:.2f}, {y:.2f}, {z:.2f}) m"


@dataclass
class Workspace:
    """Samples of every planned placement. Shapes: ``angles`` (S, N, 2) rad, ``payload_kg``
    (S,), ``payload_at`` (S, 3) m (zeros while nothing is held); ``where[s]`` indexes
    ``placements`` and ``t_s[s]`` is the sample's time in its motion."""

    angles: np.ndarray
    payload_kg: np.ndarray
    payload_at: np.ndarray
    t_s: np.ndarray
    where: np.ndarray
    placements: list[Placement]
    refused: list[tuple[Placement, str]] = field(default_factory=list)

    @property
    def size(self) -> int:
        return int(self.angles.shape[0])

    def describe_sample(self, s: int) -> dict[str, object]:
        p = self.placements[int(self.where[s])]
        return {"placement": p.describe(), "food": p.kind, "t_s": round(float(self.t_s[s]), 3),
                "holding_kg": round(float(self.payload_kg[s]), 4)}


def default_placements(foods: FoodBook | None = None, kinds: list[str] | None = None,
                       grid: bool = True, trunk_length_m: float = THESIS_LENGTH_M,
                       ) -> list[Placement]:
    """Every kind of every built-in scene, then (``grid``) every kind at every point of the
    benchmark's grid for a trunk ``trunk_length_m`` long."""
    foods = foods or load_foods()
    wanted = kinds or list(foods.foods)
    out: list[Placement] = []
    for path in builtin_scenes():
        scene = load_scene(path)
        for kind in dict.fromkeys(it.kind for it in scene.items):
            if kind in wanted:
                out.append(Placement(kind, scene=path.stem))
    if grid:
        for kind in wanted:
            out += [Placement(kind, position_m=(round(trunk_length_m * x, 6),
                                                round(trunk_length_m * y, 6),
                                                round(trunk_length_m * z, 6)), grid=True)
                    for x in GRID_X for y in GRID_Y for z in GRID_Z]
    return out


def _held(plan: FeedPlan, times: np.ndarray) -> np.ndarray:
    taken = [k.t_s for k in plan.key_poses if k.name in GRASP_POSES]
    start = taken[0] if taken else plan.eaten_s
    return (times >= start) & (times <= plan.eaten_s)


def sample_workspace(model: TrunkModel, placements: list[Placement],
                     foods: FoodBook | None = None, every: int = SAMPLE_EVERY) -> Workspace:
    """Plan each placement as a feed would (the planner prefers paths the servos hold; the
    load check only warns) and keep every ``every``-th sample."""
    foods = foods or load_foods()
    options = FeedOptions(load_check="warn")
    chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]] = []
    refused: list[tuple[Placement, str]] = []
    for k, p in enumerate(placements):
        try:
            if p.scene is not None:
                plan = plan_feed(model, p.kind, scene=load_scene(p.scene), options=options,
                                 foods=foods)
            else:
                plan = plan_feed(model, p.kind, np.array(p.position_m), options=options,
                                 foods=foods)
        except TrunkbotError as exc:
            log.info("workspace: %s refused: %s", p.describe(), exc)
            refused.append((p, str(exc)))
            continue
        traj = plan.trajectory
        idx = np.arange(0, traj.times.size, max(1, every))
        held = _held(plan, traj.times[idx])
        at = np.nan_to_num(np.asarray(plan.food_m, dtype=float)[idx])
        chunks.append((traj.angles[idx], np.where(held, plan.food.mass_kg, 0.0),
                       np.where(held[:, None], at, 0.0), traj.times[idx], k))
    n = model.n
    if not chunks:
        return Workspace(np.zeros((0, n, 2)), np.zeros(0), np.zeros((0, 3)), np.zeros(0),
                         np.zeros(0, dtype=int), placements, refused)
    return Workspace(
        angles=np.concatenate([c[0] for c in chunks]),
        payload_kg=np.concatenate([c[1] for c in chunks]),
        payload_at=np.concatenate([c[2] for c in chunks]),
        t_s=np.concatenate([c[3] for c in chunks]),
        where=np.concatenate([np.full(c[0].shape[0], c[4]) for c in chunks]),
        placements=placements, refused=refused,
    )
