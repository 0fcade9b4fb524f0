"""foods.yaml and scene files: what ships, and errors that name the key."""

import os
import re

import numpy as np
import pytest
from _helpers import deadline

from trunkbot.behaviors.foods import (
    Table,
    builtin_scenes,
    check_scene,
    load_foods,
    load_scene,
    parse_foods,
    parse_scene,
    scene_for_point,
)
from trunkbot.errors import ConfigError, UsageError


def test_the_shipped_foods():
    book = load_foods()
    assert set(book.foods) == {"nut", "banana", "carrot", "apple", "cabbage"}
    assert book.food("nut").grasp == "pinch" and book.food("apple").grasp == "wrap"
    assert book.food("banana").sequence == "pinch_long"
    with pytest.raises(UsageError, match="unknown food 'kiwi'"):
        book.food("kiwi")


def test_every_shipped_scene_loads_and_shows_both_sides():
    names = {p.stem for p in builtin_scenes()}
    assert {"table", "table-mirrored", "low-table"} <= names
    kinds_sides = set()
    for p in builtin_scenes():
        scene = load_scene(p)
        for it in scene.items:
            assert it.position_m[2] - load_foods().food(it.kind).radius_m >= \
                scene.table.top_z_m - 1e-9  # resting on the table, not in it
            kinds_sides.add((it.kind, it.position_m[1] > 0))
    for kind in load_foods().foods:
        assert (kind, True) in kinds_sides and (kind, False) in kinds_sides


def test_scene_errors_name_the_key():
    with pytest.raises(ConfigError, match=re.escape("s.yaml: give either a table or a floor")):
        parse_scene({"items": [{"kind": "nut", "position_m": [0, 0, 0]}]}, "s.yaml")
    with pytest.raises(ConfigError, match=re.escape("s.yaml: items[0].position_m: expected [x")):
        parse_scene({"floor": {"z_m": -1}, "items": [{"kind": "nut", "position_m": [0, 0]}]},
                    "s.yaml")
    with pytest.raises(ConfigError, match=re.escape("s.yaml: table.height: unknown key")):
        parse_scene({"table": {"height": 1, "top_z_m": 0}, "items": []}, "s.yaml")
    floor = parse_scene({"floor": {"z_m": -0.9}, "items": [
        {"kind": "nut", "position_m": [0.3, 0, -0.888]}]}, "f.yaml")
    assert floor.table == Table(-0.9, None)


def test_food_errors_name_the_key():
    with pytest.raises(ConfigError, match=re.escape("nut.grasp: 'grab' is not one of pinch, wrap")):
        parse_foods({"foods": {"nut": {"radius_m": 0.01, "grasp": "grab",
                                       "sequence": "pinch_small"}}}, "f.yaml")
    with pytest.raises(ConfigError, match=re.escape("f.yaml: foods.nut.radius_m: must be > 0")):
        parse_foods({"foods": {"nut": {"radius_m": 0, "grasp": "pinch",
                                       "sequence": "pinch_small"}}}, "f.yaml")


def test_at_without_a_scene_puts_the_food_on_a_table_at_its_lowest_point():
    food = load_foods().food("apple")
    scene = scene_for_point(food, np.array([0.2, 0.1, -0.6]))
    assert scene.table.top_z_m == pytest.approx(-0.64)
    assert scene.table.edge_x_m == pytest.approx(0.2 - 0.04 - 0.03)


SCENE = ("table: {top_z_m: -0.64, edge_x_m: 0.14}\n"
         "items:\n  - {kind: nut, position_m: [0.26, 0.12, -0.628]}\n")


def one_line(exc):
    text = str(exc.value)
    assert "\n" not in text and "<unicode string>" not in text
    return text


def test_a_binary_scene_file_is_refused_in_one_line(tmp_path):
    p = tmp_path / "photo.yaml"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ConfigError) as e:
        load_scene(p)
    assert "photo.yaml: not a text file" in one_line(e)
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(SCENE.replace("nut", "n\xfcss").encode("latin-1"))
    with pytest.raises(ConfigError) as e:
        load_scene(latin)
    assert "latin.yaml: not a UTF-8 text file" in one_line(e)


@pytest.mark.parametrize("load", [load_scene, load_foods])
def test_a_pipe_as_scene_or_foods_file_is_refused_not_waited_for(tmp_path, load):
    fifo = tmp_path / "in.yaml"
    os.mkfifo(fifo)
    with deadline(), pytest.raises(ConfigError) as e:
        load(fifo)
    assert "in.yaml: is not a regular file" in one_line(e)


