"""Fuzzing every file a user gives trunkbot (issue 11): trunk configs, scenes, foods, keyframes
and motion files, random and mutated from the shipped ones. Whatever the input, only a
TrunkbotError leaves a loader (so the CLI prints one line and exits non-zero), nothing hangs
(a 5 s alarm per example: a hang guard, not a speed test) and no example takes 500 MB."""

from __future__ import annotations

import contextlib
import copy
import json
import math
import tracemalloc
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from _helpers import deadline
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trunkbot.behaviors.foods import (
    check_scene,
    load_foods,
    load_scene,
    parse_foods,
    parse_scene,
)
from trunkbot.cli import main
from trunkbot.config import load_config, parse_config
from trunkbot.errors import TrunkbotError
from trunkbot.hardware.calibration import read_calibration
from trunkbot.model import TrunkModel
from trunkbot.motion.keyframes import load_keyframes, parse_keyframes
from trunkbot.motion.motion_file import MAX_DURATION_S, MAX_JOINTS, read_motion

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "trunkbot" / "data"
MEMORY_LIMIT = 500e6  # bytes traced by tracemalloc during one example


def shipped(path: Path) -> Any:
    return yaml.safe_load(path.read_text())


TRUNK = shipped(DATA / "trunk.yaml")
PROTO = shipped(DATA / "prototype8.yaml")
FOODS = shipped(DATA / "foods.yaml")
SCENE = shipped(DATA / "scenes" / "table.yaml")
KEYS = shipped(DATA / "keyframes" / "thesis.yaml")
THESIS = load_config()
MODEL = TrunkModel(THESIS)
BOOK = load_foods()

SETTINGS = settings(max_examples=80, deadline=None, derandomize=False,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


@pytest.fixture(scope="module", autouse=True)
def traced() -> Iterator[None]:
    tracemalloc.start()
    yield
    tracemalloc.stop()


def bounded(check, *args) -> None:
    """Run one example: only TrunkbotError may escape; no hang; bounded memory."""
    tracemalloc.reset_peak()
    with deadline(5):
        try:
            check(*args)
        except TrunkbotError as exc:
            assert "\n" not in str(exc) and str(exc)
    assert tracemalloc.get_traced_memory()[1] < MEMORY_LIMIT


# ------------------------------------------------------------------ strategies

text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
names = st.sampled_from(["head", "pitch", "pinch", "wrap", "rest", "nut", "XL430-W250", "hang",
                         "s", "deg", "rad", "j0", "", "phase"])
numbers = st.one_of(
    st.integers(-2**70, 2**70), st.integers(-5, 300),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e308, -1e308, 1e-308, 0.5, 1e6, 4095, 4096, 252, 253, 2.0]))
leaf = st.one_of(st.none(), st.booleans(), numbers, text, names)
values = st.recursive(
    leaf, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                  st.dictionaries(st.one_of(names, text), inner, max_size=4)),
    max_leaves=12)


def paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path in a document (dict keys and list indices)."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += paths(v, (*prefix, i))
    return out


