"""The gradient agents: budget, determinism, and a known optimum they must reach."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import planted_cantilever_task

import hmenv
from hmenv import agents
from hmenv.spaces import Continuous, Discrete, Hybrid


def _planted_continuous_task():
    """A Table 1-like continuous task whose target is the shape of a design of its own space:
    error 0 is reachable, at ``planted``."""
    base = hmenv.tasks.Task.custom(
        [lambda x: 0.01 * x**2], [(0.0, 0.0, 10e-3)], Continuous(-114e3, 114e3), segments=5
    )
    planted = np.random.default_rng(3).uniform(-0.8, 0.8, base.dimension)
    nodes = base.solve(planted, record_path=False).result.nodes
    return base.with_targets(nodes), planted


@pytest.mark.parametrize("name", ["lbfgs", "memetic"])
def test_gradient_agents_keep_the_budget_and_are_deterministic(name):
    task = hmenv.tasks.make("table3")
    first = agents.make(name).run(task, budget=61, seed=4)
    again = agents.make(name).run(task, budget=61, seed=4)
    assert first.n_evaluations <= 61
    assert first.best_error == again.best_error
    np.testing.assert_array_equal(first.best_x, again.best_x)
    assert first.best_error == pytest.approx(task.evaluate(first.best_x[None])[0], rel=1e-12)
    assert np.all(np.diff(first.history.best_error) <= 0)
    assert np.all(np.diff(first.history.n_evaluations) > 0)


@pytest.mark.parametrize("name", ["lbfgs", "memetic"])
def test_a_callback_counts_the_solves_the_agent_charges(name):
    # A value-and-gradient costs 2 solves and the memetic agent's CMA-ES generations count
    # every candidate: the benchmark trace (x axis of ERT and ECDFs) must count the same.
    from hmenv.benchmark.runner import Trace

    task, _ = _planted_continuous_task()
    trace = Trace()
    result = agents.make(name).run(task, budget=80, seed=1, callback=trace)
    assert trace._count == result.n_evaluations == result.history.n_evaluations[-1]
    assert np.all(np.diff(trace.solves) > 0) and trace.solves[-1] <= 80
    if name == "lbfgs":  # a continuous task: value-and-gradients only, 2 solves each
        assert all(s % 2 == 0 for s in trace.solves)


def test_lbfgs_reaches_a_planted_optimum():
    task, planted = _planted_continuous_task()
    assert task.evaluate(planted[None])[0] < 1e-9
    # Eq. 14 is a sum of norms, a cone at the optimum: L-BFGS-B gets within 0.02 % (measured
    # 0.012 %), where random search at the same budget stays at 0.7 %.
    run = agents.make("lbfgs").run(task, budget=400, seed=0)
    assert run.best_error < 2e-4
    assert agents.make("random").run(task, budget=400, seed=0).best_error > 5e-3


@pytest.mark.parametrize(
    "bad",
    [{"iterations": 0}, {"polish_iterations": -1}, {"relax": "yes"}, {"level_moves": 0},
     {"level_batch": 0}],
)  # fmt: skip
def test_lbfgs_refuses_bad_hyperparameters(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        agents.make("lbfgs", **bad)


@pytest.mark.parametrize(
    "bad", [{"global_share": 0.0}, {"global_share": 1.0}, {"polished": 0}, {"level_batch": 0}]
)
def test_memetic_refuses_bad_hyperparameters(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        agents.make("memetic", **bad)


def test_the_level_moves_are_the_one_and_two_coordinate_neighbours_best_ranked_first():
    from hmenv.agents.gradient import _Levels

    task, x = planted_cantilever_task(Hybrid(), 4, 0)  # 4 segments: (set |M|, angle) each
    levels = _Levels(task)
    gradient = np.random.default_rng(1).normal(size=task.dimension)
    moves = levels.moves(x, 0.01, gradient, limit=10_000)
    # 4 x 3 single moves and 6 pairs x 3 x 3: every one once, none the design itself
    assert moves.shape == (12 + 54, task.dimension)
    assert len({m.tobytes() for m in moves}) == moves.shape[0]
    changed = moves != x
    assert not changed[:, 1::2].any()  # the angles stay
    assert set(changed.sum(axis=1)) == {1, 2}
    np.testing.assert_array_equal(task.space.encode(task.space.decode(moves[0])), moves[0])
    # the ranking: |error + gradient . (relaxed step)|, the relaxed |M| being linear in |M|
    mags = np.linalg.norm(
        np.array([task.space.decode(m).magnetization[::5] for m in moves]), axis=-1
    )
    base = np.linalg.norm(task.space.decode(x).magnetization[::5], axis=-1)
    step = (mags - base) / 114e3 * 2.0  # relaxed u of |M| in [0, 114 kA/m] is linear
    key = np.abs(0.01 + step @ gradient[0::2])
    assert np.all(np.diff(key) >= -1e-12)
    assert levels.moves(x, 0.01, gradient, limit=7).shape[0] == 7


SEVEN_LEVELS = Discrete((-114e3, -76e3, -38e3, 0, 38e3, 76e3, 114e3))  # Table 2's M_x


@pytest.mark.slow
def test_lbfgs_finds_a_planted_discrete_optimum():
    # Five segments of Table 2's seven levels: 16,807 designs, one of error 0. The level search
    # after the snap reaches it from every start tried (measured: seeds 0-2); random search
    # and CMA-ES at the same budget stay at 1.6-2.9 %.
    task, planted = planted_cantilever_task(SEVEN_LEVELS, 5, 100)
    assert task.evaluate(planted[None])[0] < 1e-12
    for seed in (0, 1):
        run = agents.make("lbfgs").run(task, budget=400, seed=seed)
        np.testing.assert_array_equal(run.best_x, planted)
    assert agents.make("random").run(task, budget=400, seed=0).best_error > 1e-2
    assert agents.make("cmaes").run(task, budget=400, seed=0).best_error > 1e-2


def test_the_level_search_ends_where_no_one_or_two_level_move_helps():
    # Where it misses the planted design, the best design must still be a local optimum of
    # every move of one or two segments, enumerated here independently of the agent.
    import itertools

    task, planted = planted_cantilever_task(SEVEN_LEVELS, 5, 101)
    run = agents.make("lbfgs", level_moves=10_000).run(task, budget=600, seed=0)
    assert run.best_error > 1e-3  # not the planted design: a real local optimum
    centres = -1.0 + (2.0 * np.arange(7) + 1.0) / 7
    level = np.rint((run.best_x + 1.0) * 3.5 - 0.5).astype(int)
    neighbours = set()
    for r in (1, 2):
        for where in itertools.combinations(range(5), r):
            for to in itertools.product(range(7), repeat=r):
                if all(level[w] != t for w, t in zip(where, to, strict=True)):
                    moved = level.copy()
                    moved[list(where)] = to
                    neighbours.add(tuple(moved))
    assert len(neighbours) == 5 * 6 + 10 * 36
    errors = task.evaluate(centres[np.array(sorted(neighbours))])
    assert errors.min() >= run.best_error


class _Bowl:
    """A gradient task that is not a hmenv Task: error |u - c|² on the continuous space of a
    small cantilever task (which decodes the designs), its gradient 2 (u - c)."""

    def __init__(self):
        self.task = hmenv.tasks.Task.custom(
            [lambda x: 0.01 * x**2], [(0.0, 0.0, 10e-3)], Continuous(-114e3, 114e3), segments=3
        )
        self.space, self.dimension, self.budget = self.task.space, self.task.dimension, 100
        self.centre = np.linspace(-0.5, 0.5, self.dimension)

    def evaluate(self, X):
        return ((np.asarray(X, float) - self.centre) ** 2).sum(axis=1)

    def value_and_grad(self, X):
        X = np.asarray(X, float)
        return self.evaluate(X), 2 * (X - self.centre)

    def relaxed(self):
        return self


def test_the_inverse_agent_on_a_task_without_a_gap_is_the_memetic_agent():
    bowl = _Bowl()
    inverse = agents.make("inverse").run(bowl, budget=60, seed=2)
    memetic = agents.make("memetic").run(bowl, budget=60, seed=2)
    assert inverse.best_error == memetic.best_error < 1e-6
    np.testing.assert_array_equal(inverse.best_x, memetic.best_x)
    np.testing.assert_array_equal(inverse.history.best_error, memetic.history.best_error)


def test_the_inverse_agent_takes_the_memetic_settings_and_checks():
    inverse, memetic = agents.make("inverse"), agents.make("memetic")
    assert isinstance(inverse, agents.Memetic)
    assert memetic.settings.items() <= inverse.settings.items()  # the same fields and defaults
    for bad in ({"global_share": 0.0}, {"polished": 0}, {"level_batch": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            agents.make("inverse", **bad)


def test_value_and_grad_is_the_task_gradient_at_each_design():
    # The gradient's correctness: tests/test_adjoint.py (against central differences).
    task, _ = _planted_continuous_task()
    X = np.random.default_rng(5).uniform(-0.5, 0.5, (2, task.dimension))
    errors, grads = task.value_and_grad(X)
    for x, error, grad in zip(X, errors, grads, strict=True):
        solution = task.solve(x, record_path=False)
        assert solution.error == error
        np.testing.assert_array_equal(task.gradient(x), grad)
        g = task.gradient(task.space.decode(x), solution)  # in SI, then through the space
        assert g.defined
        via = task.space.decode_vjp(x, g.magnetization, g.fields, g.shear_modulus)
        np.testing.assert_array_equal(via, grad)
