"""RL agents (stable-baselines3 SAC and PPO): the optional extra, budget, seeds, callback and
history, learning on random targets; CMA-ES warm start; the amortized experiment."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import hmenv
from hmenv import agents
from hmenv.spaces import FieldAlong
from hmenv.targets import sample_targets

#: Small, fast settings of each agent (four envs: four solves per vector step).
SMALL = {
    "sac": {
        "n_envs": 4,
        "net_arch": (16,),
        "learning_starts": 8,
        "batch_size": 16,
        "buffer_size": 512,
    },
    "ppo": {"n_envs": 4, "net_arch": (16,), "n_steps": 4, "batch_size": 8, "n_epochs": 2},
}


@pytest.fixture(scope="module")
def sb3():
    module = pytest.importorskip("stable_baselines3")
    import torch

    torch.set_num_threads(1)
    return module


@pytest.fixture(scope="module")
def task():
    return hmenv.tasks.make("table1")


def small(name, **kwargs):
    return agents.make(name, **{**SMALL[name], **kwargs})


# --- the optional extra ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["sac", "ppo"])
def test_without_stable_baselines3_make_says_how_to_install(monkeypatch, name):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import now fails
    with pytest.raises(ImportError, match=r"pip install -e '\.\[rl\]'.*torch==2\.13\.0"):
        agents.make(name)


def test_registry(sb3):
    assert {"sac", "ppo"} <= set(agents.names())
    for name in ("sac", "ppo"):
        assert agents.make(name).name == name


# --- arguments ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, kwargs, argument",
    [
        ("sac", {"n_envs": 0}, "n_envs"),
        ("sac", {"net_arch": ()}, "net_arch"),
        ("sac", {"net_arch": (16, 0)}, "net_arch"),
        ("sac", {"learning_rate": 0.0}, "learning_rate"),
        ("sac", {"tau": 1.5}, "tau"),
        ("sac", {"gradient_steps": 0}, "gradient_steps"),
        ("sac", {"batch_size": 0}, "batch_size"),
        ("ppo", {"n_steps": 0}, "n_steps"),
        ("ppo", {"n_envs": 1, "n_steps": 1}, "n_steps"),
        ("ppo", {"batch_size": 1}, "batch_size"),
        ("ppo", {"n_epochs": 0}, "n_epochs"),
        ("ppo", {"ent_coef": -0.1}, "ent_coef"),
    ],
)
def test_hyperparameters_are_validated(sb3, name, kwargs, argument):
    with pytest.raises(ValueError, match=argument):
        agents.make(name, **kwargs)


def test_run_and_train_arguments_are_validated(sb3, task):
    agent = small("ppo")
    with pytest.raises(ValueError, match="budget"):
        agent.run(task, budget=0)
    with pytest.raises(ValueError, match="seed"):
        agent.run(task, budget=10, seed=-1)
    with pytest.raises(ValueError, match="steps"):
        agent.train(task, -1)
    with pytest.raises(ValueError, match="target_pool"):
        agent.train(task, 8, target_pool=np.zeros((3, 5, 3)))


# --- budget, seeds, callback ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["sac", "ppo"])
@pytest.mark.parametrize("budget", [1, 2, 7, 13])
def test_budget_is_never_exceeded(sb3, task, monkeypatch, name, budget):
    solves = []
    simulate_batch = hmenv.tasks.simulate_batch

    def counting(structure, designs, **kwargs):
        solves.append(len(designs))
        return simulate_batch(structure, designs, **kwargs)

    monkeypatch.setattr(hmenv.tasks, "simulate_batch", counting)
    run = small(name).run(task, budget=budget, seed=0)
    expected = (budget - 1) // 4 * 4 + 1  # whole vector steps of 4, then the policy's solve
    assert sum(solves) == run.n_evaluations == expected <= budget
    assert run.history.n_evaluations[-1] == run.n_evaluations


@pytest.mark.parametrize("name", ["sac", "ppo"])
def test_numpy_and_64_bit_seeds_are_taken_as_by_every_other_agent(sb3, task, name):
    a = small(name).run(task, 9, seed=np.int64(3))
    b = small(name).run(task, 9, seed=3)
    np.testing.assert_array_equal(a.policy_x, b.policy_x)
    assert a.seed == 3
    big = small(name).run(task, 9, seed=2**32 + 3)
    assert big.seed == 2**32 + 3 and np.isfinite(big.best_error)
    assert not np.array_equal(big.policy_x, b.policy_x)  # not folded onto seed 3
    again = small(name).run(task, 9, seed=2**40)
    np.testing.assert_array_equal(again.policy_x, small(name).run(task, 9, seed=2**40).policy_x)


@pytest.mark.parametrize("name", ["sac", "ppo"])
def test_same_seed_same_result_other_seed_differs(sb3, task, name):
    import torch

    np.random.seed(11)  # noqa: NPY002
    torch.manual_seed(11)
    expected = np.random.rand(), torch.rand(1).item()  # noqa: NPY002
    np.random.seed(11)  # noqa: NPY002
    torch.manual_seed(11)
    a = small(name).run(task, 41, seed=3)
    assert (np.random.rand(), torch.rand(1).item()) == expected  # noqa: NPY002
    b, c = small(name).run(task, 41, seed=3), small(name).run(task, 41, seed=4)
    np.testing.assert_array_equal(a.best_x, b.best_x)
    np.testing.assert_array_equal(a.policy_x, b.policy_x)
    np.testing.assert_array_equal(a.history.best_error, b.history.best_error)
    np.testing.assert_array_equal(a.history.mean_error, b.history.mean_error)
    assert (a.best_error, a.policy_error) == (b.best_error, b.policy_error)
    assert not np.array_equal(a.policy_x, c.policy_x)


def test_callback_history_and_result(sb3, task):
    seen = []

    def callback(step, X, errors, model):
        seen.append((step, X.copy(), errors.copy(), type(model).__name__))
        return step == 2  # stop training after the third vector step

    run = small("sac").run(task, 1000, seed=1, callback=callback)
    assert [(s, X.shape, e.shape, m) for s, X, e, m in seen] == [
        *[(s, (4, 10), (4,), "SAC") for s in range(3)],
        (3, (1, 10), (1,), "SAC"),  # the policy's own solve
    ]
    assert run.n_evaluations == 13 and len(run.history.n_evaluations) == 4
    errors = np.concatenate([e for _, _, e, _ in seen])
    X = np.concatenate([X for _, X, _, _ in seen])
    assert run.best_error == errors.min() == run.history.best_error[-1]
    np.testing.assert_array_equal(run.best_x, X[errors.argmin()])
    np.testing.assert_array_equal(run.policy_x, seen[-1][1][0])
    assert run.policy_error == seen[-1][2][0] == pytest.approx(task.evaluate(run.policy_x[None])[0])
    assert isinstance(run.best_design, hmenv.Design)
    d = json.loads(json.dumps(run.to_dict()))
    assert d["policy_error"] == run.policy_error and d["settings"]["n_envs"] == 4


def test_search_recorder_records_training(sb3, task, tmp_path):
    from hmenv import rerun_log

    rec = rerun_log.open_recording(tmp_path / "rl.rrd")
    recorder = rerun_log.SearchRecorder(rec, task, log_best_morph=False)
    run = small("ppo").run(task, 33, seed=0, callback=recorder)
    recorder.close()
    rerun_log.close_recording(rec)
    assert recorder.n_evaluations == run.n_evaluations == 33
    assert recorder.best_error == run.best_error
    assert (tmp_path / "rl.rrd").stat().st_size > 0


# --- learning -------------------------------------------------------------------------------


@pytest.mark.slow
def test_goal_conditioned_policy_beats_random_actions(sb3):
    """PPO on random parabolas for 3072 solves (Table 1's beam, the field designed in
    [-10, 10] mT): on 32 held-out targets its designs' mean error is well below that of
    random actions on the same targets (about 5 % against 60 %)."""
    from hmenv.agents.rl import propose

    task = hmenv.tasks.make("table1", fields=[FieldAlong(-0.01, 0.01)])

    def draw(seed, n):
        rng = np.random.default_rng(seed)
        return np.stack(
            [sample_targets(rng, 1, task.length, 20, ("parabola",))[0] for _ in range(n)]
        )

    model, tracker = agents.make("ppo", n_envs=8, n_steps=16).train(
        task, 3072, seed=0, target_pool=draw(1, 128)[:, 0]
    )
    assert tracker.used == 3072
    targets = draw(2, 32)
    policy = task.evaluate_detailed(propose(model, task, targets), targets=targets)[0]
    X = np.random.default_rng(2).uniform(-1.0, 1.0, (32, task.dimension))
    random_actions = task.evaluate_detailed(X, targets=targets)[0]
    assert policy.mean() < 0.3 * random_actions.mean()


# --- CMA-ES warm start ----------------------------------------------------------------------


def test_cmaes_warm_start(task):
    table3 = hmenv.tasks.make("table3")
    x0 = np.random.default_rng(0).uniform(-1.0, 1.0, table3.dimension)
    first = []
    agents.make("cmaes", x0=tuple(x0), sigma0=1e-9).run(
        table3, 12, 0, callback=lambda g, X, e, s: first.append(X)
    )
    k = np.maximum(table3.space.levels, 1)  # 1: continuous, where x0 is kept
    centre = -1.0 + (2.0 * np.minimum(np.floor((x0 + 1.0) * k / 2.0), k - 1) + 1.0) / k
    expected = np.where(
        table3.space.levels > 0, centre, x0
    )  # discrete coordinates start in x0's bin
    np.testing.assert_allclose(first[0], np.broadcast_to(expected, first[0].shape), atol=1e-6)
    with pytest.raises(ValueError, match="x0"):
        agents.make("cmaes", x0=(0.0, 2.0))
    with pytest.raises(ValueError, match="x0"):
        agents.make("cmaes", x0=(0.0,) * 3).run(task, 10)


# --- the amortized experiment ---------------------------------------------------------------


@pytest.mark.slow
def test_amortized_quick_run_resumes(sb3, tmp_path):
    from experiments import amortized

    settings = amortized.quick_settings(
        tasks=["table1"],
        train_steps=256,
        target_pool=16,
        n_targets=2,
        budgets=[5, 10],
        hyperparameters={"n_envs": 4, "n_steps": 16, "net_arch": [16]},
        out=str(tmp_path / "am"),
    )
    rows = []
    results = amortized.run(settings, on_row=rows.append)
    out = tmp_path / "am"
    for name in ("settings.json", "rows.jsonl", "summary.md", "results.json", "amortized.png"):
        assert (out / name).exists()
    assert (out / "table1" / "model.zip").exists()
    assert len(rows) == 2 and [r["seed"] for r in rows] == [0, 1]
    r = results["table1"]
    assert r["n_targets"] == 2 and r["held_out_distance_to_pool"] > 0
    for row in rows:  # best so far never rises; the warm start begins at the proposal
        for key in ("warm", "cold"):
            assert np.all(np.diff(row[key]) <= 0)
        assert row["warm"][0] == row["zero_shot_error"]
    assert amortized.run(settings, on_row=rows.append) == results and len(rows) == 2
    with pytest.raises(ValueError, match="out"):
        amortized.run(amortized.quick_settings(**{**settings.__dict__, "n_targets": 3}))