@st.composite
def mutated(draw, base: Any) -> Any:
    """``base`` with one to three of its values replaced, scaled, deleted or duplicated, or an
    unknown key added."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(paths(doc)))
        if not where:
            if draw(st.booleans()):
                return draw(values)
            continue
        parent = doc
        for part in where[:-1]:
            parent = parent[part]
        key = where[-1]
        op = draw(st.sampled_from(["replace", "scale", "delete", "unknown", "duplicate",
                                   "empty"]))
        old = parent[key]
        if op == "replace":
            parent[key] = draw(values)
        elif op == "scale" and isinstance(old, int | float) and not isinstance(old, bool):
            parent[key] = old * draw(st.sampled_from([-1, 0, 1e6, 1e-6, 1e300]))
        elif op == "delete":
            del parent[key]
        elif op == "unknown" and isinstance(old, dict):
            old[draw(text)] = draw(values)
        elif op == "duplicate" and isinstance(parent, list):
            parent.append(copy.deepcopy(old))
        elif op == "empty" and isinstance(old, dict | list):
            parent[key] = type(old)()
    return doc


# ------------------------------------------------------------------ the loaders


def config_check(raw: Any) -> None:
    cfg = parse_config(raw, "fuzz.yaml")
    model = TrunkModel(cfg)
    assert np.all(np.isfinite(model.fk(model.straight())))
    assert np.all(np.isfinite(cfg.limits_rad)) and np.all(cfg.lengths_m > 0)
    assert cfg.lengths_m.sum() <= 10.0 and len({s.id for s in cfg.servos}) == len(cfg.servos)


@SETTINGS
@given(st.one_of(mutated(TRUNK), mutated(PROTO), values))
def test_configs(raw):
    bounded(config_check, raw)


def scene_check(raw: Any) -> None:
    scene = parse_scene(raw, "fuzz.yaml")
    check_scene(scene, BOOK, THESIS)
    for it in scene.items:
        assert np.all(np.isfinite(it.position_m))


@SETTINGS
@given(st.one_of(mutated(SCENE), values))
def test_scenes(raw):
    bounded(scene_check, raw)


def foods_check(raw: Any) -> None:
    book = parse_foods(raw, "fuzz.yaml")
    assert book.foods  # an empty food book is refused
    assert min(vars(book.distances).values()) >= 0
    for f in book.foods.values():
        assert f.radius_m > 0 and f.mass_kg >= 0 and math.isfinite(f.length_m)


@SETTINGS
@given(st.one_of(mutated(FOODS), values))
def test_foods(raw):
    bounded(foods_check, raw)


def keys_check(raw: Any) -> None:
    keys = parse_keyframes(raw, "fuzz.yaml")
    for name in keys.shapes:
        assert np.all(np.isfinite(keys.pose(MODEL, name)))
    for name in keys.sequences:
        keys.sequence(name)


@SETTINGS
@given(st.one_of(mutated(KEYS), values))
def test_keyframes(raw):
    bounded(keys_check, raw)


# ------------------------------------------------------------------ motion files

MAGIC = "# trunkbot motion v1"


@st.composite
def valid_motion(draw) -> list[str]:
    """A well-formed motion file's lines (1..3 joints, increasing times)."""
    n = draw(st.integers(1, 3))
    cols = ["t_s"] + [f"j{j}_{r}_deg" for j in range(n) for r in ("head", "pitch")]
    phase = draw(st.booleans())
    lines = [MAGIC, "# " + json.dumps({"joints": n}), ",".join(cols + ["phase"] * phase)]
    t = draw(st.floats(0, 10))
    for _ in range(draw(st.integers(1, 6))):
        t += draw(st.floats(1e-3, 5))
        cells = [f"{t:.9f}", *(f"{v:.6f}" for v in draw(st.lists(
            st.floats(-180, 180), min_size=2 * n, max_size=2 * n)))]
        lines.append(",".join(cells + ["rest"] * phase))
    return lines


@st.composite
def corrupted(draw, lines: list[str]) -> list[str]:
    """One defect an audit tried: times scaled, a row cut, a cell replaced, line 2 changed."""
    lines = list(lines)
    k = draw(st.integers(1, len(lines) - 1))
    what = draw(st.sampled_from(["scale", "cut", "cell", "meta", "none"]))
    if what == "scale":
        factor = draw(st.sampled_from([1e6, 1e3, -1, 0]))
        for i in range(3, len(lines)):
            t, rest = lines[i].split(",", 1)
            lines[i] = f"{float(t) * factor:.6f},{rest}"
    elif what == "cut":
        lines[k] = lines[k][:draw(st.integers(0, len(lines[k])))]
    elif what == "cell" and k >= 3:
        cells = lines[k].split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(
            st.sampled_from(["", "x", "nan", "inf", "1e999", "-0", " 1 "]))
        lines[k] = ",".join(cells)
    elif what == "meta":
        meta = json.loads(lines[1][2:])
        meta[draw(st.sampled_from(["joints", "units", "rate_hz", "joint_names"]))] = \
            draw(st.one_of(values, st.just(10**9)))
        with contextlib.suppress(ValueError, TypeError):
            lines[1] = "# " + json.dumps(meta)
    return lines


