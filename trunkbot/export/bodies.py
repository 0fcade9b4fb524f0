"""The trunk and its scene as rigid bodies: what the MJCF and URDF exports and the physics share.

Body i is segment i (P_i -> P_(i+1)). Its frame is R_i at the zero pose: origin at P_i, +z
along the segment, and it hangs from body i-1 at (0, 0, l_(i-1)) (body 0 from the world at the
base position, rotated by R_B). Its two hinges sit at the origin: ``jI_head`` about y, then
``jI_pitch`` about x of the frame the head hinge turned, which is DESIGN.md's
``R_i = R_(i-1) Ry(head_i) Rx(pitch_i)``.

Masses come from the static load check's mass model (`trunkbot.behaviors.load.segment_masses`:
the joint's two servos plus frame and skin), lumped at the segment's middle as there. The
inertia is a solid cylinder of half the flesh radius and the segment's length (the servos and
the frame sit near the axis; the skin is light).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.behaviors.load import segment_masses, servo_mass_kg
from trunkbot.config import TrunkConfig
from trunkbot.gripper_geometry import pad_geometry
from trunkbot.model import base_rotation
from trunkbot.sim.motor import MotorParams, motor_params

TRUNK_FRICTION = 1.0  # rubbery skin on fruit
TABLE_FRICTION = 0.6
FOOD_FRICTION = 0.8
TABLE_HALF_M = 1.0  # the table slab's half size where the scene gives no bound


@dataclass(frozen=True)
class Gripper:
    """A parallel gripper at the tip (P_N): two finger pads on slides along the last
    segment's y axis, driven by one servo through a linkage that keeps them symmetric. At
    ``closed_rad`` the pads touch, at ``open_rad`` they are ``opening_m`` apart, linear in
    between (`trunkbot.config.GripperConfig`). The pads reach ``length_m`` beyond P_N along
    the segment: past the centre of a food the tip rests on (a pinch puts the tip's sphere on
    top of the food), short of the table under it. Their dimensions are
    `trunkbot.gripper_geometry`'s, which the planner's collision model reads too."""

    model: str
    mass_kg: float  # servo and fingers; the pads carry FINGER_MASS_SHARE of it
    open_rad: float
    closed_rad: float
    length_m: float
    opening_m: float
    motor: MotorParams
    pad_m: tuple[float, float]  # (depth along x, thickness along y) of each pad

    @property
    def metres_per_rad(self) -> float:
        """How far each pad slides per radian of the servo toward open (< 0 if the servo
        opens toward smaller angles)."""
        return 0.5 * self.opening_m / (self.open_rad - self.closed_rad)


FINGER_MASS_SHARE = 0.1  # each pad's share of the gripper's mass (the servo sits on the tip)


@dataclass(frozen=True)
class TrunkBodies:
    """Shapes (N = joints): lengths (N,) m, radii (N+1,) m, masses (N,) kg,
    inertias (N, 3) kg·m² (diagonal, about the segment's middle), limits (N, 2, 2) rad,
    motors[i][0|1] the head/pitch servo's actuator figures."""

    name: str
    lengths: np.ndarray
    radii: np.ndarray
    base_position: np.ndarray
    base_rotation: np.ndarray  # (3, 3), columns the base frame's axes
    masses: np.ndarray
    inertias: np.ndarray
    limits: np.ndarray
    motors: tuple[tuple[MotorParams, MotorParams], ...]
    gripper: Gripper | None = None

    @property
    def n(self) -> int:
        return int(self.lengths.shape[0])


@dataclass(frozen=True)
class FoodBody:
    name: str
    kind: str
    position: np.ndarray  # (3,) m
    radius_m: float
    mass_kg: float


@dataclass(frozen=True)
class SceneBodies:
    table_top_z_m: float
    table_edge_x_m: float | None  # None: a floor
    foods: tuple[FoodBody, ...]


def trunk_bodies(cfg: TrunkConfig) -> TrunkBodies:
    lengths = np.asarray(cfg.lengths_m, dtype=float)
    radii = np.asarray(cfg.radii_m, dtype=float)
    masses = segment_masses(cfg)
    r = radii[:-1] / 2.0
    side = masses * (3.0 * r * r + lengths * lengths) / 12.0
    inertias = np.stack([side, side, masses * r * r / 2.0], axis=1)
    motors = tuple((motor_params(cfg.servo(i, "head").model),
                    motor_params(cfg.servo(i, "pitch").model)) for i in range(cfg.n_joints))
    g = getattr(cfg, "gripper", None)
    gripper = None
    if g is not None:
        pads = pad_geometry(float(radii[-1]), float(g.opening_m))
        gripper = Gripper(model=str(g.model),
                          # the config's gripper mass (servo and fingers), as the load model
                          mass_kg=float(getattr(g, "mass_kg", servo_mass_kg(str(g.model)))),
                          open_rad=float(np.radians(g.open_deg)),
                          closed_rad=float(np.radians(g.closed_deg)),
                          length_m=pads.length_m, opening_m=pads.opening_m,
                          motor=motor_params(str(g.model)),
                          pad_m=(pads.depth_m, pads.thickness_m))
    return TrunkBodies(name=cfg.name, lengths=lengths, radii=radii,
                       base_position=np.asarray(cfg.base_position_m, dtype=float),
                       base_rotation=base_rotation(cfg.base_tilt_rad), masses=masses,
                       inertias=inertias, limits=np.asarray(cfg.limits_rad, dtype=float),
                       motors=motors, gripper=gripper)


def scene_bodies(table_top_z_m: float, table_edge_x_m: float | None,
                 foods: list[tuple[str, np.ndarray, float, float]]) -> SceneBodies:
    """``foods``: (kind, centre (3,) m, radius m, mass kg) each; names food0_KIND, ..."""
    items = tuple(FoodBody(f"food{k}_{kind}", kind, np.asarray(pos, dtype=float), float(r),
                           float(m)) for k, (kind, pos, r, m) in enumerate(foods))
    return SceneBodies(table_top_z_m, table_edge_x_m, items)


def table_box(scene: SceneBodies) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) and half sizes (3,) of the slab that fills x >= edge below the top."""
    half = np.array([TABLE_HALF_M, TABLE_HALF_M, 0.05])
    x0 = scene.table_edge_x_m if scene.table_edge_x_m is not None else -TABLE_HALF_M
    centre = np.array([x0 + half[0], 0.0, scene.table_top_z_m - half[2]])
    return centre, half
