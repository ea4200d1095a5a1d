"""numba's on-disk cache, kept in step with the sources of the kernels it holds.

numba drops a cached function when its own source file changes, but not when a function that it
calls changes in another file: after an edit or a ``git pull`` that touches ``kernels.py``
alone, ``newton.solve_queue`` would load its old copy of the element code from the cache (the
old physics, or a crash where the layouts moved). :func:`drop_stale` compares one digest of all
the kernels' sources (and numba's version) with the digest stamped in each folder that holds
their cache files (:data:`STAMP`). Where they differ, it removes those modules' cache files
there and stamps the new digest, so that every kernel compiles afresh, once.
:func:`drop_stale_kernels` does so for hmenv's kernels (:data:`KERNEL_SOURCES`) when
:mod:`hmenv.physics` is imported, before any of them runs (a few milliseconds).
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType

import numba

from ..atomic import replacing

#: The digest's file, in each folder of cache files.
STAMP = "hmenv-kernels.stamp"
#: The modules that the kernels are compiled from: those that define numba kernels (``njit``,
#: ``overload``, ``intrinsic``) and those whose constants they compile in
#: (``tests/test_cachestamp.py`` checks the list).
KERNEL_SOURCES = (
    "hmenv.layout",
    "hmenv.physics.arrays", "hmenv.physics.banded", "hmenv.physics.explicit_kernels",
    "hmenv.physics.kernels", "hmenv.physics.newton", "hmenv.physics.rotations",
    "hmenv.physics.workqueue",
)  # fmt: skip


def digest(sources: Iterable[Path]) -> str:
    """sha256 (hex) of numba's version and of each source file's name and bytes, in order of
    name."""
    h = hashlib.sha256(numba.__version__.encode())
    for path in sorted(Path(p) for p in sources):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def cache_folders(module: ModuleType) -> set[Path]:
    """The folders where numba keeps the cache files of ``module``'s cached kernels (its
    ``__pycache__``, a user-wide folder, or one under ``NUMBA_CACHE_DIR``); empty for a module
    without any (or under ``NUMBA_DISABLE_JIT``)."""
    return {
        Path(path)
        for value in vars(module).values()
        if (path := getattr(getattr(value, "_cache", None), "_cache_path", None))
    }


def drop_stale(modules: Iterable[ModuleType], sources: Iterable[Path]) -> int:
    """Remove the cache files of ``modules`` from every folder that holds them where that
    folder's :data:`STAMP` is not the :func:`digest` of ``sources`` (or is missing), and stamp
    the digest there. Returns the number of files removed. A folder that cannot be changed is
    left as it is (numba then caches elsewhere, or not at all)."""
    modules = list(modules)
    stamp = digest(sources)
    removed = 0
    for folder in set().union(*(cache_folders(m) for m in modules)):
        path = folder / STAMP
        try:
            if path.is_file() and path.read_text() == stamp:
                continue
            for module in modules:
                stem = Path(module.__file__ or "").stem
                for old in [*folder.glob(f"{stem}.*.nbi"), *folder.glob(f"{stem}.*.nbc")]:
                    old.unlink(missing_ok=True)
                    removed += 1
            folder.mkdir(parents=True, exist_ok=True)
            with replacing(path) as tmp:
                tmp.write_text(stamp)
        except OSError:
            continue
    return removed


def drop_stale_kernels() -> int:
    """:func:`drop_stale` of hmenv's kernels: the modules of :data:`KERNEL_SOURCES`."""
    modules = [importlib.import_module(name) for name in KERNEL_SOURCES]
    return drop_stale(modules, [Path(m.__file__ or "") for m in modules])
