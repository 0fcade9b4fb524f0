"""The layers of docs/DESIGN.md hold: no forbidden import, no import cycle, no tracked symlink.

Every ``import`` in ``trunkbot/`` is read from the source with ``ast`` (imports inside
functions included, ``if TYPE_CHECKING:`` ones too), so a lazy import cannot hide a leak.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "trunkbot"

# (importer prefix, imported prefix, why it must never happen)
FORBIDDEN = [
    ("trunkbot", "trunkbot.cli", "the library never imports the command line"),
    ("trunkbot", "trunkbot.commands", "the library never imports the command line"),
    ("trunkbot.hardware", "trunkbot.sim", "the real bus never depends on the emulator"),
    ("trunkbot.controller", "trunkbot.sim", "the control loop runs hardware and emulator alike"),
    ("trunkbot.safety", "trunkbot.sim", "the control loop runs hardware and emulator alike"),
    ("trunkbot.sim", "trunkbot.planning", "the simulator never imports the planner it checks"),
    ("trunkbot.sim", "trunkbot.behaviors.feeding",
     "the simulator never imports the planner it checks"),
    ("trunkbot.sim", "trunkbot.behaviors.grasp",
     "the simulator never imports the planner it checks"),
    ("trunkbot.config", "trunkbot.model", "data flows config -> model, never back"),
    ("trunkbot.model", "trunkbot.behaviors", "the model knows no behaviour"),
]
# The command line itself (it may import everything).
CLI = ("trunkbot.cli", "trunkbot.commands", "trunkbot.__main__")

# Known violations, each owned by work in progress elsewhere; remove an entry when it is fixed
# (the test fails on an entry that no longer happens, so the list cannot go stale).
KNOWN: dict[tuple[str, str], str] = {}


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path: Path, name: str, known: set[str]) -> set[str]:
    """The trunkbot modules ``path`` imports anywhere in its body."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # "from trunkbot.hardware import control_table" imports the submodule
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in known else module
                       for a in node.names]
        else:
            continue
        for target in targets:
            if target == "trunkbot" or target.startswith("trunkbot."):
                while target not in known and "." in target:
                    target = target.rsplit(".", 1)[0]  # an attribute of a module
                if target != name:
                    out.add(target)
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    known = set(modules)
    return {name: _imports(path, name, known) for name, path in modules.items()}


def _under(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def test_the_import_reader_sees_imports_inside_functions(tmp_path: Path) -> None:
    # the reader itself: a lazy import counts like a top-level one
    src = tmp_path / "lazy.py"
    src.write_text("def f():\n    from trunkbot.sim import chain\n    import trunkbot.cli\n")
    found = _imports(src, "trunkbot.x", {"trunkbot", "trunkbot.sim", "trunkbot.sim.chain",
                                           "trunkbot.cli"})
    assert found == {"trunkbot.sim.chain", "trunkbot.cli"}


def test_no_forbidden_import() -> None:
    graph = _graph()
    bad, seen_known = [], set()
    for importer, targets in graph.items():
        if any(_under(importer, c) for c in CLI):
            continue
        for target in targets:
            for src, dst, why in FORBIDDEN:
                if _under(importer, src) and _under(target, dst):
                    if (importer, target) in KNOWN:
                        seen_known.add((importer, target))
                        continue
                    bad.append(f"{importer} imports {target}: {why}")
    assert not bad, "\n".join(sorted(set(bad)))
    stale = set(KNOWN) - seen_known
    assert not stale, f"fixed, remove from KNOWN: {sorted(stale)}"


def test_no_import_cycle() -> None:
    graph = _graph()
    # Tarjan's strongly connected components: any component of two or more is a cycle
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_no_module_is_a_god_module() -> None:
    # one module, one idea: a few hundred lines (the hard cap of the code standards)
    exempt = {
        # the physics plant's hooks took it past 600; the write addressing and the value
        # checks are in sim/write_rules.py
        "trunkbot.sim.servo": 630,
    }
    long = {name: len(path.read_text(encoding="utf-8").splitlines())
            for name, path in _modules().items()}
    assert not {n: k for n, k in long.items() if k > exempt.get(n, 600)}


@pytest.mark.parametrize("top", ["trunkbot", "tests", "docs", "benchmarks", "."])
def test_no_tracked_symlink(top: str) -> None:
    # symlinks break on Windows checkouts; the data's one home is trunkbot/data
    root = REPO / top
    links = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if not d.startswith(".") and d != "__pycache__"
                       and not d.endswith(".egg-info")]
        if top == ".":
            dirnames[:] = []  # the top level only; the others are walked themselves
        links += [os.path.join(dirpath, n) for n in dirnames + filenames
                  if os.path.islink(os.path.join(dirpath, n))]
    assert not links


def test_only_the_command_line_prints() -> None:
    printing = []
    for name, path in _modules().items():
        if any(_under(name, c) for c in CLI):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        printing += [f"{name}:{node.lineno}" for node in ast.walk(tree)
                     if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                     and node.func.id == "print"]
    assert not printing, "library code uses logging, not print: " + ", ".join(printing)
