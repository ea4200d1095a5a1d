"""Hyperparameters checked once, up front: every agent declares each setting's type and finite
range, ``agents.make`` refuses what is outside them naming the setting, and ``hmenv design``
says so in one line before any solve."""

from __future__ import annotations

import dataclasses
import math
import re
import typing

import pytest

import hmenv
from hmenv import agents, cli
from hmenv.agents import base

CLASSES = [agents._AGENTS[name] for name in agents.names()]


def numeric(hint) -> bool:
    """Whether a setting of type ``hint`` holds numbers (int, float, or tuples of them)."""
    args = [a for a in typing.get_args(hint) if a not in (type(None), Ellipsis)]
    return hint in (int, float) or any(numeric(a) for a in args)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_every_setting_is_declared_with_finite_bounds(cls):
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        bounds = f.metadata.get("bounds")
        assert bounds is not None, f"{cls.name}.{f.name}: not declared with setting()"
        if numeric(hints[f.name]):
            assert math.isfinite(bounds.low) and math.isfinite(bounds.high), f.name


@pytest.mark.parametrize("cls", [c for c in CLASSES if c.name not in ("sac", "ppo")],
                         ids=lambda c: c.name)  # fmt: skip
def test_the_defaults_fit_any_budget(cls):
    agents.make(cls.name, budget=1, dimension=1)


@pytest.mark.parametrize(
    "name, settings, needle",
    [
        ("pso", {"c1": math.inf}, "c1"),
        ("pso", {"c2": math.nan}, "c2"),
        ("ga", {"eps": math.inf}, "eps"),
        ("inverse", {"trust": math.inf}, "trust"),
        ("cmaes", {"sigma0": 1e-320}, "sigma0"),  # subnormal
        ("cmaes", {"sigma0": 1e300}, "sigma0"),
        ("cmaes", {"x0": [[0.0]]}, "x0[0]"),
        ("cmaes", {"x0": "0"}, "x0"),
        ("cmaes", {"x0": [2.0]}, "x0[0]"),
        ("pso", {"particles": True}, "particles"),  # a bool is not a number
        ("pso", {"particles": 2.0}, "particles"),
        ("ga", {"population": 1_000_000_000}, "population"),
        ("lbfgs", {"relax": "no"}, "relax"),  # a string is not a bool
        ("lbfgs", {"relax": 1}, "relax"),
        ("de", {"mutation": [0.5]}, "mutation"),
        ("de", {"mutation": [1.5, 0.5]}, "mutation"),
        ("ga", {"fitness": "square"}, "fitness"),
        ("inverse", {"offsets": [90.0]}, "offsets"),
        ("sa", {"cooling": -0.5}, "cooling"),
        ("random", {"batch": 0}, "batch"),
    ],
)
def test_a_bad_setting_is_refused_naming_it(name, settings, needle):
    with pytest.raises(ValueError, match="^" + re.escape(needle)):
        agents.make(name, **settings)


@pytest.mark.parametrize(
    "name, settings, needle",
    [
        ("pso", {"particles": 500}, "particles"),  # a population larger than the budget
        ("random", {"batch": 10_000}, "batch"),
        ("inverse", {"starts": 1000}, "starts"),
        ("cmaes", {"x0": [0.0]}, "x0"),  # table3 has d = 22
    ],
)
def test_a_setting_the_run_cannot_use_is_refused_before_it(name, settings, needle):
    with pytest.raises(ValueError, match=f"^{needle}"):
        agents.make(name, budget=100, dimension=22, **settings)
    agent = agents.make(name, **settings)
    with pytest.raises(ValueError, match=f"^{needle}"):
        agent.run(NoSolves(), budget=100)


class NoSolves:
    """A task that fails the test if anything is solved."""

    dimension, budget = 22, 100
    space = hmenv.tasks.make("table3").space

    def evaluate(self, X):
        raise AssertionError("a solve ran")

    value_and_grad = evaluate


def test_settings_are_normalised():
    agent = agents.make("cmaes", x0=[0.5] * 22, sigma0=1)
    assert agent.x0 == (0.5,) * 22 and agent.sigma0 == 1.0 and isinstance(agent.sigma0, float)
    assert agents.make("de", mutation=[0.5, 0.5]).mutation == (0.5, 0.5)


def test_check_float_refuses_non_finite_and_subnormal_values():
    for bad in (math.inf, -math.inf, math.nan, 5e-324, True, "1"):
        with pytest.raises(ValueError, match="^x: expected a finite number"):
            base.check_float("x", bad, -1e9, 1e9)
    base.check_float("x", 0.0, -1.0, 1.0)


@pytest.mark.parametrize(
    "param, needle",
    [
        ("c1=Infinity", "agent: c1: expected a finite number"),
        ("particles=1000000000", "agent: particles"),
        ("particles=500", "agent: particles: expected at most the budget (100)"),
        ("c9=1", "agent:"),
    ],
)
def test_design_refuses_a_bad_setting_in_one_line_before_any_solve(
    param, needle, tmp_path, monkeypatch, capsys
):
    def no_solves(self, *args, **kwargs):
        raise AssertionError("a solve ran")

    monkeypatch.setattr(hmenv.tasks.Task, "evaluate", no_solves)
    out = tmp_path / "run"
    argv = ["design", "table3", "--agent", "pso", "--budget", "100", "--param", param]
    code = cli.main([*argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"hmenv: error: {needle}"), err
    assert not out.exists()


@pytest.mark.parametrize("budget", [3, 4, 7, 12, 30])
def test_lbfgs_returns_a_result_at_small_budgets(budget):
    task = hmenv.tasks.make("table3")
    run = agents.make("lbfgs").run(task, budget=budget, seed=0)
    assert run.n_evaluations <= budget and math.isfinite(run.best_error)
    assert run.best_error == pytest.approx(task.evaluate(run.best_x[None])[0])


@pytest.mark.slow  # the sweep's figures: seconds; the cause is test_lbfgs_returns_a_result...
def test_a_sweep_of_lbfgs_at_a_small_budget_finishes(tmp_path):
    # lbfgs's RuntimeError at budgets of 3-30 aborted the sweep at every resume
    from hmenv.benchmark import Settings, run_sweep

    settings = Settings(agents=["lbfgs"], tasks=["table3"], seeds=[0], budget=5, out=str(tmp_path))
    (record,) = run_sweep(settings)
    assert record["agent"] == "lbfgs" and record["n_evaluations"] <= 5


@pytest.mark.parametrize(
    "hyperparameters, needle",
    [
        ('{"pso": {"c1": Infinity}}', "hyperparameters: pso: c1"),
        ('{"pso": {"particles": 500}}', "hyperparameters: pso: particles"),  # budget 100
    ],
)
def test_a_sweep_refuses_a_bad_setting_before_any_run(hyperparameters, needle, tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["benchmark", "--agents", "pso", "--seeds", "0", "--budget", "100", "--out", str(out)]
    code = cli.main([*argv, "--hyperparameters", hyperparameters])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert not out.exists()
