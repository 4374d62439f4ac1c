"""The layout is the architecture: each folder a layer, and a module imports only from its own
layer or the ones below it. Read from the source (every import: at the top, inside functions,
under TYPE_CHECKING), so a shortcut through the layers fails here the day it is written."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCES = {"formation_playground": ROOT / "src" / "formation_playground",
           "formation_playground.app": ROOT / "app"}  # fmt: skip

#: From the bottom up: a module may import its own layer and every layer before it.
LAYERS = [
    # the core: the simulator and the headless API
    ["formation_playground.errors", "formation_playground.files", "formation_playground.progress"],
    ["formation_playground.maths"],  # the compiled equations and integrators
    ["formation_playground.engine"],  # which execution, stepping and whole runs
    ["formation_playground.scenario", "formation_playground.results"],
    ["formation_playground.simulation", "formation_playground.warm_up",
     "formation_playground.testing"],
    ["formation_playground.study"],
    ["formation_playground.commands"],
    ["formation_playground", "formation_playground.__main__"],  # the package's public names
    # the playground
    ["formation_playground.app", "formation_playground.app.viser_adapter"],
    ["formation_playground.app.session"],  # plain Python: no viser
    ["formation_playground.app.scene", "formation_playground.app.panels",
     "formation_playground.app.notebook"],
    ["formation_playground.app.tab"],
    ["formation_playground.app.server"],
    ["formation_playground.app.commands"],
]  # fmt: skip


def modules() -> dict[str, tuple[Path, bool]]:
    """Every module of the package: name -> (file, is a package)."""
    out = {}
    for prefix, folder in SOURCES.items():
        for f in folder.rglob("*.py"):
            parts = list(f.relative_to(folder).with_suffix("").parts)
            package = parts[-1] == "__init__"
            name = ".".join([prefix, *parts[: -1 if package else None]])
            if prefix == "formation_playground" and parts[0] == "app":
                continue
            out[name] = (f, package)
    return out


MODULES = modules()


def imports(name: str) -> set[str]:
    """The package's modules that module ``name`` imports."""
    path, package = MODULES[name]
    here = name.split(".") if package else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = here[: len(here) - node.level + 1] if node.level else []
            module = ".".join([*base, *([node.module] if node.module else [])])
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in MODULES else module
                       for a in node.names]  # fmt: skip
        else:
            continue
        found |= {t for t in targets if t in MODULES}
    found.discard(name)
    return found


def layer(name: str) -> int:
    best, rank = None, -1
    for k, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > (best or 0):
                best, rank = len(prefix), k
    assert rank >= 0, f"{name} is in no layer: add its folder to LAYERS"
    return rank


def test_every_module_is_in_a_layer() -> None:
    for name in MODULES:
        layer(name)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_a_module_imports_only_its_layer_and_those_below(name: str) -> None:
    above = {other for other in imports(name) if layer(other) > layer(name)}
    assert not above, f"{name} imports {sorted(above)} from a layer above its own"


def test_the_core_never_imports_the_playground() -> None:
    for name in MODULES:
        if not name.startswith("formation_playground.app"):
            assert not {m for m in imports(name) if m.startswith("formation_playground.app")}


def test_there_are_no_import_cycles() -> None:
    graph = {name: imports(name) for name in MODULES}
    done: set[str] = set()

    def visit(name: str, path: list[str]) -> None:
        if name in path:
            raise AssertionError("import cycle: " + " -> ".join([*path[path.index(name) :], name]))
        if name in done:
            return
        for other in sorted(graph[name]):
            visit(other, [*path, name])
        done.add(name)

    for name in sorted(graph):
        visit(name, [])


def test_the_session_layer_is_plain_python() -> None:
    """A session steps and publishes without viser (its tests need no server)."""
    for name, (path, _) in MODULES.items():
        if name.startswith("formation_playground.app.session"):
            tree = ast.parse(path.read_text())
            used = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                    for a in n.names}  # fmt: skip
            used |= {(n.module or "").split(".")[0] for n in ast.walk(tree)
                     if isinstance(n, ast.ImportFrom) and not n.level}  # fmt: skip
            assert "viser" not in used, name
