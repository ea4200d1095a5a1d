"""The solvers' kernels in named groups, and whether numba's on-disk cache holds them.

numba compiles each kernel on its first call in a fresh installation (once: the machine code is
cached in ``__pycache__``, or in ``NUMBA_CACHE_DIR``) and loads it from that cache on its first
call in a process (about a second). The first solve of a process whose cache is cold says so
once, at WARNING, with the measured estimate (:func:`announce_compile`);
:func:`hmenv.physics.warm_up` and ``hmenv compile`` pay the cost up front.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class KernelGroup:
    """Kernels that compile together (:mod:`hmenv.physics.warmup` compiles each by one tiny
    solve).

    Attributes:
        name: its key in :data:`KERNEL_GROUPS`.
        description: what it compiles, for a progress line.
        modules: the modules of :mod:`hmenv.physics` whose kernels it compiles.
        cold_seconds: its compile time after the groups before it in :data:`KERNEL_GROUPS`,
            measured on a 2-core machine (``experiments/bench_compile.py``, ``all``), s.
        needs: the groups whose kernels it calls, compiled before it in the same process.
    """

    name: str
    description: str
    modules: tuple[str, ...]
    cold_seconds: float
    needs: tuple[str, ...] = ()


#: Every kernel of the package, in the order that ``hmenv compile`` compiles them.
KERNEL_GROUPS = {
    group.name: group
    for group in (
        KernelGroup(
            "static", "the static solver, planar and 3-D",
            ("arrays", "banded", "kernels", "newton", "rotations"), 131.0,
        ),
        KernelGroup("batch", "the parallel batch solve", ("newton",), 5.1, ("static",)),
        KernelGroup(
            "adjoint", "the adjoint gradient and the equilibrium gap", ("banded", "kernels"),
            7.3,
        ),
        KernelGroup(
            "explicit", "the explicit dynamics",
            ("arrays", "explicit_kernels", "kernels", "rotations"), 31.5,
        ),
    )
}  # fmt: skip
#: The groups a run with each solver needs (the static one's adjoint only for gradients; the
#: explicit one's default imperfection is decided by a static solve).
SOLVER_GROUPS = {"static": ("static", "batch"), "explicit": ("static", "explicit")}


def groups(names: Iterable[str]) -> list[KernelGroup]:
    """The :class:`KernelGroup` of each of ``names``, in :data:`KERNEL_GROUPS` order;
    ValueError naming ``groups`` for an unknown one."""
    wanted = set(names)
    unknown = wanted - set(KERNEL_GROUPS)
    if unknown:
        raise ValueError(
            f"groups: expected names from {tuple(KERNEL_GROUPS)}, got {sorted(unknown)}"
        )
    return [group for name, group in KERNEL_GROUPS.items() if name in wanted]


def kernels_cached(names: Iterable[str] = SOLVER_GROUPS["static"]) -> bool:
    """Whether numba's on-disk cache holds up-to-date compiled kernels for the groups ``names``.

    A heuristic on the cache index files (``MODULE.*.nbi`` where numba keeps that module's
    cache: its ``__pycache__``, or a user-wide or ``NUMBA_CACHE_DIR`` folder): each module
    the groups compile has an index newer than its source.
    """
    modules = {module for group in groups(names) for module in group.modules}
    for name in sorted(modules):
        module = importlib.import_module(f"{__package__}.{name}")
        source = Path(module.__file__ or "")
        folders = {
            Path(path)
            for value in vars(module).values()
            if (path := getattr(getattr(value, "_cache", None), "_cache_path", None))
        } or {source.parent / "__pycache__"}
        stamp = source.stat().st_mtime
        if not any(f.stat().st_mtime >= stamp for d in folders for f in d.glob(f"{name}.*.nbi")):
            return False
    return True


def cold_seconds(names: Iterable[str]) -> float:
    """The measured cold compile time of the groups ``names`` together, s."""
    return sum(group.cold_seconds for group in groups(names))


_announced: set[str] = set()


def expect_compile() -> None:
    """The caller reports the compilation itself (``hmenv compile``, :func:`warm_up`): no
    warning from :func:`announce_compile` in this process."""
    _announced.update(SOLVER_GROUPS)


def announce_compile(solver: str, names: Iterable[str] | None = None) -> bool:
    """Once per process and solver: warn if the kernel groups ``names`` (default ``solver``'s
    :data:`SOLVER_GROUPS`) are not in the cache yet, so that the call about to compile them is
    not taken for a hang. Returns whether it warned."""
    if solver in _announced:
        return False
    _announced.add(solver)
    names = SOLVER_GROUPS[solver] if names is None else tuple(names)
    if kernels_cached(names):
        return False
    log.warning(
        "compiling the %s solver's kernels, once per installation: about %.0f s on 2 cores "
        "(`hmenv compile` or hmenv.physics.warm_up() does it ahead)",
        solver, cold_seconds(names),
    )  # fmt: skip
    return True
