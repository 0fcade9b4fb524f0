"""Reading the files people give trunkbot, and checking the paths it will write, up front.

Every reader of a user's file (configs, scenes, keyframes, motion files) goes through
`read_text`, and every command that will write a file checks its path with `check_output`
*before* anything moves: a typo must not cost a motion, a held trunk or an earlier recording.
Errors are `ConfigError` (exit 2), one line naming the path and the next step.
"""

from __future__ import annotations

import re
import stat
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import yaml

from trunkbot.errors import ConfigError

MAX_TEXT_BYTES = 64 * 1024 * 1024  # no trunkbot file is this big; /dev/zero would be endless
# A YAML file (config, calibration, foods, scene, keyframes) is a few kilobytes; PyYAML is slow
# and memory-hungry on big ones, so they are capped far lower than motion files.
MAX_YAML_BYTES = 1024 * 1024
# Values in one YAML document, counting each use of an alias: "billion laughs" (aliases of
# aliases) builds a small document that is astronomically big when walked.
MAX_YAML_NODES = 200_000


def data_path(*parts: str) -> Path:
    """A file shipped inside the package (``trunkbot/data``): built-in configs, foods, scenes."""
    return Path(str(resources.files("trunkbot").joinpath("data", *parts)))


def builtin_names(folder: str = "") -> list[str]:
    """The built-in YAML files of ``trunkbot/data/<folder>``, by name (``prototype8``)."""
    return sorted(p.stem for p in data_path(folder).glob("*.yaml"))


def builtin(folder: str, name: str | Path) -> Path | None:
    """The built-in ``<folder>/<name>.yaml`` a bare ``name`` stands for, if there is one."""
    text = str(name)
    if not text or "/" in text or "\\" in text or Path(text).suffix:
        return None
    path = data_path(folder, f"{text}.yaml")
    return path if path.is_file() else None


