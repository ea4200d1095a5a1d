"""numba's on-disk cache kept in step with the kernels' sources (hmenv.physics.cachestamp).

The reference is numba itself: a cached kernel whose callee, in another file, has changed still
runs the old callee, which the first run below shows before the stamp is checked.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from test_imports import explicit_imports, module_files

from hmenv.physics import cachestamp

PACKAGE = Path(cachestamp.__file__).resolve().parents[1]

CALLEE = """from numba import njit

@njit(cache=True)
def f():
    return {value}
"""
CALLER = """from numba import njit
from callee import f

@njit(cache=True)
def g():
    return f() + 100
"""
RUN = """import sys
sys.path.insert(0, {folder!r})
import callee, caller
removed = 0
if {check}:
    from hmenv.physics.cachestamp import drop_stale
    removed = drop_stale([callee, caller], [callee.__file__, caller.__file__])
print(caller.g(), removed)
"""


def _run(folder: Path, check: bool) -> tuple[int, int]:
    """(g(), cache files removed) of a fresh process."""
    out = subprocess.run(
        [sys.executable, "-c", RUN.format(folder=str(folder), check=check)],
        capture_output=True, text=True, check=True, timeout=300,
    ).stdout  # fmt: skip
    value, removed = out.split()
    return int(value), int(removed)


def test_a_kernel_whose_callee_changed_in_another_file_compiles_again(tmp_path):
    (tmp_path / "callee.py").write_text(CALLEE.format(value=1))
    (tmp_path / "caller.py").write_text(CALLER)
    assert _run(tmp_path, check=True)[0] == 101  # compiled, cached, stamped
    (tmp_path / "callee.py").write_text(CALLEE.format(value=2))
    # numba alone loads the caller's old machine code, with the old callee in it.
    assert _run(tmp_path, check=False) == (101, 0)
    value, removed = _run(tmp_path, check=True)
    assert value == 102 and removed > 0
    # Stamped again: the next process keeps the fresh cache.
    assert _run(tmp_path, check=True) == (102, 0)
    assert (tmp_path / "__pycache__" / cachestamp.STAMP).is_file()


#: numba's decorators that make compiled code.
DECORATORS = {"jit", "njit", "overload", "overload_method", "intrinsic", "vectorize", "cfunc"}


def _defines_kernels(source: str) -> bool:
    """Whether a module's source imports one of numba's :data:`DECORATORS` (or uses one as
    ``numba.NAME``)."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("numba"):
            if DECORATORS & {alias.name for alias in node.names}:
                return True
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id == "numba"
            and node.attr in DECORATORS
        ):
            return True
    return False


def test_the_kernel_sources_are_every_module_that_kernels_are_compiled_from():
    listed = set(cachestamp.KERNEL_SOURCES)
    modules = module_files(PACKAGE)
    defining = {name for name, path in modules.items() if _defines_kernels(path.read_text())}
    assert defining <= listed, defining - listed
    # And what they import from, whose constants numba compiles in.
    imported = set().union(*(explicit_imports(m, modules) for m in listed))
    assert imported <= listed, imported - listed