@st.composite
def messy_motion(draw) -> list[str]:
    """Anything on the first lines, random cells in the rows."""
    meta = draw(values)
    try:
        meta_line = "# " + json.dumps(meta)
    except (ValueError, TypeError):
        meta_line = "# {}"
    cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                     st.integers(-10**6, 10**6).map(str), st.sampled_from(["", "x", "1e999"]),
                     text)
    rows = [",".join(draw(st.lists(cell, max_size=6))) for _ in range(draw(st.integers(0, 4)))]
    head = draw(st.sampled_from([[MAGIC, meta_line, "t_s,j0_head_deg,j0_pitch_deg"],
                                 [MAGIC, meta_line], [MAGIC], ["#trunkbot", meta_line]]))
    return head + rows


@st.composite
def motion_texts(draw) -> str:
    lines = draw(st.one_of(valid_motion().flatmap(corrupted), messy_motion()))
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n", "\n\n"]))


@SETTINGS
@given(motion_texts())
def test_motion_files(tmp_path_factory, content):
    p = tmp_path_factory.mktemp("m") / "m.csv"
    p.write_text(content, encoding="utf-8")

    def check() -> None:
        meta, traj = read_motion(p)
        assert traj.times.size >= 1 and np.all(np.isfinite(traj.angles))
        assert traj.angles.shape[1:] == (meta.joints, 2) and meta.joints <= MAX_JOINTS
        assert traj.times[0] >= 0 and traj.times[-1] <= MAX_DURATION_S  # not played for days

    bounded(check)


# ------------------------------------------------------------------ bytes on disk, and the CLI

loaders = [load_config, load_scene, load_foods, load_keyframes, read_calibration, read_motion]


@SETTINGS
@given(st.sampled_from(range(len(loaders))), st.one_of(
    st.binary(max_size=300), text.map(str.encode),
    st.sampled_from([b"\xef\xbb\xbf", b"a: &a [*a]", b"- - - - -", b"{", b"a: 2020-02-30",
                     b"? [a]\n: b", b"a: !!python/object:os.system x", b"\x00"])))
def test_any_bytes(tmp_path_factory, which, data):
    p = tmp_path_factory.mktemp("b") / "f.yaml"
    p.write_bytes(data)
    bounded(loaders[which], p)


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.one_of(mutated(TRUNK), mutated(PROTO)))
def test_the_cli_with_fuzzed_configs(tmp_path_factory, capsys, raw):
    p = tmp_path_factory.mktemp("c") / "trunk.yaml"
    try:
        p.write_text(yaml.safe_dump(raw, allow_unicode=True))
    except yaml.YAMLError:
        return
    tracemalloc.reset_peak()
    with deadline(20):  # a reach on a valid mutant runs the IK: generous
        code = main(["reach", "0.2", "0.0", "-0.6", "--config", str(p), "--json"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    assert code in (0, 2, 3)
    result = json.loads(out)
    if code == 2:
        assert len(err.strip().splitlines()) == 1 and result["ok"] is False
    assert tracemalloc.get_traced_memory()[1] < MEMORY_LIMIT


@SETTINGS
@given(valid_motion(), st.sampled_from(["\n", "", "\r\n", "\n\n"]))
def test_a_complete_motion_file_is_read_whole_however_it_ends(tmp_path_factory, lines, end):
    p = tmp_path_factory.mktemp("w") / "m.csv"
    p.write_text("\n".join(lines) + end, encoding="utf-8")
    meta, traj = read_motion(p)
    assert not meta.truncated
    assert traj.times.tolist() == [float(row.split(",")[0]) for row in lines[3:]]
