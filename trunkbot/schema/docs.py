"""docs/files.md's key tables and docs/schema/*.json, generated from the schema models.

``python -m trunkbot.schema.docs`` rewrites both in place; tests/test_files_doc.py fails when
they differ from what the models say, so the documentation cannot drift from the code.
"""

from __future__ import annotations

import json
import re
import sys
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from trunkbot.schema.calibration import CalibrationFile
from trunkbot.schema.foods import FoodsFile, SceneFile
from trunkbot.schema.keyframes import KeyframesFile
from trunkbot.schema.motion import MotionMetaLine
from trunkbot.schema.trunk import TrunkFile

# marker name in docs/files.md -> the model of that file
MODELS: dict[str, type[BaseModel]] = {
    "trunk": TrunkFile, "calibration": CalibrationFile, "foods": FoodsFile,
    "scene": SceneFile, "keyframes": KeyframesFile, "motion-meta": MotionMetaLine,
}
REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "files.md"
SCHEMA_DIR = REPO / "docs" / "schema"


def _strip(t: Any) -> tuple[Any, list[Any], bool]:
    """(type, constraints, nullable) with Annotated and ``| None`` removed."""
    meta: list[Any] = []
    nullable = False
    while True:
        origin = get_origin(t)
        if origin is typing.Annotated:
            args = get_args(t)
            t = args[0]
            for m in args[1:]:
                meta.extend(m.metadata if isinstance(m, FieldInfo) else [m])
        elif origin in (typing.Union, __import__("types").UnionType):
            args = [a for a in get_args(t) if a is not type(None)]
            nullable = nullable or len(args) < len(get_args(t))
            t = args[0]
        else:
            return t, meta, nullable


def _bounds(meta: list[Any]) -> str:
    parts = []
    for m in meta:
        for cls, sign, attr in ((at.Gt, ">", "gt"), (at.Ge, ">=", "ge"), (at.Lt, "<", "lt"),
                                (at.Le, "<=", "le")):
            if isinstance(m, cls):
                parts.append(f"{sign} {getattr(m, attr):g}")
    return ", ".join(parts)


def _lengths(meta: list[Any]) -> tuple[int | None, int | None]:
    lo = next((m.min_length for m in meta if isinstance(m, at.MinLen)), None)
    hi = next((m.max_length for m in meta if isinstance(m, at.MaxLen)), None)
    return lo, hi


def _describe(t: Any, meta: list[Any]) -> tuple[str, str]:
    """(type, range) of a leaf field for the table."""
    origin = get_origin(t)
    if origin is Literal:
        return "one of " + ", ".join(str(a) for a in get_args(t)), ""
    if origin in (list, dict):
        lo, hi = _lengths(meta)
        inner, inner_meta, _ = _strip(get_args(t)[-1])
        what, rng = _describe(inner, inner_meta)
        count = (f"{lo}" if lo == hi and lo is not None else
                 f"{lo or 0}..{hi}" if hi is not None else f"{lo or 0} or more")
        each = f"each {rng}" if rng else ""
        if origin is dict:
            return f"mapping of name -> {what}, {count} entries", each
        return f"list of {count} × {what}", each
    names = {float: "number", int: "whole number", str: "text", bool: "true/false"}
    rng = _bounds(meta)
    if t is str:
        lo, hi = _lengths(meta)
        rng = "not empty" if lo else ""
    return names.get(t, getattr(t, "__name__", str(t))), rng


def _default(f: FieldInfo, nullable: bool) -> str:
    if f.default_factory is not None:
        value = f.default_factory()  # type: ignore[call-arg]
        if isinstance(value, BaseModel):
            return "(section)"
        return f"`{json.dumps(value)}`" if value not in ({}, []) else "none"
    if f.default is PydanticUndefined:
        return "**required**"
    if f.default is None:
        return "null" if nullable else "not set"
    return f"`{json.dumps(f.default)}`"


def rows(model: type[BaseModel], prefix: str = "") -> list[tuple[str, str, str, str, str]]:
    """(key path, type, range, default, meaning) of every key of ``model``, depth first."""
    out = []
    for name, f in model.model_fields.items():
        path = f"{prefix}{name}"
        t, meta, nullable = _strip(f.annotation)
        meta = [*f.metadata, *meta]
        origin = get_origin(t)
        sub = None
        if isinstance(t, type) and issubclass(t, BaseModel):
            sub, kind, nested = t, "mapping", f"{path}."
        elif origin in (list, dict):
            inner = _strip(get_args(t)[-1])[0]
            if isinstance(inner, type) and issubclass(inner, BaseModel):
                lo, hi = _lengths(meta)
                span = f"{lo or 0}..{hi}" if hi is not None else f"{lo or 0} or more"
                if origin is list:
                    sub, kind, nested = inner, f"list of {span} mappings", f"{path}[]."
                else:
                    sub, kind, nested = inner, f"mapping of {span} names -> mapping", \
                        f"{path}.NAME."
        if sub is not None:
            out.append((path, kind, "", _default(f, nullable), f.description or ""))
            out += rows(sub, nested)
            continue
        what, rng = _describe(t, meta)
        out.append((path, what + (" or null" if nullable else ""), rng, _default(f, nullable),
                    f.description or ""))
    return out


def table(model: type[BaseModel]) -> str:
    lines = ["| key | type | range | default | meaning |", "|---|---|---|---|---|"]
    for r in rows(model):
        cells = [f"`{r[0]}`", *r[1:]]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


def render(doc: str) -> str:
    """``doc`` with every ``<!-- schema:NAME -->`` ... ``<!-- /schema:NAME -->`` block
    replaced by NAME's generated table."""
    for name, model in MODELS.items():
        pattern = re.compile(rf"(<!-- schema:{name} -->\n).*?(<!-- /schema:{name} -->)", re.S)
        if not pattern.search(doc):
            raise KeyError(f"docs/files.md has no <!-- schema:{name} --> block")
        doc = pattern.sub(lambda m, model=model: m.group(1) + "<!-- generated by python -m "
                          "trunkbot.schema.docs; do not edit -->\n" + table(model) + "\n"
                          + m.group(2), doc)
    return doc


def json_schemas() -> dict[str, str]:
    """File name -> JSON Schema text (for editors: yaml-language-server, VS Code)."""
    return {f"{name}.schema.json": json.dumps(model.model_json_schema(), indent=2,
                                              sort_keys=True) + "\n"
            for name, model in MODELS.items()}


def main() -> int:
    DOC.write_text(render(DOC.read_text()))
    SCHEMA_DIR.mkdir(exist_ok=True)
    for name, text in json_schemas().items():
        (SCHEMA_DIR / name).write_text(text)
    sys.stdout.write(f"wrote {DOC} and {len(MODELS)} files in {SCHEMA_DIR}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
