"""Exports of the trunk for other tools: MJCF (MuJoCo) and URDF (ROS, RViz, yourdfpy).

Both come from one description (`trunkbot.export.bodies`): a body per segment with its two
joints, masses and inertias from the mass model, collision spheres of the flesh radii, the
actuators' figures, and optionally a scene's table and foods.
"""

from trunkbot.export.bodies import SceneBodies, TrunkBodies, scene_bodies, trunk_bodies
from trunkbot.export.mjcf import to_mjcf
from trunkbot.export.urdf import to_urdf

__all__ = ["SceneBodies", "TrunkBodies", "scene_bodies", "to_mjcf", "to_urdf", "trunk_bodies"]
