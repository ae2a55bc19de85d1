"""The project's modules import each other in layers, without circles.

Every module of smc_gym/, agents/, train/ and eval/ is parsed with ``ast`` (never imported)
and every import counts: at the top, inside functions, under ``if TYPE_CHECKING:``, in
``try`` blocks, ``importlib.import_module("a.b")`` with a literal name; relative imports are
resolved. An import ``a.b.c`` (or ``from a.b import c``, c a module) is an edge to the module
``a.b.c`` itself, not to the packages ``a`` and ``a.b`` above it (Python has started those
already when it gets there); ``from a.b import name`` (name not a module) is an edge to ``a.b``.

Rules:

* no import circle among the project's modules;
* imports run downward, ``smc_gym`` < ``agents`` < ``eval`` < ``train``: smc_gym never imports
  agents, train or eval; agents never imports train or eval; eval never imports train;
* a compiled kernel is declared on the class that owns the law: a plant's kernel module
  (``agents.<plant>.kernel``) imports only downward and is imported only by the modules of the
  classes that declare a ``kernel_law``; :mod:`agents.base` and :mod:`agents.compiled` import
  no controller.

The violations that still exist outside agents' controllers are listed below by name (each to
be removed by the redesign). A new violation fails, and so does a listed one that is gone:
then remove it from its list, so the lists only shrink.
"""

from __future__ import annotations

import ast
from collections import deque
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("smc_gym", "agents", "eval", "train")  # lowest layer first
# top-level package -> the packages it must never import
FORBIDDEN = {"smc_gym": {"agents", "eval", "train"}, "agents": {"eval", "train"}, "eval": {"train"}}

# import edges (importer, imported) allowed to close a circle; to be removed by the redesign
KNOWN_CYCLE_EDGES: set[tuple[str, str]] = set()
# import edges (importer, imported) allowed to point up the layers; to be removed by the redesign
KNOWN_LAYER_EDGES: set[tuple[str, str]] = set()


