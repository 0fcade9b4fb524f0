"""The pieces every file schema shares: a strict base model, bounded number and list types, and
`validate`, which turns pydantic's first error into one line naming the file and key path."""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError

from trunkbot.errors import ConfigError

# Hard caps shared by every file: no trunk has more joints than this, and no list in a trunkbot
# file (servos, items, foods, profile points) needs more entries.
MAX_JOINTS = 100
MAX_LIST = 1000
MAX_NAME = 200  # characters in a name, a kind, a path


class Strict(BaseModel):
    """A mapping in a user's file: no unknown keys, no coercion ("1" is not 1, true is not 1),
    no NaN or infinity. Instances are frozen: they are only read, to build the dataclasses.

    A field declared ``x: float = Field(None)`` is optional but may not be written as null
    (the default is not validated, a null in the file is); ``x: float | None`` accepts null.
    """

    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, frozen=True)

    def given(self, key: str) -> bool:
        """Was ``key`` written in the file (not just defaulted)?"""
        return key in self.model_fields_set


class At(ValueError):
    """A cross-field check's failure at ``path`` below the model that raised it (``servos[7].id``,
    ``""`` for the model itself). `validate` joins it to the model's own key path."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(message)
        self.path = path
        self.message = message


def _exact_list(n: int, shape: str) -> Callable[[Any], Any]:
    """A before-check for a list of exactly ``n`` (its message shows the shape wanted)."""

    def check(v: Any) -> Any:
        if not isinstance(v, list) or len(v) != n:
            raise At("", f"expected {shape}, got {kind(v)}")
        return v

    return check


def vector3(lo: float, hi: float, shape: str = "[x, y, z] in metres") -> Any:
    """A list of 3 finite numbers, each within lo..hi."""
    item = Annotated[float, Field(ge=lo, le=hi)]
    return Annotated[list[item], Field(min_length=3, max_length=3),  # type: ignore[valid-type]
                     BeforeValidator(_exact_list(3, shape))]


def pair(lo: float, hi: float, shape: str) -> Any:
    """A list of 2 finite numbers within lo..hi (a range [min, max], a profile point [s, w])."""
    item = Annotated[float, Field(ge=lo, le=hi)]
    return Annotated[list[item], Field(min_length=2, max_length=2),  # type: ignore[valid-type]
                     BeforeValidator(_exact_list(2, shape))]


Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME)]


# ---------------------------------------------------------------------------------------------
# Errors


def kind(value: Any) -> str:
    """How a wrong value is shown in a message (short: a file may hold anything)."""
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, str):
        text = repr(value)
        return f"text {text if len(text) <= 40 else text[:37] + '...'}"
    return repr(value)[:40]


def _num(x: Any) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _message(err: dict[str, Any], allowed: Callable[[], str]) -> str:
    t, ctx, v = err["type"], err.get("ctx") or {}, err.get("input")
    if t == "extra_forbidden":
        return f"unknown key (allowed here: {allowed()})"
    if t in ("float_type", "float_parsing"):
        return f"expected a number, got {kind(v)}"
    if t in ("int_type", "int_parsing", "int_from_float"):
        return f"expected a whole number, got {kind(v)}"
    if t == "string_type":
        return f"expected text, got {kind(v)}"
    if t == "bool_type":
        return f"expected true or false, got {kind(v)}"
    if t in ("list_type", "tuple_type"):
        return f"expected a list, got {kind(v)}"
    if t in ("dict_type", "model_type", "model_attributes_type"):
        return f"expected a mapping, got {kind(v)}"
    if t == "finite_number":
        return f"{v} is not a finite number"
    bounds = {"greater_than": ("gt", ">"), "greater_than_equal": ("ge", ">="),
              "less_than": ("lt", "<"), "less_than_equal": ("le", "<=")}
    if t in bounds:
        key, sign = bounds[t]
        return f"must be {sign} {_num(ctx[key])}, got {_num(v)}"
    if t == "string_too_short":
        return "must not be empty"
    if t == "string_too_long":
        return f"is too long (at most {ctx.get('max_length')} characters)"
    if t == "too_short":
        if ctx.get("min_length") == 1:
            return "must not be empty"
        return f"expected at least {ctx.get('min_length')} items, got {ctx.get('actual_length')}"
    if t == "too_long":
        return f"expected at most {ctx.get('max_length')} items, got a list of " \
               f"{ctx.get('actual_length')}"
    if t == "literal_error":
        choices = [c.strip().strip("'") for c in
                   str(ctx.get("expected", "")).replace(" or ", ", ").split(",")]
        shown = repr(v) if isinstance(v, str) else kind(v)
        if all(c.lstrip("-").isdigit() for c in choices):  # direction: 1 or -1
            return f"must be {' or '.join(choices)}, got {kind(v)}"
        return f"{shown} is not one of {', '.join(choices)}"
    if t in ("value_error", "assertion_error") and isinstance(ctx.get("error"), At):
        return ctx["error"].message
    return str(err.get("msg", "invalid value"))


def key_path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _join(path: str, sub: str) -> str:
    if not sub:
        return path
    if not path:
        return sub
    return path + sub if sub.startswith("[") else f"{path}.{sub}"


def _unwrap(t: Any) -> Any:
    while True:
        origin = get_origin(t)
        if origin is Annotated:
            t = get_args(t)[0]
        elif origin in (Union, types.UnionType):
            t = next(a for a in get_args(t) if a is not type(None))
        else:
            return t


def model_at(root: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The model class that holds the key at ``loc`` (to list what is allowed there)."""
    t: Any = root
    for part in loc:
        t = _unwrap(t)
        if isinstance(t, type) and issubclass(t, BaseModel):
            field = t.model_fields.get(str(part))
            if field is None:
                return None
            t = field.annotation
        elif get_origin(t) in (list, tuple):
            t = get_args(t)[0]
        elif get_origin(t) is dict:
            t = get_args(t)[1]
        else:
            return None
    t = _unwrap(t)
    return t if isinstance(t, type) and issubclass(t, BaseModel) else None