def test_a_yaml_syntax_error_is_one_line_with_its_line_and_column(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("table: {top_z_m: -0.64, edge_x_m: 0.14\nitems: []\n")  # no closing brace
    with pytest.raises(ConfigError) as e:
        load_scene(p)
    assert re.match(r".*s\.yaml: line 2, column \d+: .*\(fix the YAML syntax\)$", one_line(e))


def test_a_key_given_twice_is_refused(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(SCENE + "table: {top_z_m: -0.70}\n")
    with pytest.raises(ConfigError) as e:
        load_scene(p)
    assert "s.yaml: line 4, column 1: key 'table' is given twice" in one_line(e)
    f = tmp_path / "foods.yaml"
    f.write_text("foods:\n  nut: {radius_m: 0.012, grasp: pinch, sequence: pinch_small}\n"
                 "  nut: {radius_m: 0.02, grasp: pinch, sequence: pinch_small}\n")
    with pytest.raises(ConfigError) as e:
        load_foods(f)
    assert "foods.yaml: line 3, column 3: key 'nut' is given twice" in one_line(e)


def test_a_scene_with_a_bom_loads(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_bytes(b"\xef\xbb\xbf" + SCENE.encode())
    assert load_scene(p).items[0].kind == "nut"


def test_an_unknown_scene_name_lists_the_built_in_scenes():
    with pytest.raises(ConfigError, match=r"tabel: no such scene file \(built-in scenes: "
                                          r"low-table, table, table-mirrored\)"):
        load_scene("tabel")


def scene_with(tmp_path, *items):
    p = tmp_path / "scene.yaml"
    p.write_text("table: {top_z_m: -0.64, edge_x_m: 0.14}\nitems:\n" + "".join(
        f"  - {{kind: {k}, position_m: [{x}, {y}, {z}]}}\n" for k, x, y, z in items))
    return p


GOOD = [("nut", 0.26, 0.12, -0.628), ("apple", 0.20, 0.12, -0.600)]


def test_food_floating_above_its_table_is_refused(tmp_path):
    # a nut (radius 12 mm) centred at z = -0.50: its bottom at -0.512, 128 mm above the top
    p = scene_with(tmp_path, *GOOD, ("nut", 0.30, 0.0, -0.50))
    with pytest.raises(UsageError) as e:
        load_scene(p, load_foods())
    text = one_line(e)
    assert text.startswith(f"{p}: items[2]: the nut is 128 mm above the table")
    assert "the top at z=-0.640" in text and "centre at z=-0.628" in text


def test_food_sunk_into_its_table_is_refused(tmp_path):
    p = scene_with(tmp_path, ("apple", 0.20, 0.12, -0.620))  # bottom at -0.660: 20 mm in
    with pytest.raises(UsageError, match=re.escape("items[0]: the apple is 20 mm below the "
                                                   "table")):
        load_scene(p, load_foods())


def test_food_in_front_of_the_table_edge_is_refused(tmp_path):
    p = scene_with(tmp_path, ("nut", 0.05, 0.0, -0.628))
    with pytest.raises(UsageError) as e:
        load_scene(p, load_foods())
    assert one_line(e).startswith(f"{p}: items[0]: the nut at x=0.050 m is off the table: its "
                                  f"centre is 90 mm in front of the near edge at x=0.140 m")


def test_an_unknown_kind_in_a_scene_is_refused_naming_the_known_kinds(tmp_path):
    p = scene_with(tmp_path, *GOOD, ("peanut", 0.30, 0.0, -0.628))
    assert load_scene(p).items[2].kind == "peanut"  # a scene alone does not know the foods
    with pytest.raises(UsageError) as e:
        load_scene(p, load_foods())
    assert one_line(e).startswith(f"{p}: items[2]: unknown food kind 'peanut' (known: nut, "
                                  f"banana, carrot, apple, cabbage)")


def test_food_within_5_mm_of_the_top_and_food_on_a_floor_are_fine(tmp_path):
    foods = load_foods()
    check_scene(load_scene(scene_with(tmp_path, ("nut", 0.26, 0.0, -0.624))), foods)  # 4 mm
    # a floor has no edge: anywhere on it is on it
    check_scene(parse_scene({"floor": {"z_m": -0.9}, "items": [
        {"kind": "nut", "position_m": [-0.3, 0.0, -0.888]}]}, "floor.yaml"), foods)
    for p in builtin_scenes():
        load_scene(p, foods)


def test_at_builds_a_table_its_food_rests_on():
    foods = load_foods()
    for kind in foods.foods:
        check_scene(scene_for_point(foods.food(kind), np.array([0.3, -0.1, -0.5])), foods)
