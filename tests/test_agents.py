"""Search agents: the shared run loop, the paper's GA, PSO and SA as documented, CMA-ES, DE,
random search; checked on cheap analytic tasks and, briefly, on a real one."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

import hmenv
from hmenv import agents
from hmenv.agents.ga import fitness, mutate, roulette, single_point_crossover
from hmenv.agents.pso import inertia
from hmenv.agents.sa import SA, SASearch, metropolis, temperature

ALL = ("ga", "pso", "sa", "cmaes", "de", "random")
POPULATION = {"ga": 100, "pso": 100, "de": 50, "random": 100}


class Space:
    def __init__(self, levels):
        self.levels = np.asarray(levels, np.int64)

    def decode(self, x):
        return ("decoded", tuple(x))


class Quadratic:
    """A Task-like object: f(u) = sum((u - optimum)²) (or Rastrigin) on [-1, 1]^d.

    Records every evaluate call's batch so the tests can count solves and calls.
    """

    def __init__(self, dimension=5, optimum=0.3, levels=None, budget=5000, rastrigin=False):
        self.dimension, self.budget, self.rastrigin = dimension, budget, rastrigin
        self.optimum = np.broadcast_to(np.asarray(optimum, float), (dimension,))
        self.space = Space(np.zeros(dimension, int) if levels is None else levels)
        self.batches = []

    def evaluate(self, X):
        X = np.clip(np.asarray(X, float), -1, 1)
        self.batches.append(X.copy())
        z = X - self.optimum
        if self.rastrigin:
            return (z**2 - 0.1 * np.cos(2 * np.pi * z) + 0.1).sum(axis=1)
        return (z**2).sum(axis=1)

    @property
    def solves(self):
        return sum(len(b) for b in self.batches)


# --- the interface --------------------------------------------------------------------------


def test_registry():
    # The gradient agents: tests/test_gradient_agents.py; the inverse agent: tests/test_gap.py;
    # the RL agents: tests/test_rl.py.
    assert agents.names() == (*ALL, "lbfgs", "memetic", "inverse", "sac", "ppo")
    for name in ALL:
        agent = agents.make(name)
        assert agent.name == name and isinstance(agent.settings, dict)
    with pytest.raises(ValueError, match="name"):
        agents.make("nope")


@pytest.mark.parametrize(
    "name, kwargs, argument",
    [
        ("ga", {"population": 1}, "population"),
        ("ga", {"pc": 1.5}, "pc"),
        ("ga", {"pm": -0.1}, "pm"),
        ("ga", {"elite": 100}, "elite"),
        ("ga", {"fitness": "rank"}, "fitness"),
        ("ga", {"mutation_scale": 0.0}, "mutation_scale"),
        ("pso", {"particles": 0}, "particles"),
        ("pso", {"w_min": 1.0}, "w_min"),
        ("pso", {"v_max": 0.0}, "v_max"),
        ("pso", {"c1": "2"}, "c1"),
        ("sa", {"cooling": 1.5}, "cooling"),
        ("sa", {"chain_length": 0}, "chain_length"),
        ("sa", {"error_scale": 0.0}, "error_scale"),
        ("cmaes", {"sigma0": -1.0}, "sigma0"),
        ("cmaes", {"popsize": 1}, "popsize"),
        ("de", {"mutation": (1.0, 2.5)}, "mutation"),
        ("de", {"strategy": "best9"}, "strategy"),
        ("random", {"batch": 0}, "batch"),
    ],
)
def test_hyperparameters_are_validated(name, kwargs, argument):
    with pytest.raises(ValueError, match=argument):
        agents.make(name, **kwargs)
    with pytest.raises(TypeError):
        agents.make(name, no_such_argument=1)


def test_run_arguments_are_validated():
    with pytest.raises(ValueError, match="budget"):
        agents.make("ga").run(Quadratic(), budget=0)
    with pytest.raises(ValueError, match="seed"):
        agents.make("ga").run(Quadratic(), seed=-1)


@pytest.mark.parametrize("name", ALL)
def test_same_seed_same_result_other_seed_differs(name):
    runs = [agents.make(name).run(Quadratic(rastrigin=True), 600, seed) for seed in (3, 3, 4)]
    a, b, c = runs
    np.testing.assert_array_equal(a.best_x, b.best_x)
    assert a.best_error == b.best_error
    np.testing.assert_array_equal(a.history.best_error, b.history.best_error)
    np.testing.assert_array_equal(a.history.mean_error, b.history.mean_error)
    assert not np.array_equal(a.best_x, c.best_x)


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("budget", [1, 7, 149, 333])
def test_budget_is_never_exceeded(name, budget):
    task = Quadratic()
    run = agents.make(name).run(task, budget=budget, seed=0)
    assert task.solves == run.n_evaluations == budget
    assert run.history.n_evaluations[-1] == budget
    if name in POPULATION:  # one evaluate call per generation, the last one cut
        sizes = [len(b) for b in task.batches]
        assert len(sizes) == len(run.history.n_evaluations)
        assert max(sizes) <= POPULATION[name]
        assert len(set(sizes[1:-1])) <= 1  # GA: 100, then 95 children + 5 elites


def test_budget_defaults_to_the_tasks():
    task = Quadratic(budget=250)
    assert agents.make("pso").run(task).n_evaluations == 250


# Squared distance to the optimum reached by every seed of 0..2 at 5000 solves, d = 5.
TOLERANCE = {"ga": 0.05, "pso": 1e-4, "sa": 0.01, "cmaes": 1e-10, "de": 1e-10, "random": 0.3}


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n in ("cmaes", "sa") else n for n in ALL]
)
def test_reaches_the_sphere_optimum(name):
    for seed in range(3):
        run = agents.make(name).run(Quadratic(), 5000, seed)
        assert run.best_error < TOLERANCE[name]
        assert run.best_error == pytest.approx(np.sum((run.best_x - 0.3) ** 2))


@pytest.mark.parametrize("name", ALL)
def test_result_and_history(name):
    task = Quadratic(rastrigin=True)
    run = agents.make(name).run(task, 777, seed=1)
    h = run.history
    assert np.all(np.diff(h.best_error) <= 0) and np.all(np.diff(h.n_evaluations) > 0)
    assert np.all(np.diff(h.wall_time) >= 0) and run.wall_time == h.wall_time[-1]
    evaluated = np.concatenate(task.batches)
    assert run.best_error == h.best_error[-1] == task.evaluate(evaluated).min()
    assert np.all(h.mean_error >= h.best_error)
    assert run.best_design == task.space.decode(run.best_x)
    assert (run.name, run.seed, run.settings) == (name, 1, agents.make(name).settings)
    assert h.evaluations_to(np.inf) == h.n_evaluations[0]
    assert h.evaluations_to(-1.0) is None
    d = run.to_dict()
    assert d["best_error"] == run.best_error and len(d["history"]["best_error"]) == len(
        h.best_error
    )


def test_callback_sees_each_generation_and_can_stop():
    seen = []

    def callback(generation, X, errors, state):
        seen.append((generation, X.shape, errors.shape, type(state).__name__))
        return generation == 2

    task = Quadratic()
    run = agents.make("pso").run(task, 5000, seed=0, callback=callback)
    assert seen == [(g, (100, 5), (100,), "PSOSearch") for g in range(3)]
    assert run.n_evaluations == task.solves == 300


# --- GA -------------------------------------------------------------------------------------


def test_roulette_draws_in_proportion_to_fitness():
    weights = np.array([1.0, 2.0, 3.0, 4.0, 0.0])
    picks = roulette(weights, 200_000, np.random.default_rng(0))
    freq = np.bincount(picks, minlength=5) / picks.size
    np.testing.assert_allclose(freq, weights / weights.sum(), atol=0.004)


def test_fitness_transforms():
    errors = np.array([0.01, 0.1, 1.0])
    inverse, linear = fitness(errors, "inverse", 1e-3), fitness(errors, "linear", 1e-3)
    assert np.all(np.diff(inverse) < 0) and np.all(np.diff(linear) < 0)
    assert inverse[0] / inverse[2] == pytest.approx(1.001 / 0.011)  # strong pressure
    assert linear[2] == 1e-3 and linear[0] == pytest.approx(0.991)


def test_single_point_crossover_rate_and_cuts():
    rng = np.random.default_rng(1)
    n, d = 20_000, 6
    parents = np.repeat(np.arange(n, dtype=float)[:, None], d, axis=1)  # row i is all i
    children = single_point_crossover(parents, 0.8, rng)
    a, b, pa, pb = children[0::2], children[1::2], parents[0::2], parents[1::2]
    crossed = (a != pa).any(axis=1)
    assert abs(crossed.mean() - 0.8) < 0.015
    np.testing.assert_array_equal(a[~crossed], pa[~crossed])
    np.testing.assert_array_equal(b[~crossed], pb[~crossed])
    cuts = (a == pa).sum(axis=1)[crossed]  # head length c, uniform in 1..d-1
    head = np.arange(d) < cuts[:, None]
    np.testing.assert_array_equal(a[crossed], np.where(head, pa[crossed], pb[crossed]))
    np.testing.assert_array_equal(b[crossed], np.where(head, pb[crossed], pa[crossed]))
    assert cuts.min() == 1 and cuts.max() == d - 1
    np.testing.assert_allclose(np.bincount(cuts)[1:] / cuts.size, 1 / (d - 1), atol=0.015)


def test_mutation_rate_and_range():
    rng = np.random.default_rng(2)
    X = np.zeros((2000, 500))
    uniform = mutate(X, 0.01, rng)
    hit = uniform != 0
    assert abs(hit.mean() - 0.01) < 0.0005
    values = uniform[hit]
    assert values.min() >= -1 and values.max() <= 1 and abs(values.mean()) < 0.03
    assert abs(np.mean(np.abs(values)) - 0.5) < 0.03  # uniform on [-1, 1]
    gauss = mutate(np.full((2000, 500), 0.99), 0.01, rng, scale=0.1)
    assert gauss.max() <= 1 and abs((gauss != 0.99).mean() - 0.01) < 0.0005


def test_ga_generations_keep_the_elite():
    best = []
    task = Quadratic(rastrigin=True)
    agents.make("ga").run(task, 2000, 0, callback=lambda g, X, e, s: best.append(s.errors.min()))
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:], strict=False))
    sizes = [len(b) for b in task.batches]
    assert sizes[0] == 100 and set(sizes[1:-1]) == {95}  # the 5 elites are not evaluated again


# --- PSO ------------------------------------------------------------------------------------


def test_inertia_falls_linearly_from_0_9_to_0_4():
    w = np.array([inertia(k, 49) for k in range(49)])
    assert w[0] == 0.9 and w[-1] == pytest.approx(0.4)
    np.testing.assert_allclose(np.diff(w), -0.5 / 48)
    assert inertia(0, 1) == 0.9


def test_pso_run_follows_the_schedule_clamp_and_bounds():
    states = []

    def callback(g, X, errors, s):
        states.append((s.w, np.abs(s.V).max(), np.abs(s.X).max(), s.gbest_error))

    agents.make("pso").run(Quadratic(optimum=0.95), 5000, 0, callback=callback)
    w, v, x, g = (np.array(c) for c in zip(*states, strict=True))
    assert len(w) == 50 and w[0] == w[1] == 0.9 and w[-1] == pytest.approx(0.4)
    np.testing.assert_allclose(np.diff(w[1:]), -0.5 / 48)
    assert v.max() <= 0.4 and x.max() <= 1.0 and np.all(np.diff(g) <= 0)


# --- SA -------------------------------------------------------------------------------------


def test_temperature_schedule():
    assert temperature(0) == 200.0
    assert temperature(10) == pytest.approx(200.0 * 0.95**10)


def test_sa_run_cools_once_per_chain():
    log = []
    agents.make("sa").run(Quadratic(), 1001, 0, callback=lambda g, X, e, s: log.append((s.k, s.T)))
    k, T = (np.array(c) for c in zip(*log, strict=True))
    # S0, then proposals 1..100 at k = 0, the 100th closes the chain.
    assert k[0] == 0 and k[99] == 0 and k[100] == 1 and k[-1] == 10
    np.testing.assert_allclose(T, 200.0 * 0.95**k)


def test_metropolis_acceptance():
    rng = np.random.default_rng(3)
    assert all(metropolis(-1e-9, 1e-6, rng) for _ in range(1000))
    accepted = np.mean([metropolis(0.02, 0.01, rng) for _ in range(40_000)])
    assert abs(accepted - math.exp(-2.0)) < 0.01


def test_sa_steps_scale_with_temperature():
    agent = SA()
    search = SASearch(agent, 8, np.random.default_rng(4))
    search.tell(search.ask(), np.array([1.0]))
    for T in (200.0, 20.0, 2.0):
        search.T = T
        steps = np.array([np.abs(search.ask()[0] - search.x).max() for _ in range(2000)])
        assert steps.max() <= T / 200.0 + 1e-12 and steps.max() > 0.8 * T / 200.0
        assert np.all(np.abs(search.ask()) <= 1.0)


def test_sa_error_scale_sets_acceptance():
    # At T0 a move worse by error_scale is accepted with probability 1/e.
    agent = SA(error_scale=0.05)
    search = SASearch(agent, 2, np.random.default_rng(5))
    accepted = 0
    for _ in range(20_000):
        search.x, search.error, search.proposals = np.zeros(2), 0.0, 0
        search.tell(np.ones((1, 2)), np.array([0.05]))
        accepted += search.error == 0.05
    assert abs(accepted / 20_000 - math.exp(-1.0)) < 0.01


# --- CMA-ES and DE --------------------------------------------------------------------------


def test_cmaes_keeps_discrete_coordinates_on_bin_centres():
    levels = np.array([4, 0, 7, 0, 2, 0])
    optimum = np.array([-1 + 5 / 4, 0.3, -1 + 3 / 7, -0.6, -0.5, 0.9])  # bins 2, 1, 0 centres
    task = Quadratic(6, optimum, levels)
    run = agents.make("cmaes").run(task, 3000, 0)
    X = np.concatenate(task.batches)
    for j, k in enumerate(levels):
        if k:
            centres = -1 + (2 * np.arange(k) + 1) / k
            assert np.isin(X[:, j], centres).all()
            assert len(np.unique(X[:, j])) == k  # every bin gets visited
    assert np.abs(X).max() <= 1.0
    assert run.best_error < 1e-8


def test_cmaes_leaves_the_global_random_state_alone():
    np.random.seed(11)  # noqa: NPY002
    expected = np.random.rand()  # noqa: NPY002
    np.random.seed(11)  # noqa: NPY002
    first = agents.make("cmaes").run(Quadratic(), 500, 0)
    assert np.random.rand() == expected  # noqa: NPY002
    np.random.seed(99)  # noqa: NPY002
    second = agents.make("cmaes").run(Quadratic(), 500, 0)
    np.testing.assert_array_equal(first.best_x, second.best_x)


def test_cmaes_restarts_with_larger_population():
    sizes = []
    task = Quadratic(2)
    agents.make("cmaes", restarts=2).run(task, 20_000, 0, lambda g, X, e, s: sizes.append(len(X)))
    assert sizes[0] == 6 and 12 in sizes and 24 in sizes  # 4 + 3 ln 2 = 6, then IPOP
    assert sum(sizes) < 20_000  # every restart stopped: the run ended early


def test_de_thread_ends_with_the_run():
    before = threading.active_count()
    agents.make("de").run(Quadratic(), 120, 0)
    with pytest.raises(RuntimeError):
        agents.make("de").run(Quadratic(), 500, 0, callback=_raise)
    assert threading.active_count() == before


def _raise(*args):
    raise RuntimeError("stop")


# --- real tasks -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["pso", "cmaes"])
def test_smoke_on_table3(name):
    task = hmenv.tasks.make("table3")
    run = agents.make(name).run(task, budget=200, seed=0)
    assert run.n_evaluations == 200
    assert isinstance(run.best_design, hmenv.Design)
    assert run.best_design.magnetization.shape == (20, 3)
    assert 0 < run.best_error < 1.0
    assert task.evaluate(run.best_x[None])[0] == pytest.approx(run.best_error, rel=1e-9)


def test_the_run_trace_keeps_the_books_of_a_run():
    stops = []
    trace = agents.RunTrace(10, lambda g, X, errors, state: stops.append(state) or g == 1)
    X = np.array([[0.1], [0.2]])
    trace.charge(2)
    trace.record(X, np.array([0.5, 0.3]), "relaxed", scored=False)  # not of the task's space
    assert trace.best_x is None and trace.rows == [] and stops == []
    trace.charge(2)
    trace.record(X, np.array([0.4, 0.6]), "first")
    assert trace.best_error == 0.4 and trace.best_x.tolist() == [0.1] and not trace.stopped
    trace.charge(3)
    trace.record(X[::-1], np.array([0.7, 0.2]), "second")
    assert trace.best_error == 0.2 and trace.best_x.tolist() == [0.1] and trace.stopped
    assert stops == ["first", "second"] and trace.solves == 7
    history = trace.history()
    assert history.n_evaluations.tolist() == [4, 7]
    assert history.best_error.tolist() == [0.4, 0.2]
    np.testing.assert_allclose(history.mean_error, [0.5, 0.45], rtol=1e-15)
