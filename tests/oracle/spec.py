"""`TrunkSpec`: the numbers of one trunk the independent checks need, as plain arrays.

Built from trunkbot's validated config (`spec_from_config`) in the process that owns the
config; plain numpy after that, so worker processes importing another trunkbot tree (a
baseline planner) can use it unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_CLEARANCE_M = 0.010  # issue #9: `planning.clearance_m` when the config has none


@dataclass(frozen=True)
class TrunkSpec:
    name: str
    lengths: np.ndarray  # (N,) m, segment i from P_i to P_(i+1)
    radii: np.ndarray  # (N+1,) m, flesh radius at P_i
    base_position: np.ndarray  # (3,) m
    tilt_rad: float  # the straight trunk's angle from straight down, toward +x
    limits: np.ndarray  # (N, 2, 2) rad [joint, head|pitch, min|max]
    velocity: np.ndarray  # (N, 2) rad/s
    acceleration: np.ndarray  # (N, 2) rad/s²
    clearance_m: float
    head_centres: np.ndarray  # (H, 3) m, the elephant's head/body spheres (may be empty)
    head_radii: np.ndarray  # (H,) m
    rate_hz: float
    mouth: np.ndarray  # (3,) m
    rest: np.ndarray  # (N, 2) rad, the keyframes' rest pose
    gripper_opening_m: float | None = None  # the tip gripper's pads fully open (None: none)

    @property
    def n(self) -> int:
        return int(self.lengths.shape[0])

    @property
    def length(self) -> float:
        return float(self.lengths.sum())


def spec_from_config(cfg, rest: np.ndarray) -> TrunkSpec:
    """From a `trunkbot.config.TrunkConfig` (and the rest pose (N, 2) rad it starts from)."""
    from trunkbot.motion.timing import joint_limits  # the servo models' speeds: data, not planning

    lim = joint_limits(cfg)
    planning = getattr(cfg, "planning", None)
    clearance = getattr(planning, "clearance_m", None) if planning is not None else None
    head = tuple(getattr(cfg, "head", ()) or ())
    return TrunkSpec(
        name=cfg.name,
        lengths=np.array(cfg.lengths_m, dtype=float),
        radii=np.array(cfg.radii_m, dtype=float),
        base_position=np.array(cfg.base_position_m, dtype=float),
        tilt_rad=float(cfg.base_tilt_rad),
        limits=np.array(cfg.limits_rad, dtype=float),
        velocity=np.array(lim.velocity, dtype=float),
        acceleration=np.array(lim.acceleration, dtype=float),
        clearance_m=DEFAULT_CLEARANCE_M if clearance is None else float(clearance),
        head_centres=np.array([h.center_m for h in head], dtype=float).reshape(-1, 3),
        head_radii=np.array([h.radius_m for h in head], dtype=float),
        rate_hz=float(cfg.bus.rate_hz),
        mouth=np.array(cfg.mouth_m, dtype=float),
        rest=np.array(rest, dtype=float),
        gripper_opening_m=(None if getattr(cfg, "gripper", None) is None
                           else float(cfg.gripper.opening_m)),
    )


def load_spec(path: str | None = None) -> TrunkSpec:
    """The spec of a trunk config file (None: the default trunk), with the keyframes' rest."""
    import trunkbot
    from trunkbot.motion.keyframes import load_keyframes

    trunk = trunkbot.load(path)
    return spec_from_config(trunk.model.config, load_keyframes().rest_pose(trunk.model))


def degrees(x: float) -> float:
    return math.degrees(x)
