"""Helpers shared by the tests: the paper's beam and designs (from :mod:`hmenv.paper`) and
target nodes built straight from the paper's formulas, apart from :mod:`hmenv.tasks`."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

import hmenv
from hmenv.paper import (
    LENGTH,
    PUBLISHED_DESIGNS,
    SHEAR_MODULUS,
    hybrid_magnetization,
    published_design,
)
from hmenv.paper import WIDTH as SIDE  # the paper's beam has a square section
from hmenv.paper import beam as paper_beam

__all__ = [
    "LENGTH",
    "PUBLISHED_DESIGNS",
    "SHEAR_MODULUS",
    "SIDE",
    "graph",
    "hybrid_magnetization",
    "kill_9_midway",
    "paper_beam",
    "paper_targets",
    "planted_cantilever_task",
    "published_design",
    "record",
    "semicircle",
]


def semicircle(n_elements: int = 20) -> np.ndarray:
    """(n_elements + 1, 3) m: Table 3's semicircle of radius L / π, at equal arc length."""
    r = 17.5 / np.pi
    return hmenv.targets.parametric(
        lambda t: (r * np.sin(t), r * (1 - np.cos(t))), np.pi, LENGTH, n_elements
    )


def graph(func, n_elements: int = 20) -> np.ndarray:
    """(n_elements + 1, 3) m: the graph z = func(x) (mm) at equal arc length."""
    return hmenv.targets.graph(func, LENGTH, n_elements)


def paper_targets(task: str, n_elements: int = 20) -> np.ndarray:
    """(n_steps, n_elements + 1, 3) m: the targets of a published design's task (Tables 3-4)."""
    if task == "table3":
        return np.stack([semicircle(n_elements)])
    if task == "swimmer-parabola":
        curves = [lambda x: 0.05 * x**2, lambda x: -0.2 * x**2]
    elif task == "swimmer-sine":
        curves = [
            lambda x: 3 * (1 - np.cos(0.06 * np.pi * x)),
            lambda x: -6 * (1 - np.cos(0.07 * np.pi * x)),
        ]
    else:
        raise ValueError(f"task: no published design for {task!r}")
    return np.stack([graph(c, n_elements) for c in curves])


def design_with_a_gradient(task, rng, tries: int = 20):
    """(x, errors, grads) of the first random design of ``task`` (in [-0.9, 0.9]^d) whose
    gradient is defined (no step jumped), by :meth:`hmenv.tasks.Task.value_and_grad`."""
    for _ in range(tries):
        x = rng.uniform(-0.9, 0.9, task.dimension)
        errors, grads = task.value_and_grad(x[None])
        if np.isfinite(grads).all():
            break
    return x, errors, grads


def planted_cantilever_task(domain, segments, seed):
    """(task, planted): a cantilever task in ``domain`` (B = 20 mT along z) whose target is the
    shape of ``planted``, a design of its own space drawn with ``seed``: its error is 0."""
    base = hmenv.tasks.Task.custom(
        [lambda x: 0.01 * x**2], [(0.0, 0.0, 20e-3)], domain, segments=segments
    )
    planted = base.space.encode(
        base.space.decode(np.random.default_rng(seed).uniform(-1, 1, base.dimension))
    )
    return base.with_targets(base.solve(planted, record_path=False).result.nodes), planted


def kill_9_midway(code: str, *args: str) -> str:
    """Run the Python ``code`` (``args`` in its ``sys.argv[1:]``) in a new process, wait for
    the first line it prints (it then blocks midway through a write) and kill -9 it; returns
    the line."""
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": f"{root}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *args], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        line = proc.stdout.readline().strip()  # type: ignore[union-attr]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL and line, (proc.returncode, line)
    return line


def record(**changes) -> dict:
    """A record of the schema a sweep writes (a random search of 10 solves on table3)."""
    good = {
        "agent": "random", "task": "table3", "seed": 0, "budget": 10, "hyperparameters": {},
        "best_error": 0.05, "n_evaluations": 10, "class": "table3", "suite": None,
        "suite_digest": None, "trace": {"solves": [1, 4], "best_error": [0.2, 0.05]},
    }  # fmt: skip
    return {**good, **changes}