# ----------------------------------------------------------------------------- the graph
def find_modules(root: Path, packages) -> dict[str, tuple[Path, bool]]:
    """{dotted module name: (file, is a package __init__)} of every .py file under the packages."""
    mods = {}
    for pkg in packages:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            mods[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    return mods


def _project_module(name: str, mods) -> str | None:
    """The longest prefix of ``name`` that is a project module (None: not the project's)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        n = ".".join(parts[:i])
        if n in mods:
            return n
    return None


def _literal_import_call(node: ast.Call) -> str | None:
    """``importlib.import_module("a.b")`` / ``import_module("a.b")`` / ``__import__("a.b")``'s name."""
    f = node.func
    fname = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
    if fname in ("import_module", "__import__") and node.args:
        a = node.args[0]
        if isinstance(a, ast.Constant) and isinstance(a.value, str) and not a.value.startswith("."):
            return a.value
    return None


def module_imports(mod: str, mods) -> dict[str, int]:
    """{imported project module: first line} of every import in ``mod`` (see the module docstring)."""
    f, is_pkg = mods[mod]
    tree = ast.parse(f.read_text(encoding="utf-8"), str(f))
    here = mod.split(".") if is_pkg else mod.split(".")[:-1]
    out: dict[str, int] = {}

    def add(target: str | None, line: int) -> None:
        if target is not None and target != mod:
            out[target] = min(line, out.get(target, line))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                add(_project_module(a.name, mods), node.lineno)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level - 1 > len(here) - 1:
                    raise AssertionError(f"{f}:{node.lineno}: relative import beyond the top-level package")
                base = ".".join(here[: len(here) - (node.level - 1)])
                full = f"{base}.{node.module}" if node.module else base
            else:
                full = node.module
            for a in node.names:
                sub = f"{full}.{a.name}"
                add(sub if sub in mods else _project_module(full, mods), node.lineno)
        elif isinstance(node, ast.Call):
            name = _literal_import_call(node)
            if name:
                add(_project_module(name, mods), node.lineno)
    return out


def import_graph(root: Path = ROOT, packages=PACKAGES):
    """(modules, {module: {imported module: line}})."""
    mods = find_modules(root, packages)
    return mods, {m: module_imports(m, mods) for m in mods}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle [m0, m1, ..., m0] of ``graph`` ({module: imported modules}), or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour = dict.fromkeys(graph, WHITE)
    for start in sorted(graph):
        if colour[start] != WHITE:
            continue
        path, stack = [start], [iter(sorted(graph[start]))]
        colour[start] = GREY
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                colour[path.pop()] = BLACK
                stack.pop()
            elif colour.get(nxt, BLACK) == GREY:
                return path[path.index(nxt):] + [nxt]
            elif colour.get(nxt, BLACK) == WHITE:
                colour[nxt] = GREY
                path.append(nxt)
                stack.append(iter(sorted(graph[nxt])))
    return None


def reaches(graph: dict[str, set[str]], src: str, dst: str) -> bool:
    seen, todo = {src}, deque([src])
    while todo:
        for n in graph.get(todo.popleft(), ()):
            if n == dst:
                return True
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return False


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def _where(mods, edges, a: str, b: str) -> str:
    return f"{mods[a][0].relative_to(ROOT).as_posix()}:{edges[a][b]} ({a} -> {b})"


# ----------------------------------------------------------------------------- the rules
def test_the_graph_sees_every_kind_of_import(graph):
    """Guards the parser on the real tree: a lazy import inside a method counts."""
    mods, edges = graph
    assert {"smc_gym.jit", "agents.base", "agents.usv.asofntsmc", "eval.cli", "train.cli"} <= set(mods)
    assert "agents.usv.common" in edges["agents.usv.asofntsmc"]  # top level
    assert "agents.usv.kernel" in edges["agents.usv.asofntsmc"]  # inside kernel_env()
    assert "agents.compiled" in edges["agents.base"]  # inside compiled(), `from agents import compiled`


def test_parser_resolves_relative_type_checking_and_function_imports(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from . import a\n")
    (pkg / "a.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text(
        "import os\n\ndef f():\n    from ..a import x\n    from . import c\n    import pkg.sub.c as cc\n")
    (pkg / "sub" / "c.py").write_text("import importlib\nm = importlib.import_module('pkg')\nfrom .. import *\n")
    mods, edges = import_graph(tmp_path, ("pkg",))
    assert edges == {"pkg": {"pkg.a": 1}, "pkg.a": {"pkg.sub.b": 3}, "pkg.sub": {},
                     "pkg.sub.b": {"pkg.a": 4, "pkg.sub.c": 5}, "pkg.sub.c": {"pkg": 2}}
    g = {m: set(e) for m, e in edges.items()}
    assert find_cycle(g) == ["pkg.a", "pkg.sub.b", "pkg.a"]
    g["pkg.sub.b"] = {"pkg.sub.c"}
    assert find_cycle(g) == ["pkg", "pkg.a", "pkg.sub.b", "pkg.sub.c", "pkg"]
    assert reaches(g, "pkg.sub.c", "pkg.sub.b") and not reaches(g, "pkg.sub", "pkg")
    g["pkg.sub.c"] = set()
    assert find_cycle(g) is None


def test_no_import_circle(graph):
    mods, edges = graph
    g = {m: {t for t in e if (m, t) not in KNOWN_CYCLE_EDGES} for m, e in edges.items()}
    cycle = find_cycle(g)
    assert cycle is None, "import circle:\n  " + "\n  ".join(
        _where(mods, edges, a, b) for a, b in zip(cycle, cycle[1:]))


def test_known_circles_still_exist(graph):
    """The allowlist only shrinks: an entry whose circle is gone must be removed from it."""
    _, edges = graph
    g = {m: set(e) for m, e in edges.items()}
    for a, b in sorted(KNOWN_CYCLE_EDGES):
        assert b in g.get(a, ()) and reaches(g, b, a), (
            f"{a} -> {b} no longer closes an import circle: remove it from KNOWN_CYCLE_EDGES in {Path(__file__).name}")


def test_imports_run_downward(graph):
    mods, edges = graph
    bad = [
        _where(mods, edges, m, t)
        for m, e in sorted(edges.items())
        for t in sorted(e)
        if t.split(".")[0] in FORBIDDEN.get(m.split(".")[0], ()) and (m, t) not in KNOWN_LAYER_EDGES
    ]
    assert not bad, ("imports up the layers (smc_gym < agents < eval < train):\n  " + "\n  ".join(bad))


def test_known_upward_imports_still_exist(graph):
    """The allowlist only shrinks: an entry that is gone must be removed from it."""
    _, edges = graph
    for a, b in sorted(KNOWN_LAYER_EDGES):
        assert b in edges.get(a, ()), (
            f"{a} no longer imports {b}: remove it from KNOWN_LAYER_EDGES in {Path(__file__).name}")


def test_compiled_kernels_are_declared_by_the_class_that_owns_the_law(graph):
    """A kernel module imports only downward; only the module of a class that declares a
    ``kernel_law`` imports it; the bases and agents.compiled import no controller."""
    import importlib

    from agents.base import ComponentPolicy
    from agents.registry import PLANTS

    mods, edges = graph
    for plant in PLANTS:
        importlib.import_module(f"agents.{plant}")  # its controllers
    owners, todo = set(), [ComponentPolicy]
    while todo:
        cls = todo.pop()
        todo += cls.__subclasses__()
        if cls.__dict__.get("kernel_law") is not None:
            owners.add(cls.__module__)
    assert {"agents.usv.asofntsmc", "agents.hover.common"} <= owners

    kernels = {m for m in mods if m.startswith("agents.") and m.rsplit(".", 1)[-1] == "kernel"}
    assert {"agents.usv.kernel", "agents.hover.kernel"} <= kernels
    for k in sorted(kernels):
        plant = k.rsplit(".", 1)[0]
        up = sorted(t for t in edges[k] if _in_agents(t) and t not in ("agents.compiled", f"{plant}.common"))
        assert not up, f"{k} imports {up}: a kernel module imports only agents.compiled, {plant}.common and smc_gym"
        importers = sorted(m for m, e in edges.items() if k in e and m not in owners)
        assert not importers, f"{importers} import {k} but declare no kernel_law: only the law's owner builds its kernel"
    # what the modules of the bases that own no law (and the generic compile hook) may import of agents
    allowed = {"agents.base": {"agents.compiled"}, "agents.compiled": set(), "agents.usv.common": {"agents.base"}}
    for base, ok in allowed.items():
        mine = sorted(t for t in edges[base] if _in_agents(t) and t not in ok)
        assert not mine, f"{base} owns no law and imports {mine}: a base never imports a controller or kernel module"


def _in_agents(module: str) -> bool:
    return module == "agents" or module.startswith("agents.")
