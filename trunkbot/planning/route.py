"""A planned route: the geometric part of a feed, before timing.

Both planners (`phases`, the default, and `keyframe_route`, the thesis baseline) produce one;
`trunkbot.behaviors.feeding` times and checks it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from trunkbot.behaviors.foods import Food, Scene
from trunkbot.model import TrunkModel
from trunkbot.motion import keyframes as kf

SCENES = ("rest->food", "food->mouth", "mouth->rest")


@dataclass
class Part:
    """One timed stretch: it starts and ends at rest. ``poses``: the key poses of a blended
    path (baseline) or the waypoints of an optimised one; ``scene``: its scene's name."""

    scene: str
    poses: list[np.ndarray]
    curve: str = "linear"  # optimised: "linear" (PCHIP through the poses) or "spline"


@dataclass
class Request:
    """What to plan: everything the behaviour chose (which grasp, side, keyframes)."""

    model: TrunkModel
    food: Food
    position: np.ndarray  # (3,) the food's centre, m
    scene: Scene
    grasp: str
    side: str
    seq: kf.KeySequence
    keys: kf.KeyframeSet
    rest: np.ndarray  # (N, 2)
    mouth: np.ndarray  # (3,)
    mouth_mode: str
    method: str
    distances: object  # foods.GraspDistances
    others: list[tuple[str, np.ndarray, float]] = field(default_factory=list)  # items left
    # whether the servos hold poses (K, N, 2), with (payload_kg, payload_at (K, 3) m) of food
    # or nothing held (the behaviour's static load check): every leg prefers a seed whose
    # path they hold
    holds: Callable[..., bool] | None = None
    # legs already planned for this request (`phases._leg`: the way back to rest may plan
    # the same legs again through another last stop)
    legs: dict = field(default_factory=dict, repr=False)


@dataclass
class Route:
    parts: list[Part]
    key_poses: list[tuple[str, int, np.ndarray]]  # (name, scene index, angles)
    q_grasp: np.ndarray
    grasp_error_m: float
    reach_ok: bool
    mouth_ok: bool
    q_mouth: np.ndarray
    hold: int
    offset: np.ndarray
    blended: bool  # True: parts are blended key poses (baseline); False: waypoints
    tried: list[str] = field(default_factory=list)
    reason: str | None = None  # why not, when reach_ok is False
    worlds: object = None  # phases.Worlds: what each stretch keeps clear of (optimised)
    # the resting trunk within the clearance (not touching): its smallest clearance at rest
    # (m) and what it is close to, in words; the feed moves clear first and settles back last
    rest_clearance_m: float | None = None
    rest_note: str = ""
