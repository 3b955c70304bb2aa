"""The package's import structure: stages import only downwards, and no module
imports itself back through others (in-function imports included: hiding a
circle inside a function is still a circle).

Layers, lowest first: the core (source, errors, model, numbers, version, config,
grammar, fileio, hints, pcal), scene, padl, plan, motion, draw, export, pipeline, batch,
cli.  A module may import its own layer and the ones below.  ``TYPE_CHECKING`` imports count
for the layer rule (a type from above is a dependency on it) but not for
circles (they never run).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "padlc"

LAYERS = [
    {"source", "errors", "model", "numbers", "version", "arrays", "config", "grammar", "fileio", "hints",
     "pcal", "cachecheck"},
    {"scene"},
    {"padl"},
    {"plan"},
    {"motion"},
    {"draw"},
    {"export"},
    {"pipeline", "why"},
    {"batch"},
    {"cli", "__main__"},
]


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["padlc", *parts])


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _resolve(mod: str, is_pkg: bool, node: ast.ImportFrom) -> list[str]:
    if node.level == 0:
        base = node.module or ""
    else:
        parts = mod.split(".")
        keep = len(parts) - node.level + (1 if is_pkg else 0)
        base = ".".join(parts[:keep] + ([node.module] if node.module else []))
    if not base.startswith("padlc"):
        return []
    # "from . import pcal" names a module; "from .x import y" names x
    return [f"{base}.{a.name}" for a in node.names] if node.module is None else [base]


def _imports(path: Path) -> list[tuple[str, bool]]:
    """(imported padlc module, under TYPE_CHECKING) for every import in ``path``."""
    mod, is_pkg = _module_name(path), _is_package(path)
    tree = ast.parse(path.read_text(encoding="utf-8"))
    typing_only: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                for n in ast.walk(sub):
                    typing_only.add(id(n))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            out.extend((m, id(node) in typing_only) for m in _resolve(mod, is_pkg, node))
        elif isinstance(node, ast.Import):
            out.extend((a.name, id(node) in typing_only) for a in node.names
                       if a.name.startswith("padlc"))
    return out


def _existing(name: str, modules: set[str]) -> str:
    """``name`` or its longest prefix that is a module ("padlc.pcal.Document" -> pcal)."""
    while name not in modules and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


def _graph() -> dict[str, list[tuple[str, bool]]]:
    files = sorted(SRC.rglob("*.py"))
    modules = {_module_name(f) for f in files}
    return {_module_name(f): [(_existing(m, modules), t) for m in (x for x in _imports(f))
                              for m, t in [m]] for f in files}


def _layer(mod: str) -> int | None:
    parts = mod.split(".")
    if len(parts) < 2:
        return None                     # padlc/__init__: the public face, above all
    for i, names in enumerate(LAYERS):
        if parts[1] in names:
            return i
    raise AssertionError(f"{mod} is in no layer: add it to LAYERS")


def test_every_module_has_a_layer() -> None:
    for mod in _graph():
        _layer(mod)


def test_stages_import_only_downwards() -> None:
    bad = []
    for mod, deps in _graph().items():
        mine = _layer(mod)
        if mine is None:
            continue
        for dep, _ in deps:
            theirs = _layer(dep)
            if theirs is not None and theirs > mine:
                bad.append(f"{mod} imports {dep}")
    assert not bad, "\n".join(bad)


def test_no_import_circles() -> None:
    graph = {m: sorted({d for d, typing in deps if not typing and d != m and d != "padlc"})
             for m, deps in _graph().items()}
    # a package's __init__ re-exporting its own modules is not a circle with them
    for m, deps in graph.items():
        graph[m] = [d for d in deps if not d.startswith(m + ".")]
    state: dict[str, int] = {}
    stack: list[str] = []
    circles: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in graph.get(m, ()):
            if state.get(d) == 1:
                circles.append(" -> ".join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not circles, "\n".join(circles)


@pytest.mark.parametrize("name", ["read_story", "compile_story", "write_plan", "read_plan",
                                  "render_document", "measure_rendering", "Config"])
def test_public_api_names(name: str) -> None:
    import padlc
    assert name in padlc.__all__
    assert getattr(padlc, name) is not None
