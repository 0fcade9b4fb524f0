"""A scene file's table and foods as bodies for the exports and the physics."""

from __future__ import annotations

from trunkbot.behaviors.foods import FoodBook, Scene
from trunkbot.export.bodies import SceneBodies, scene_bodies


def bodies_of_scene(scene: Scene, foods: FoodBook) -> SceneBodies:
    """Every item of ``scene``, with its kind's radius and its own or its kind's mass."""
    items = []
    for it in scene.items:
        food = foods.food(it.kind)
        mass = food.mass_kg if getattr(it, "mass_kg", None) is None else float(it.mass_kg)
        items.append((it.kind, it.position_m, food.radius_m, mass))
    return scene_bodies(scene.table.top_z_m, scene.table.edge_x_m, items)
