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
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from .cachestamp import cache_folders

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class KernelGroup:
    """Kernels that compile together (:mod:`hmenv.physics.warmup` compiles each by one tiny
    solve).

    Attributes:
        name: its key in :data:`KERNEL_GROUPS`.
        description: what it compiles, for a progress line.
        modules: the modules of :mod:`hmenv.physics` whose kernels it compiles.
        cold_seconds: its compile time after the groups before it in its lane (:func:`lanes`),
            with the other lane beside it, measured on a 2-core machine
            (``experiments/bench_compile.py --groups lanes``), s.
        needs: the groups whose kernels it calls, compiled before it in the same process.
        entries: the kernels (``module.function`` of :mod:`hmenv.physics`) that it compiles
            and other groups link in: compiled in another process, they are waited for there
            and loaded from the cache (:mod:`hmenv.physics.childlanes`).
    """

    name: str
    description: str
    modules: tuple[str, ...]
    cold_seconds: float
    needs: tuple[str, ...] = ()
    entries: tuple[str, ...] = ()


#: Every kernel of the package, in the order that ``hmenv compile`` compiles them. The static
#: solver's entry (``static``) links in the kernels of ``parts``, ``assembly`` and ``rate``:
#: compiled before it, in its own process (``parts``) and beside it in another (``assembly``
#: and ``rate``, :func:`hmenv.physics.warmup.compile_groups`), they are loaded from the cache.
KERNEL_GROUPS = {
    group.name: group
    for group in (
        KernelGroup(
            "parts", "the static solver's banded factor, increment and stability check",
            ("banded", "kernels", "newton"), 14.7,
            entries=(
                "banded.cholesky_inplace", "banded.cholesky_shifted_into",
                "banded.cholesky_solve_inplace", "banded.cholesky_solve2_inplace",
                "kernels.apply_increment", "kernels.assemble_out_of_plane",
                "kernels.kirchhoff_positions", "newton.out_of_plane_stable",
                "newton._chords", "newton._follow_rotations",
            ),
        ),
        KernelGroup(
            "assembly", "the static solver's element assembly", ("kernels", "rotations"), 24.4,
            entries=("kernels.assemble",),
        ),
        KernelGroup(
            "rate", "the static solver's load rate", ("kernels", "newton"), 7.3, ("assembly",),
            entries=(
                "kernels.magnetic_gradient", "kernels.assemble_with_rate", "newton._load_tangent",
                "newton._correct_on_plane",
            ),
        ),
        KernelGroup(
            "static", "the static solver's continuation, planar and 3-D",
            ("arrays", "newton"), 44.1, ("parts",),
            entries=("newton.solve_queue",),
        ),
        KernelGroup("batch", "the parallel batch solve", ("newton",), 0.1, ("static",)),
        KernelGroup(
            "adjoint", "the adjoint gradient and the equilibrium gap", ("banded", "kernels"),
            4.7,
        ),
        KernelGroup(
            "explicit", "the explicit dynamics",
            ("arrays", "explicit_kernels", "kernels", "rotations"), 22.9,
        ),
    )
}  # fmt: skip
#: The groups a run with each solver needs (the static one's adjoint only for gradients; the
#: explicit one's default imperfection is decided by a static solve).
SOLVER_GROUPS = {
    "static": ("parts", "assembly", "rate", "static", "batch"),
    "explicit": ("parts", "assembly", "rate", "static", "explicit"),
}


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
        folders = cache_folders(module) or {source.parent / "__pycache__"}
        stamp = source.stat().st_mtime
        if not any(f.stat().st_mtime >= stamp for d in folders for f in d.glob(f"{name}.*.nbi")):
            return False
    return True


def compile_jobs() -> int:
    """The processes that compile kernel groups side by side: 2 where this process may run
    on two cores or more, else 1."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return 2 if (cores or 1) >= 2 else 1


def lanes(names: Iterable[str], jobs: int) -> list[list[KernelGroup]]:
    """The groups ``names`` split into at most ``jobs`` lanes, each compiled in order in a
    process of its own: first the lane of the costliest group (by ``cold_seconds``: the static
    solver's continuation, which links in the kernels that the other lanes make, and so
    compiles in the process that waits for them), then the others, longest first. A group
    that needs another of them (``KernelGroup.needs``, followed through) goes in its lane,
    the groups that need none start one each, and the two shortest lanes merge until
    ``jobs`` are left. Each lane keeps the :data:`KERNEL_GROUPS` order."""
    todo = groups(names)
    if jobs <= 1:
        return [todo]
    wanted = {group.name for group in todo}

    def root(group: KernelGroup) -> str:
        need = next((n for n in group.needs if n in wanted), None)
        return group.name if need is None else root(KERNEL_GROUPS[need])

    roots: dict[str, list[KernelGroup]] = {}
    for group in todo:
        roots.setdefault(root(group), []).append(group)

    def length(lane: list[KernelGroup]) -> float:
        return -sum(group.cold_seconds for group in lane)

    planned = sorted(roots.values(), key=length)
    while len(planned) > jobs:  # merge the two shortest, in KERNEL_GROUPS order
        shortest = planned.pop()
        planned[-1] = [group for group in todo if group in planned[-1] or group in shortest]
        planned.sort(key=length)
    costliest = max(todo, key=lambda group: group.cold_seconds)
    planned.sort(key=lambda lane: costliest not in lane)  # stable: the others by length
    return planned


def cold_seconds(names: Iterable[str], jobs: int | None = None) -> float:
    """The measured cold compile time of the groups ``names`` together in ``jobs`` processes
    (default :func:`compile_jobs`): that of the longest lane, s."""
    planned = lanes(names, compile_jobs() if jobs is None else jobs)
    return max(sum(group.cold_seconds for group in lane) for lane in planned)


_announced: set[str] = set()


def expect_compile() -> None:
    """The caller reports the compilation itself (``hmenv compile``, :func:`warm_up`): no
    warning from :func:`announce_compile` in this process."""
    _announced.update(SOLVER_GROUPS)


def announce_compile(solver: str, names: Iterable[str] | None = None, jobs: int = 1) -> bool:
    """Once per process and solver: warn if the kernel groups ``names`` (default ``solver``'s
    :data:`SOLVER_GROUPS`) are not in the cache yet, so that the call about to compile them is
    not taken for a hang, with the measured estimate for ``jobs`` processes (1: a first call
    that compiles them in this process; :func:`hmenv.physics.warm_up` passes its lanes').
    Returns whether it warned."""
    if solver in _announced:
        return False
    _announced.add(solver)
    names = SOLVER_GROUPS[solver] if names is None else tuple(names)
    if kernels_cached(names):
        return False
    side_by_side = f" in {jobs} processes side by side" if jobs > 1 else ""
    log.warning(
        "compiling the %s solver's kernels, once per installation: about %.0f s%s "
        "(`hmenv compile` or hmenv.physics.warm_up() does it ahead)",
        solver, cold_seconds(names, jobs), side_by_side,
    )  # fmt: skip
    return True
