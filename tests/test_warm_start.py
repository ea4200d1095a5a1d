"""Warm starts: every agent's ``x0`` is evaluated first and bounds the run's best; a bad one is
refused before any solve; ``hmenv design --init`` starts any agent from a design file."""

from __future__ import annotations

import importlib.util
import re

import numpy as np
import pytest
from test_cli import assert_one_line_exit_2, run_cli

import hmenv
from hmenv import agents, cli, designio

#: Small settings of the RL agents (a run of the budget below in about a second).
SMALL = {
    "sac": {"n_envs": 4, "net_arch": (16,), "learning_starts": 4, "batch_size": 8},
    "ppo": {"n_envs": 4, "net_arch": (16,), "n_steps": 2, "batch_size": 8, "n_epochs": 1},
}
HAVE_RL = importlib.util.find_spec("stable_baselines3") is not None
#: Every registered agent; the RL agents with the slow tests (importing stable-baselines3 and
#: torch and a first policy cost about 8 s of CPU, the other agents' cases 4 s in all).
NAMES = [pytest.param(n, marks=pytest.mark.slow) if n in SMALL else n for n in agents.names()]
BUDGET = 20


def make(name: str, **kwargs) -> agents.Agent:
    if name in SMALL and not HAVE_RL:
        pytest.skip("the rl extra (stable-baselines3) is not installed")
    return agents.make(name, **SMALL.get(name, {}), **kwargs)


@pytest.fixture(scope="module", params=["table1", "table2"])
def task(request):
    return hmenv.tasks.make(request.param)


@pytest.mark.parametrize("name", NAMES)
def test_the_warm_start_is_evaluated_first_and_bounds_the_best(name, task):
    """x0 is the first design evaluated, and the run's best is at most its error."""
    if name in SMALL and task.name != "table1":
        pytest.skip("one task is enough for the slower RL agents")
    x0 = np.random.default_rng(3).uniform(-1.0, 1.0, task.dimension)
    error0 = float(task.evaluate(x0[None])[0])
    first = []
    run = make(name, x0=tuple(x0)).run(
        task, BUDGET, seed=1, callback=lambda g, X, errors, state: first.append(X[0].copy())
    )
    assert run.best_error <= error0 and run.n_evaluations <= BUDGET
    same = task.space.decode(first[0]), task.space.decode(x0)  # CMA-ES: x0 at its bins' centres
    np.testing.assert_array_equal(same[0].magnetization, same[1].magnetization)
    np.testing.assert_array_equal(same[0].fields, same[1].fields)
    assert run.settings["x0"] == tuple(x0) and "x0" not in make(name).settings  # cold: none


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    "kind, needle", [("length", "x0: expected"), ("nan", "x0[1]"), ("range", "x0[1]")]
)
def test_a_bad_warm_start_is_refused_before_any_solve(name, kind, needle, monkeypatch):
    task = hmenv.tasks.make("table1")

    def no_solve(self, *args, **kwargs):
        raise AssertionError("solved")

    for method in ("evaluate", "value_and_grad", "evaluate_detailed"):
        monkeypatch.setattr(hmenv.tasks.Task, method, no_solve)
    x0 = np.zeros(task.dimension + (kind == "length"))
    x0[1] = {"length": 0.0, "nan": np.nan, "range": 1.5}[kind]
    with pytest.raises(ValueError, match=re.escape(needle)):
        make(name, x0=tuple(x0)).run(task, BUDGET)


@pytest.fixture(scope="module")
def table1_file(tmp_path_factory):
    """A design file of table1 written by ``hmenv design`` (random search, 10 solves)."""
    out = tmp_path_factory.mktemp("cold")
    argv = ["design", "table1", "--agent", "random", "--budget", "10", "--out", str(out)]
    assert cli.main(argv) == 0
    return out / "design.json"


def test_design_init_starts_an_agent_from_a_design_file(table1_file, tmp_path):
    task = hmenv.tasks.make("table1")
    x0 = task.space.encode(designio.load_design(table1_file)[1])
    out = tmp_path / "warm"
    argv = ["design", "table1", "--agent", "sa", "--budget", "8", "--out", str(out)]
    assert cli.main([*argv, "--init", str(table1_file)]) == 0
    _, _, meta = designio.load_design(out / "design.json")
    assert meta["init"] == str(table1_file) and meta["hyperparameters"] == {"x0": x0.tolist()}
    assert meta["search_best_error"] <= task.evaluate(x0[None])[0]


def test_a_bad_init_is_one_line(table1_file, tmp_path, capsys):
    def design(task, init, *extra):
        argv = ["design", task, "--agent", "sa", "--budget", "8", "--init", str(init), *extra]
        return run_cli([*argv, "--out", str(tmp_path / "x")], capsys)

    for (code, _, err), needles in [
        (design("table2", table1_file), ("--init", "'table1'", "'table2'")),  # another task's
        (design("table1", table1_file, "--param", "x0=[0, 0]"), ("--init, --param x0",)),
        (design("table1", tmp_path), ("--init", "designer.json")),  # a folder, no designer
        (design("table1", tmp_path / "none.json"), ("--init", "none.json")),
    ]:
        assert_one_line_exit_2(code, err, *needles)
    argv = ["design", "table1", "--agent", "sa", "--init", str(table1_file)]
    code, _, err = run_cli([*argv, "--out", str(table1_file.parent)], capsys)
    assert_one_line_exit_2(code, err, "is also the input file")  # it would overwrite its input
