"""The gradient agents: budget, determinism, and a known optimum they must reach."""

from __future__ import annotations

import numpy as np
import pytest

import agents
import hmenv
from hmenv.spaces import Continuous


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


@pytest.mark.parametrize("bad", [{"iterations": 0}, {"polish_iterations": -1}, {"relax": "yes"}])
def test_lbfgs_refuses_bad_hyperparameters(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        agents.make("lbfgs", **bad)


@pytest.mark.parametrize("bad", [{"global_share": 0.0}, {"global_share": 1.0}, {"polished": 0}])
def test_memetic_refuses_bad_hyperparameters(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        agents.make("memetic", **bad)
