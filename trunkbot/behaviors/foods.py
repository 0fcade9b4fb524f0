"""Foods and scenes: what there is to eat, where it lies, and what it lies on.

- ``trunkbot/data/foods.yaml``: food kinds with their radius, mass,
  grasp (pinch | wrap) and keyframe sequence, and the grasp distances shared by all foods.
- ``trunkbot/data/scenes/*.yaml``: a table (its top and near edge) or a
  floor, the food items (kind, centre position), optionally the mouth.

A table is a slab in front of the elephant: it fills ``x >= edge_x_m`` below ``top_z_m`` (a floor
has no edge). Every length is metres, world frame (x forward, y left, z up).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from trunkbot import files
from trunkbot.errors import ConfigError, UsageError
from trunkbot.files import data_path
from trunkbot.schema._base import validate
from trunkbot.schema.foods import FoodsFile, SceneFile

GRASPS = ("pinch", "wrap")
# With --at: the table's near edge this far in front of the food (offered at the edge).
TABLE_EDGE_MARGIN_M = 0.03
# A scene's food rests on its table: its lowest point within this of the top.
REST_TOL_M = 0.005


@dataclass(frozen=True)
class Food:
    kind: str
    radius_m: float
    mass_kg: float
    grasp: str
    sequence: str
    length_m: float = 0.0


@dataclass(frozen=True)
class GraspDistances:
    approach_m: float = 0.10
    lift_m: float = 0.08
    wrap_gap_m: float = 0.004
    squeeze_m: float = 0.01


@dataclass(frozen=True)
class FoodBook:
    source: str
    foods: dict[str, Food]
    distances: GraspDistances

    def food(self, kind: str) -> Food:
        if kind not in self.foods:
            raise UsageError(f"unknown food '{kind}' (known: {', '.join(self.foods)})")
        return self.foods[kind]


def parse_foods(raw: Any, source: str) -> FoodBook:
    """Validate a parsed foods file (`trunkbot.schema.foods.FoodsFile`) into a FoodBook."""
    doc = validate(FoodsFile, raw, source, "trunkbot foods file")
    d = doc.defaults
    foods = {kind: Food(kind, f.radius_m, f.mass_kg, f.grasp, f.sequence, f.length_m)
             for kind, f in doc.foods.items()}
    return FoodBook(source, foods, GraspDistances(d.approach_m, d.lift_m, d.wrap_gap_m,
                                                     d.squeeze_m))


def _read_yaml(path: Path, source: str, what: str) -> Any:
    """The parsed YAML (one-line errors naming ``source``; pipes, devices, binary files and
    keys given twice are refused)."""
    return files.load_yaml(path, what, source)


def load_foods(path: str | Path | None = None) -> FoodBook:
    p = data_path("foods.yaml") if path is None else Path(path)
    source = str(path) if path is not None else "foods.yaml (built-in)"
    return parse_foods(_read_yaml(p, source, "foods file"), source)


# ---------------------------------------------------------------------------------------------
# Tables and scenes


@dataclass(frozen=True)
class Table:
    """A table top at ``top_z_m`` whose near edge is at ``edge_x_m`` (None: a floor)."""

    top_z_m: float
    edge_x_m: float | None = None

    def clearance(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Distance (K,) m from each sphere's surface to the table; < 0 inside it."""
        c = np.atleast_2d(centres)
        r = np.broadcast_to(np.asarray(radii, dtype=float), c.shape[:1])
        dz = c[:, 2] - self.top_z_m
        if self.edge_x_m is None:
            return dz - r
        dx = self.edge_x_m - c[:, 0]
        outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dz, 0.0))
        inside = (dx <= 0) & (dz <= 0)
        depth = np.minimum(-dx, -dz)  # how far inside, to the nearer face
        return np.where(inside, -depth, outside) - r

    def normal(self, point: np.ndarray) -> np.ndarray:
        """The unit direction (3,) that takes ``point`` away from the table fastest."""
        x, z = float(point[0]), float(point[2])
        if self.edge_x_m is None:
            return np.array([0.0, 0.0, 1.0])
        near = np.array([max(x, self.edge_x_m), min(z, self.top_z_m)])
        d = np.array([x, z]) - near
        n = float(np.hypot(*d))
        if n > 1e-9:
            return np.array([d[0] / n, 0.0, d[1] / n])
        # inside: out through the nearer face
        if x - self.edge_x_m < self.top_z_m - z:
            return np.array([-1.0, 0.0, 0.0])
        return np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Item:
    kind: str
    position_m: np.ndarray  # (3,) the food's centre
    mass_kg: float | None = None  # this item's mass where it differs from its kind's


