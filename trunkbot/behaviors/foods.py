"""Foods and scenes: what there is to eat, where it lies, and what it lies on.

- ``trunkbot/data/foods.yaml``: food kinds with their radius, mass,
  grasp (pinch | wrap) and keyframe sequence, and the grasp distances shared by all foods.
- ``trunkbot/data/scenes/*.yaml``: a table (its top and near edge) or a
  floor, the food items (kind, centre position), optionally the mouth.

A table is a slab in front of the elephant: it fills ``x >= edge_x_m`` below ``top_z_m`` (a floor
has no edge). Every length is metres, world frame (x forward, y left, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from trunkbot import files
from trunkbot.errors import ConfigError, UsageError
from trunkbot.files import data_path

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


@dataclass(frozen=True)
class FoodBook:
    source: str
    foods: dict[str, Food]
    distances: GraspDistances

    def food(self, kind: str) -> Food:
        if kind not in self.foods:
            raise UsageError(f"unknown food '{kind}' (known: {', '.join(self.foods)})")
        return self.foods[kind]


def _num(source: str, v: Any, path: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{source}: {path}: expected a number, got {v!r}")
    if positive and v <= 0:
        raise ConfigError(f"{source}: {path}: must be > 0, got {v}")
    return float(v)


def _keys(source: str, raw: Any, path: str, allowed: set[str], required: set[str] = frozenset()
          ) -> dict[str, Any]:
    if not isinstance(raw, dict):
        keys = ", ".join(sorted(allowed))
        if not path:
            raise ConfigError(f"{source}: not a trunkbot scene or food file: expected a YAML "
                              f"mapping with the keys {keys} (see the built-in scene 'table')")
        raise ConfigError(f"{source}: {path}: expected a mapping with the keys {keys}")
    unknown = sorted(set(raw) - allowed)
    if unknown:
        where = f"{path}.{unknown[0]}" if path else unknown[0]
        raise ConfigError(f"{source}: {where}: unknown key (allowed: "
                          f"{', '.join(sorted(allowed))})")
    missing = sorted(required - set(raw))
    if missing:
        raise ConfigError(f"{source}: {path or 'top level'}: missing key '{missing[0]}'")
    return raw


def parse_foods(raw: Any, source: str) -> FoodBook:
    top = _keys(source, raw, "", {"defaults", "foods"}, {"foods"})
    d = _keys(source, top.get("defaults", {}), "defaults", {"approach_m", "lift_m", "wrap_gap_m"})
    dist = GraspDistances(**{k: _num(source, v, f"defaults.{k}") for k, v in d.items()})
    foods: dict[str, Food] = {}
    for kind, f in _keys(source, top["foods"], "foods", set(top["foods"] or {})).items():
        p = f"foods.{kind}"
        f = _keys(source, f, p, {"radius_m", "mass_kg", "grasp", "sequence", "length_m"},
                  {"radius_m", "grasp", "sequence"})
        if f["grasp"] not in GRASPS:
            raise ConfigError(f"{source}: {p}.grasp: '{f['grasp']}' is not pinch or wrap")
        foods[kind] = Food(kind, _num(source, f["radius_m"], f"{p}.radius_m", positive=True),
                           _num(source, f.get("mass_kg", 0.0), f"{p}.mass_kg"), f["grasp"],
                           str(f["sequence"]), _num(source, f.get("length_m", 0.0),
                                                    f"{p}.length_m"))
    return FoodBook(source, foods, dist)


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
    top = _keys(source, raw, "", {"name", "table", "floor", "mouth_m", "items", "note"},
                {"items"})
    if ("table" in top) == ("floor" in top):
        raise ConfigError(f"{source}: give either a table or a floor")
    if "table" in top:
        t = _keys(source, top["table"], "table", {"top_z_m", "edge_x_m"}, {"top_z_m"})
        edge = t.get("edge_x_m")
        table = Table(_num(source, t["top_z_m"], "table.top_z_m"),
                      None if edge is None else _num(source, edge, "table.edge_x_m"))
    else:
        f = _keys(source, top["floor"], "floor", {"z_m"}, {"z_m"})
        table = Table(_num(source, f["z_m"], "floor.z_m"))
    mouth = None
    if top.get("mouth_m") is not None:
        mouth = _vec3(source, top["mouth_m"], "mouth_m")
    items = []
    if not isinstance(top["items"], list) or not top["items"]:
        raise ConfigError(f"{source}: items: expected a non-empty list of {{kind, position_m}}")
    for k, it in enumerate(top["items"]):
        p = f"items[{k}]"
        it = _keys(source, it, p, {"kind", "position_m", "mass_kg"}, {"kind", "position_m"})
        mass = None if it.get("mass_kg") is None else _num(source, it["mass_kg"],
                                                             f"{p}.mass_kg", positive=True)
        items.append(Item(str(it["kind"]), _vec3(source, it["position_m"], f"{p}.position_m"),
                          mass))
    return Scene(str(top.get("name", Path(source).stem)), source, table, tuple(items), mouth)


def _vec3(source: str, v: Any, path: str) -> np.ndarray:
    if not isinstance(v, list) or len(v) != 3:
        raise ConfigError(f"{source}: {path}: expected [x, y, z] in metres, got {v!r}")
    return np.array([_num(source, x, f"{path}[{i}]") for i, x in enumerate(v)])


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


def check_scene(scene: Scene, foods: FoodBook) -> None:
    """Refuse (UsageError, exit 2), before planning, a scene that cannot be planned as written:
    an unknown food kind, or food that does not lie on its table (floating above it, sunk into
    it, or in front of the table's near edge). Errors name the scene file and the item."""
    source = scene.source
    table = scene.table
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
