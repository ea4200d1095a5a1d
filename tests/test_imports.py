"""The package's import graph: every arrow points down (no cycles), and nothing below the
package root imports the root.

The graph is read from the source with ``ast`` (no module is imported): top-level and
function-level imports count, ``if TYPE_CHECKING:`` blocks do not (they never run), relative
imports are resolved, ``from pkg import name`` is an import of ``pkg.name`` where that is a
module, and importing ``a.b.c`` also runs ``a.b``'s ``__init__`` (an arrow to ``a.b``, unless
``a.b`` already encloses the importer).
"""

from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "hmenv"


def module_files(package: Path) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` file under ``package``."""
    modules = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _runtime_imports(tree: ast.AST):
    """The Import and ImportFrom nodes of ``tree`` outside ``if TYPE_CHECKING:`` bodies."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _enclosing(name: str, modules: dict[str, Path]) -> str | None:
    """The longest prefix of dotted ``name`` that is one of ``modules``, or None."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        prefix = ".".join(parts[:k])
        if prefix in modules:
            return prefix
    return None


def explicit_imports(name: str, modules: dict[str, Path]) -> set[str]:
    """The modules of ``modules`` that module ``name`` imports, as written in its source."""
    path = modules[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in _runtime_imports(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [_enclosing(alias.name, modules) for alias in node.names]
        else:
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            targets = [
                f"{origin}.{alias.name}"
                if f"{origin}.{alias.name}" in modules
                else _enclosing(origin, modules)
                for alias in node.names
            ]
        found.update(t for t in targets if t is not None)
    found.discard(name)
    return found


def import_graph(modules: dict[str, Path], root: str) -> dict[str, set[str]]:
    """Module -> the modules running it imports: its explicit imports and, for each, the
    packages enclosing it below ``root`` that do not enclose the importer (their ``__init__``
    runs first)."""
    graph = {}
    for name in modules:
        arrows = set()
        for target in explicit_imports(name, modules):
            arrows.add(target)
            parts = target.split(".")
            for k in range(2, len(parts)):
                parent = ".".join(parts[:k])
                if parent != root and not (name == parent or name.startswith(parent + ".")):
                    arrows.add(parent)
        graph[name] = arrows
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle ``[a, b, ..., a]`` per strongly connected component that has one (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            components.append(component)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    found = []
    for component in components:
        start = min(component)
        if len(component) == 1 and start not in graph.get(start, ()):
            continue
        # breadth-first from start back to start, inside the component
        previous: dict[str, str] = {}
        frontier = [start]
        while start not in previous:
            step = []
            for v in frontier:
                for w in sorted(graph[v] & component):
                    if w not in previous:
                        previous[w] = v
                        step.append(w)
            frontier = step
        path = [start]
        v = previous[start]
        while v != start:
            path.append(v)
            v = previous[v]
        found.append([start, *reversed(path[1:]), start])
    return found


def test_the_package_has_no_import_cycle():
    graph = import_graph(module_files(PACKAGE), "hmenv")
    found = [" -> ".join(c) for c in cycles(graph)]
    assert not found, "import cycles:\n" + "\n".join(found)


def test_no_module_below_the_root_imports_the_root():
    modules = module_files(PACKAGE)
    importers = sorted(
        n for n in modules if n != "hmenv" and "hmenv" in explicit_imports(n, modules)
    )
    assert not importers, f"these modules import the package root hmenv: {importers}"


def _write(root: Path, files: dict[str, str]) -> dict[str, Path]:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return module_files(root / "pkg")


def test_the_walker_resolves_relative_submodule_and_lazy_imports(tmp_path):
    modules = _write(
        tmp_path,
        {
            "pkg/__init__.py": "from . import a\n",
            "pkg/a.py": "from .sub import b\n",
            "pkg/sub/__init__.py": "",
            "pkg/sub/b.py": "def f():\n    from ..c import g\n",
            "pkg/c.py": "import pkg.sub.b as alias\nfrom . import VERSION\n",
        },
    )
    graph = import_graph(modules, "pkg")
    assert graph["pkg"] == {"pkg.a"}
    assert graph["pkg.a"] == {"pkg.sub.b", "pkg.sub"}  # the subpackage's __init__ runs first
    assert graph["pkg.sub.b"] == {"pkg.c"}  # function-level, two dots up
    assert graph["pkg.c"] == {"pkg.sub.b", "pkg.sub", "pkg"}  # VERSION is no module: the root
    assert cycles(graph) == [["pkg", "pkg.a", "pkg.sub.b", "pkg.c", "pkg"]]
    (tmp_path / "pkg" / "c.py").write_text("import pkg.sub.b as alias\n")
    assert cycles(import_graph(modules, "pkg")) == [["pkg.c", "pkg.sub.b", "pkg.c"]]


def test_the_walker_leaves_out_type_checking_blocks(tmp_path):
    modules = _write(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/a.py": "from . import b\n",
            "pkg/b.py": (
                "import typing\nfrom typing import TYPE_CHECKING\n"
                "if TYPE_CHECKING:\n    from .a import X\nelse:\n    from . import c\n"
                "if typing.TYPE_CHECKING:\n    from . import a\n"
            ),
            "pkg/c.py": "",
        },
    )
    graph = import_graph(modules, "pkg")
    assert graph["pkg.b"] == {"pkg.c"}
    assert cycles(graph) == []
    (tmp_path / "pkg" / "c.py").write_text("from .a import X\n")
    assert cycles(import_graph(modules, "pkg")) == [["pkg.a", "pkg.b", "pkg.c", "pkg.a"]]


def _type_checking_names(path: Path) -> set[str]:
    """The names bound by the imports inside the ``if TYPE_CHECKING:`` blocks of ``path``."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for stmt in ast.walk(node):
                if isinstance(stmt, ast.Import | ast.ImportFrom):
                    names.update(alias.asname or alias.name for alias in stmt.names)
    return names


def test_the_front_door_names_are_reachable_and_seen_by_type_checkers():
    import hmenv

    lazy = set(hmenv._LAZY_NAMES) | hmenv._LAZY_SUBMODULES
    assert _type_checking_names(PACKAGE / "__init__.py") == lazy
    assert set(hmenv.__all__) - {"__version__", "register_envs"} <= lazy
    # The torch extra's modules, where it is not installed, say how to install it.
    needs_torch = set() if importlib.util.find_spec("torch") else {"torch", "amortized"}
    for name in sorted(needs_torch):
        with pytest.raises(ImportError, match=r"hmenv\.\w+ needs torch, the optional 'torch'"):
            getattr(hmenv, name)
    for name in sorted((lazy | set(hmenv.__all__)) - needs_torch):
        assert getattr(hmenv, name) is not None, name
        assert name in dir(hmenv), name
    assert hmenv.Design is __import__("hmenv.design").design.Design
    assert callable(hmenv.suites.make) and callable(hmenv.fabrication.make_plan)
    assert hmenv.agents.names()


def test_import_hmenv_compiles_no_kernel():
    script = (
        "from numba.core import event\n"
        "class Count(event.Listener):\n"
        "    n = 0\n"
        "    def on_start(self, ev): Count.n += 1\n"
        "    def on_end(self, ev): pass\n"
        "with event.install_listener('numba:compile', Count()):\n"
        "    import hmenv\n"
        "print(Count.n)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        check=True,
        cwd=PACKAGE.parent,
        env={**os.environ, "PYTHONPATH": str(PACKAGE.parent)},
    )
    assert out.stdout.strip() == "0"