@dataclass(frozen=True)
class Scene:
    name: str
    source: str
    table: Table
    items: tuple[Item, ...]
    mouth_m: np.ndarray | None = None

    def item(self, kind: str) -> Item:
        for it in self.items:
            if it.kind == kind:
                return it
        kinds = ", ".join(sorted({i.kind for i in self.items})) or "nothing"
        raise UsageError(f"{self.source}: the scene has no {kind} (it has: {kinds})")


def parse_scene(raw: Any, source: str) -> Scene:
    """Validate a parsed scene file (`trunkbot.schema.foods.SceneFile`) into a Scene."""
    doc = validate(SceneFile, raw, source, "trunkbot scene file")
    if doc.table is not None:
        table = Table(doc.table.top_z_m, doc.table.edge_x_m)
    else:
        table = Table(doc.floor.z_m)
    mouth = None if doc.mouth_m is None else np.array(doc.mouth_m, dtype=float)
    items = tuple(Item(it.kind, np.array(it.position_m, dtype=float), it.mass_kg)
                  for it in doc.items)
    name = doc.name if doc.name is not None else Path(source).stem
    return Scene(name, source, table, items, mouth)


def load_scene(path: str | Path, foods: FoodBook | None = None) -> Scene:
    """A scene file; a bare name (``table``) is looked up among the built-in scenes.

    With ``foods`` the scene is also checked for planning (`check_scene`): every kind known,
    every item resting on its table.
    """
    p = Path(path)
    if not p.exists() and not p.suffix and str(path):
        if data_path("scenes", f"{p}.yaml").exists():
            p = data_path("scenes", f"{p}.yaml")
        elif p.parent == Path("."):
            names = ", ".join(sorted(b.stem for b in builtin_scenes()))
            raise ConfigError(f"{path}: no such scene file (built-in scenes: {names}); check "
                              f"the path")
    scene = parse_scene(_read_yaml(p, str(path), "scene file"), str(path))
    if foods is not None:
        check_scene(scene, foods)
    return scene


def check_scene(scene: Scene, foods: FoodBook, config: Any = None) -> None:
    """Refuse (UsageError, exit 2), before planning, a scene that cannot be planned as written:
    an unknown food kind, food that does not lie on its table (floating above it, sunk into
    it, or in front of the table's near edge), or — given the trunk's ``config`` (a
    `TrunkConfig`) — a mouth the trunk cannot reach. Errors name the scene file and the key."""
    source = scene.source
    table = scene.table
    if config is not None:
        length = float(np.sum(config.lengths_m))
        mouth = config.mouth_m if scene.mouth_m is None else scene.mouth_m
        away = float(np.linalg.norm(np.asarray(mouth) - config.base_position_m))
        if away > length:
            where = f"{config.source}: mouth_m" if scene.mouth_m is None else \
                f"{source}: mouth_m"
            raise UsageError(f"{where}: {away:.3g} m from the trunk's base, but {config.name} "
                             f"is {length:.3g} m long: no plan can bring food there (fix "
                             f"mouth_m, metres, world frame)")
    for k, it in enumerate(scene.items):
        where = f"{source}: items[{k}]"
        if it.kind not in foods.foods:
            raise UsageError(f"{where}: unknown food kind '{it.kind}' (known: "
                             f"{', '.join(foods.foods)}); fix the kind or add it to "
                             f"{foods.source}")
        r = foods.foods[it.kind].radius_m
        x, z = float(it.position_m[0]), float(it.position_m[2])
        if table.edge_x_m is not None and x < table.edge_x_m:
            raise UsageError(f"{where}: the {it.kind} at x={x:.3f} m is off the table: its "
                             f"centre is {(table.edge_x_m - x) * 1000:.0f} mm in front of the "
                             f"near edge at x={table.edge_x_m:.3f} m (put it at x >= "
                             f"{table.edge_x_m:.3f})")
        bottom = z - r
        off = bottom - table.top_z_m
        if abs(off) > REST_TOL_M:
            how = "above" if off > 0 else "below"
            raise UsageError(f"{where}: the {it.kind} is {abs(off) * 1000:.0f} mm {how} the "
                             f"table: its lowest point is at z={bottom:.3f} m, the top at "
                             f"z={table.top_z_m:.3f} m (put its centre at "
                             f"z={table.top_z_m + r:.3f} to rest it on the table)")


def builtin_scenes() -> list[Path]:
    return sorted(data_path("scenes").glob("*.yaml"))


def scene_for_point(food: Food, position: np.ndarray) -> Scene:
    """``--at`` without a scene: the food rests on a table whose top is at its lowest point,
    the table's near edge a little in front of the food's near side."""
    pos = np.asarray(position, dtype=float)
    table = Table(float(pos[2] - food.radius_m),
                  float(pos[0] - food.radius_m - TABLE_EDGE_MARGIN_M))
    return Scene("at", "--at", table, (Item(food.kind, pos),))
