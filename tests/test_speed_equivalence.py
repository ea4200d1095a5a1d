"""Speed work must leave the equilibria where they were.

The reference is tests/data/speed_equivalence.npz: two random designs of every task and their
equilibria under the default physics, solved by the code before the speed work of issue 16
(``python -m experiments.bench_static --reference FILE`` makes the same check on 1,003 designs).
The designs picked do not pass a limit point: where a multi-arm robot snaps through, the damped
descent's landing state depends on floating-point rounding, not only on the physics.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hmenv

REFERENCE = np.load(Path(__file__).parent / "data" / "speed_equivalence.npz")
TASKS = sorted({key.split("|")[0] for key in REFERENCE.files})


def test_the_reference_covers_every_task():
    assert set(TASKS) == set(hmenv.tasks.names())


@pytest.mark.parametrize("name", TASKS)
def test_equilibria_are_those_of_the_reference(name):
    task = hmenv.tasks.make(name)
    for u, want in zip(REFERENCE[f"{name}|X"], REFERENCE[f"{name}|nodes"], strict=True):
        result = hmenv.simulate(task.structure, task.space.decode(u), record_path=False)
        assert result.all_converged
        gap = np.linalg.norm(result.nodes - want, axis=-1).max() / task.length
        assert gap <= 1e-10, gap


def test_a_batch_gives_the_same_equilibria():
    task = hmenv.tasks.make("swimmer-parabola")
    x = REFERENCE["swimmer-parabola|X"]
    batch = hmenv.simulate_batch(task.structure, task.space.decode_batch(x))
    gap = np.linalg.norm(batch.nodes - REFERENCE["swimmer-parabola|nodes"], axis=-1).max()
    assert gap / task.length <= 1e-10