def read_text(path: str | Path, what: str = "file", max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The text of a regular file of at most ``max_bytes``; FIFOs, devices and directories are
    refused (they block or never end), and so are binary files."""
    p = Path(path)
    name = str(path)
    if not name:
        raise ConfigError(f"an empty path was given for the {what}; give a file name")
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ConfigError(f"{name}: no such file (check the path)") from None
    except PermissionError:
        raise ConfigError(f"{name}: permission denied (check the file's permissions)") from None
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read it ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{name}: is a directory, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{name}: is not a regular file (a pipe or a device); give a "
                          f"{what} on disk")
    if st.st_size > max_bytes:
        raise ConfigError(f"{name}: {st.st_size} bytes is too big for a {what} (at most "
                          f"{max_bytes} bytes)")
    try:
        with p.open("rb") as fh:  # read(n) allocates n bytes: ask for the size stat gave
            data = fh.read(st.st_size + 1)
            if len(data) > st.st_size:  # it grew since (still being written): up to the cap
                data += fh.read(max_bytes + 1 - len(data))
    except PermissionError:
        raise ConfigError(f"{name}: permission denied (check the file's permissions)") from None
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read it ({exc.strerror})") from None
    if len(data) > max_bytes:
        raise ConfigError(f"{name}: too big for a {what} (at most {max_bytes} bytes)")
    if b"\0" in data:
        raise ConfigError(f"{name}: not a text file (is it the right {what}?)")
    try:
        return data.decode("utf-8-sig")  # a BOM from a spreadsheet or an editor is fine
    except UnicodeDecodeError:
        raise ConfigError(f"{name}: not a UTF-8 text file (is it the right {what}?)") from None


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, refusing a key given twice in one mapping (the last would win)."""


def _unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    seen: set[object] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(
                None, None, f"key '{key}' is given twice", mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _unique_mapping)
# YAML 1.2 floats: PyYAML (YAML 1.1) reads 1e-3 and 2E5 as text; people mean numbers.
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def _check_size(doc: object, name: str) -> None:
    """Refuse a document of more than MAX_YAML_NODES values once its aliases are expanded, or
    one that contains itself (``a: &a [*a]``). Each shared list or mapping is sized once, and
    nothing recurses, so a small bomb costs as little as it looks."""
    sizes: dict[int, int] = {}
    on_path: set[int] = set()

    def children(v: dict | list) -> list:
        return [*v.keys(), *v.values()] if isinstance(v, dict) else v

    stack: list[tuple[object, bool]] = [(doc, False)]
    while stack:
        v, done = stack.pop()
        if not isinstance(v, dict | list):
            continue
        key = id(v)
        if done:
            on_path.discard(key)
            sizes[key] = 1 + sum(sizes.get(id(c), 1) for c in children(v))
            if sizes[key] > MAX_YAML_NODES:
                raise ConfigError(f"{name}: more than {MAX_YAML_NODES} values (aliases "
                                  f"expanded); not a trunkbot file")
            continue
        if key in sizes:
            continue
        if key in on_path:
            raise ConfigError(f"{name}: an alias refers to the value that contains it; not a "
                              f"trunkbot file")
        on_path.add(key)
        stack.append((v, True))
        stack.extend((c, False) for c in children(v) if isinstance(c, dict | list))


def load_yaml(path: str | Path, what: str = "YAML file", source: str | None = None) -> object:
    """Parse a YAML file; a syntax error is one line with its line and column."""
    text = read_text(path, what, MAX_YAML_BYTES)
    name = source if source is not None else str(path)
    try:
        doc = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except RecursionError:
        raise ConfigError(f"{name}: nested too deeply to be a {what}") from None
    except (ValueError, TypeError, OverflowError) as exc:  # a date like 2020-02-30, a list key
        raise ConfigError(f"{name}: a value YAML cannot read ({exc}); fix it or quote it"
                          ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{name}: {where}{problem} (fix the YAML syntax)") from None
    _check_size(doc, name)
    return doc


def check_output(path: str | Path, what: str, suffixes: Iterable[str] | None = None, *,
                 overwrite: bool = True, not_same_as: Iterable[str | Path] = ()) -> Path:
    """Refuse, before anything moves, a path that cannot be written as ``what``.

    ``suffixes``: the allowed endings (".png", ".gif", …); ``overwrite=False`` refuses an
    existing file (a recording must not replace an earlier one); ``not_same_as``: input
    files this output must not replace.
    """
    name = str(path)
    if not name:
        raise ConfigError(f"an empty path was given for the {what}; give a file name")
    p = Path(path)
    allowed = tuple(s.lower() for s in suffixes) if suffixes is not None else ()
    if allowed and p.suffix.lower() not in allowed:
        raise ConfigError(f"{name}: the {what} must end in {' or '.join(allowed)}")
    for other in not_same_as:
        try:
            if Path(other).exists() and p.exists() and p.resolve() == Path(other).resolve():
                raise ConfigError(f"{name}: the {what} would overwrite the input file "
                                  f"{other}; choose another name")
        except OSError:
            continue
    if p.is_dir():
        raise ConfigError(f"{name}: is a directory; give a file name for the {what}")
    if p.exists() and not overwrite:
        raise ConfigError(f"{name}: already exists; choose a new name (a recording never "
                          f"replaces an earlier one) or delete it first")
    if p.exists() and not p.is_file():
        raise ConfigError(f"{name}: is not a regular file; give a file name for the {what}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"{name}: the folder {parent} does not exist; create it or choose "
                          f"another path for the {what}")
    existed = p.exists()
    try:  # the one sure test: open it for writing (and leave no trace)
        with p.open("ab"):
            pass
    except OSError as exc:
        raise ConfigError(f"{name}: cannot write there ({exc.strerror}); choose another "
                          f"path for the {what}") from None
    if not existed:
        p.unlink(missing_ok=True)
    return p