def allowed_keys(model: type[BaseModel] | None) -> str:
    return ", ".join(model.model_fields) if model is not None else "see docs/files.md"


def one_line(exc: ValidationError, root: type[BaseModel], source: str, what: str) -> str:
    """The first problem of ``exc`` as ``source: key.path: what is wrong``."""
    err = exc.errors(include_url=False)[0]
    loc = tuple(p for p in err["loc"])
    if "[key]" in loc:  # a mapping's key that is not a name (a number, a list)
        i = loc.index("[key]")
        path = key_path(loc[:i - 1]) if i else ""
        key = loc[i - 1] if i else "a key"
        msg = f"{key!r} is not a name (names are text)"
    elif err["type"] == "invalid_key":  # a key that is not text, in a fixed mapping
        path = key_path(loc[:-1])
        msg = f"{loc[-1]!r} is not a key here (allowed here: " \
              f"{allowed_keys(model_at(root, loc[:-1]))})"
    elif err["type"] == "missing":
        path, msg = key_path(loc[:-1]), f"missing key '{loc[-1]}'"
    elif not loc and err["type"] in ("model_type", "dict_type"):
        return (f"{source}: not a {what}: expected a YAML mapping with the keys "
                f"{allowed_keys(root)}, got {kind(err.get('input'))} (see docs/files.md)")
    else:
        path = key_path(loc)
        msg = _message(err, lambda: allowed_keys(model_at(root, loc[:-1])))
        e = (err.get("ctx") or {}).get("error")
        if isinstance(e, At):
            path = _join(path, e.path)
    return f"{source}: {path}: {msg}" if path else f"{source}: {msg}"


def printable(line: str) -> str:
    """``line`` with control characters escaped (``\\n``): a key or value from the file that
    holds a line break must not split the one-line error."""
    if line.isprintable():
        return line
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in line)


def validate(model: type[Strict], raw: Any, source: str, what: str) -> Any:
    """``raw`` (a parsed YAML/JSON document) checked against ``model``; ConfigError otherwise."""
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(printable(one_line(exc, model, source, what))) from None
    except RecursionError:
        raise ConfigError(f"{source}: nested too deeply to be a {what}") from None
