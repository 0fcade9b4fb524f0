"""The tip gripper in the emulator: an object of the food's width between its fingers.

`place_object` puts an object of a given width between an emulated gripper's fingers (the servo
then stalls on it in current-based position mode, `BodyServo.grip_object`). `FoodAtTip`
does it the way a dry run needs: each time the gripper is told to close, it looks where the
emulated trunk's tip is (forward kinematics of the trunk servos' present positions) and puts
the food between the fingers only if the tip is at the food; otherwise they close on nothing.
"""

from __future__ import annotations

import math

import numpy as np

from trunkbot.config import GripperConfig
from trunkbot.hardware.control_table import CENTER_TICK, TICKS_PER_TURN
from trunkbot.hardware.joint_map import JointMap
from trunkbot.model import TrunkModel
from trunkbot.sim.body import BodyServo
from trunkbot.sim.chain import Chain
from trunkbot.sim.grip import NO_GRIP, GripObject

# The tip touches the food when their surfaces are this close (the simulator's own rule, not
# the planner's: the simulator never imports what it checks).
TIP_AT_FOOD_M = 0.01


def angle_to_ticks(angle_rad: float) -> float:
    return CENTER_TICK + angle_rad * TICKS_PER_TURN / (2 * math.pi)


def place_object(servo: BodyServo, gripper: GripperConfig, width_m: float | None) -> None:
    """An object ``width_m`` wide between the fingers (None: nothing)."""
    if width_m is None:
        servo.grip = NO_GRIP
        return
    stop = angle_to_ticks(gripper.angle_for_width_rad(width_m))
    servo.grip = GripObject(stop, 1 if gripper.closed_deg > gripper.open_deg else -1)


class FoodAtTip:
    """A dry run's food: between the fingers when the gripper closes with the tip at it."""

    def __init__(self, chain: Chain, model: TrunkModel, gripper: GripperConfig,
                 food_at_m: np.ndarray, food_radius_m: float) -> None:
        self.chain = chain
        self.model = model
        self.gripper = gripper
        self.food_at = np.asarray(food_at_m, dtype=float)
        self.radius = float(food_radius_m)
        self.joint_map = JointMap.from_config(model.config)
        self.servo = chain.servo(gripper.id)
        self._hook = self.servo.on_goal
        self.servo.on_goal = self._on_goal
        self.closing = 1 if gripper.closed_deg > gripper.open_deg else -1

    def tip_gap_m(self) -> float:
        """Distance between the tip's sphere and the food's surface, now."""
        ticks = np.array([self.chain.servo(s.id).position for s in self.model.config.servos])
        tip = self.model.fk(self.joint_map.to_angles(ticks))[-1]
        return float(np.linalg.norm(tip - self.food_at) - self.model.radii[-1] - self.radius)

    def _on_goal(self, servo: BodyServo, t: float, ticks: int, accepted: bool) -> None:
        if self._hook is not None:
            self._hook(servo, t, ticks, accepted)
        if not accepted:
            return
        closing = (ticks - servo.position) * self.closing > 0
        if closing and servo.grip is NO_GRIP and self.tip_gap_m() <= TIP_AT_FOOD_M:
            place_object(servo, self.gripper, 2 * self.radius)
        elif not closing and isinstance(servo.grip, GripObject):
            # opening: the fingers let go (the food stays where the trunk left it)
            place_object(servo, self.gripper, None)
