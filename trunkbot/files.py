"""Reading the files people give trunkbot, and checking the paths it will write, up front.

Every reader of a user's file (configs, scenes, keyframes, motion files) goes through
`read_text`, and every command that will write a file checks its path with `check_output`
*before* anything moves: a typo must not cost a motion, a held trunk or an earlier recording.
Errors are `ConfigError` (exit 2), one line naming the path and the next step.
"""

from __future__ import annotations

import stat
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import yaml

from trunkbot.errors import ConfigError

MAX_TEXT_BYTES = 64 * 1024 * 1024  # no trunkbot file is this big; /dev/zero would be endless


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


def read_text(path: str | Path, what: str = "file") -> str:
    """The text of a regular file; FIFOs, devices and directories are refused (they block or
    never end), and so are binary files."""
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
    if st.st_size > MAX_TEXT_BYTES:
        raise ConfigError(f"{name}: {st.st_size} bytes is too big for a {what}")
    try:
        data = p.read_bytes()
    except PermissionError:
        raise ConfigError(f"{name}: permission denied (check the file's permissions)") from None
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read it ({exc.strerror})") from None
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


def load_yaml(path: str | Path, what: str = "YAML file", source: str | None = None) -> object:
    """Parse a YAML file; a syntax error is one line with its line and column."""
    text = read_text(path, what)
    name = source if source is not None else str(path)
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{name}: {where}{problem} (fix the YAML syntax)") from None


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
