"""HardMagBeam-v0: Gymnasium API conformance, determinism, vectorisation and action fuzzing."""

import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hmenv import tasks
from hmenv.envs import ENV_ID, HardMagBeamEnv, HardMagBeamVectorEnv, register_envs
from hmenv.objective import nonconverged_error
from hmenv.targets import Graph

register_envs()  # idempotent; `import hmenv` does it once hmenv/__init__.py calls it


def _step(env, action):
    obs, reward, terminated, truncated, info = env.step(action)
    assert isinstance(reward, float) and np.isfinite(reward)
    assert terminated is True and truncated is False
    assert reward == -info["error"] == info["reward_shape"] + info["reward_nonconverged"]
    assert env.observation_space.contains(obs)
    return obs, reward, info


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"task": "table2", "random_targets": True, "render_mode": "rgb_array"}],
)
def test_gymnasium_check_env_without_warnings(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(ENV_ID, **kwargs).unwrapped)


def test_sb3_check_env_without_warnings():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(HardMagBeamEnv(), warn=True)


def test_defaults_design_magnetization_and_fields():
    env = gym.make(ENV_ID)
    task = env.unwrapped.task
    assert task.name == "swimmer-parabola"
    assert env.action_space == gym.spaces.Box(-1, 1, (22,), np.float32)
    assert env.observation_space.shape == (2 * 21 * 3,)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs, (task.targets / task.length).ravel(), rtol=1e-6)
    assert info == {}


def test_same_seed_same_rollout():
    def rollout(seed):
        env = gym.make(ENV_ID, random_targets=True)
        env.action_space.seed(seed)
        out = []
        for i in range(3):
            obs, _ = env.reset(seed=seed if i == 0 else None)
            _, reward, info = _step(env, env.action_space.sample())
            out.append((obs, reward, info["nodes"]))
        return out

    for (o1, r1, n1), (o2, r2, n2) in zip(rollout(11), rollout(11), strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(n1, n2)
        assert r1 == r2
    assert not np.array_equal(rollout(11)[0][0], rollout(12)[0][0])


def test_pickle_round_trip():
    env = gym.make(ENV_ID, task="table3", random_targets=True)
    env.reset(seed=5)
    clone = pickle.loads(pickle.dumps(env))
    a = np.linspace(-1, 1, 20, dtype=np.float32)
    assert _step(env, a)[1] == _step(clone, a)[1]
    np.testing.assert_array_equal(env.reset()[0], clone.reset()[0])  # the rng came along


@pytest.mark.parametrize("name", tasks.names())
def test_every_registered_task_makes_an_env_and_steps(name):
    env = gym.make(ENV_ID, task=name)
    env.reset(seed=0)
    _, _, info = _step(env, env.action_space.sample())
    task = env.unwrapped.task
    n_nodes, n_elements = task.structure.n_nodes, task.structure.n_elements
    assert info["nodes"].shape == (task.n_steps, n_nodes, 3)
    assert info["magnetization"].shape == (n_elements, 3)
    assert info["fields"].shape == (task.n_steps, 3)
    assert info["converged"].shape == info["step_errors"].shape == (task.n_steps,)


def test_reset_options_set_the_targets_for_one_episode():
    env = gym.make(ENV_ID)
    task = env.unwrapped.task
    curves = [Graph(lambda x: 0.01 * x**2), Graph(lambda x: -0.01 * x**2)]
    obs, _ = env.reset(options={"targets": curves})
    wanted = task.with_targets(curves).targets
    np.testing.assert_allclose(obs, (wanted / task.length).ravel(), rtol=1e-6)
    _, _, info = _step(env, np.zeros(22))
    assert info["error"] == pytest.approx(task.with_targets(curves).evaluate(np.zeros((1, 22)))[0])
    obs, _ = env.reset(options={"targets": wanted})  # nodes in m work too
    np.testing.assert_allclose(obs, (wanted / task.length).ravel(), rtol=1e-6)
    np.testing.assert_allclose(env.reset()[0], (task.targets / task.length).ravel(), rtol=1e-6)
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"target": curves})


def test_random_targets_change_at_each_reset():
    env = gym.make(ENV_ID, task="table3", random_targets=True, families=("arc", "sine"))
    seen, families = set(), set()
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        seen.add(obs.tobytes())
        families |= set(info["families"])
    assert len(seen) == 8 and families == {"arc", "sine"}


def test_vector_env_matches_single_env_with_one_batch_solve(monkeypatch):
    calls = []
    real = tasks.simulate_batch

    def counting(structure, designs, solver="static", **options):
        calls.append(len(designs))
        return real(structure, designs, solver=solver, **options)

    monkeypatch.setattr(tasks, "simulate_batch", counting)
    n = 3
    venv = gym.make_vec(ENV_ID, num_envs=n, random_targets=True)
    assert isinstance(venv, HardMagBeamVectorEnv)
    assert venv.metadata["autoreset_mode"] is gym.vector.AutoresetMode.SAME_STEP
    actions = np.random.default_rng(0).uniform(-1, 1, (2, n, 22)).astype(np.float32)
    obs0, _ = venv.reset(seed=100)
    obs1, rewards1, term, trunc, infos1 = venv.step(actions[0])
    obs2, rewards2, _, _, infos2 = venv.step(actions[1])
    assert calls == [n, n] and term.all() and not trunc.any()
    for i in range(n):  # copy i replays a single env seeded 100 + i, reset after every step
        env = gym.make(ENV_ID, random_targets=True)
        o, _ = env.reset(seed=100 + i)
        np.testing.assert_array_equal(o, obs0[i])
        _, r, info = _step(env, actions[0, i])
        assert r == rewards1[i] == -infos1["final_info"]["error"][i]
        np.testing.assert_array_equal(infos1["final_obs"][i], o)
        np.testing.assert_array_equal(info["nodes"], infos1["final_info"]["nodes"][i])
        np.testing.assert_array_equal(env.reset()[0], obs1[i])
        assert _step(env, actions[1, i])[1] == rewards2[i]
    with pytest.raises(ValueError, match="actions: contains NaN"):
        venv.step(np.full((n, 22), np.nan))
    with pytest.raises(ValueError, match="actions: expected 3 rows"):
        venv.step(np.zeros((2, 22)))


def test_sync_vector_mode_with_same_step_autoreset():
    venv = gym.make_vec(
        ENV_ID,
        num_envs=2,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
    )
    venv.reset(seed=0)
    for _ in range(2):  # no wasted reset steps: every step is a scored episode
        _, rewards, term, _, infos = venv.step(np.zeros((2, 22)))
        assert term.all() and np.all(rewards < 0) and infos["_final_info"].all()


def test_fuzz_actions_never_crash_or_give_nan():
    env = HardMagBeamEnv(task="swimmer-sine")
    space = env.task.space
    rng = np.random.default_rng(1)
    specials = np.array([np.inf, -np.inf, 1e308, -1e308, 1e6, -1e6, 0.0, 1.0, -1.0, 1 + 1e-7])
    actions = rng.uniform(-3, 3, (10_000, 22))
    mask = rng.random(actions.shape) < 0.3
    actions[mask] = rng.choice(specials, mask.sum())
    mag, fields, _ = space.decode_arrays(space.clip(actions, "actions", batched=True))
    assert np.isfinite(mag).all() and np.isfinite(fields).all()
    assert np.linalg.norm(mag, axis=-1).max() <= 114e3 * (1 + 1e-12)
    assert fields[:, 0, 2].min() >= 0 and fields[:, 0, 2].max() <= 0.03
    assert fields[:, 1, 2].min() >= -0.03 and fields[:, 1, 2].max() <= 0

    venv = HardMagBeamVectorEnv(num_envs=300, task="swimmer-sine", random_targets=True)
    venv.reset(seed=2)
    _, rewards, _, _, infos = venv.step(actions[:300])  # 300 real steps in one batch solve
    assert np.isfinite(rewards).all() and np.all(rewards < 0)
    np.testing.assert_array_equal(rewards, -infos["final_info"]["error"])

    env.reset(seed=3)
    for a in (np.full(22, np.inf), np.full(22, -1e308), actions[0].astype(np.float32)):
        _step(env, a)
    for bad in (np.where(np.arange(22) == 5, np.nan, 0.0), np.full(22, np.nan)):
        with pytest.raises(ValueError, match="action: contains NaN"):
            env.step(bad)
    for bad in (np.zeros(21), np.zeros((1, 22)), 0.5):
        with pytest.raises(ValueError, match=r"action: expected shape \(22,\)"):
            env.step(bad)
    with pytest.raises(ValueError, match="action: expected numbers, got text"):
        env.step(["x"] * 22)


def test_nonconverged_solve_is_flagged_and_penalised(monkeypatch):
    real = tasks.simulate_batch

    def failing(structure, designs, solver="static", **options):
        res = real(structure, designs, solver=solver, **options)
        res.converged[:, 1] = False
        res.nodes[:, 1] = np.nan
        return res

    monkeypatch.setattr(tasks, "simulate_batch", failing)
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    _, reward, info = _step(env, np.zeros(22))
    task = env.unwrapped.task
    assert info["converged"].tolist() == [True, False]
    assert info["penalty"] == nonconverged_error(task.targets, task.length)[1]
    assert info["reward_nonconverged"] == -info["penalty"] < 0


def test_render_rgb_array():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    before = env.render()
    _step(env, np.zeros(22))
    after = env.render()
    assert before.dtype == np.uint8 and before.ndim == 3 and before.shape[2] == 3
    assert after.shape == before.shape and not np.array_equal(after, before)
    venv = HardMagBeamVectorEnv(num_envs=2, render_mode="rgb_array")
    venv.reset(seed=0)
    venv.step(np.zeros((2, 22)))
    assert all(f.shape == before.shape for f in venv.render())


def test_invalid_arguments():
    for kwargs, name in [
        ({"solver": "euler"}, "solver"),
        ({"task": 3}, "task"),
        ({"task": "table9"}, "name"),
        ({"render_mode": "human"}, "render_mode"),
        ({"families": ("spiral",)}, "families"),
        ({"random_targets": "yes"}, "random_targets"),
    ]:
        with pytest.raises(ValueError, match=name):
            HardMagBeamEnv(**kwargs)


def test_complex_or_text_actions_are_refused():
    env = HardMagBeamEnv("table3")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected real numbers, got complex"):
        env.step(np.zeros(env.action_space.shape) + 0.5j)
    with pytest.raises(ValueError, match="action: expected numbers, got text"):
        env.step(["0.5"] * env.action_space.shape[0])


@pytest.mark.slow
def test_explicit_env_steps_a_task_whose_walls_need_a_shorter_time_step():
    # network-1's 8.75 mm wide walls bend fast in their plane: above the paper's 1e-5 s the
    # explicit scheme is unstable, and the solver picks 0.9 of the limit itself.
    env = gym.make(ENV_ID, task="network-1", solver="explicit")
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert terminated and np.isfinite(reward) and info["converged"].all()


@pytest.mark.slow
def test_registered_on_import_hmenv_in_a_fresh_process():
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('hmenv:HardMagBeam-v0', task='table3')\n"
        "assert env.action_space.shape == (20,)\n"
    )
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300, cwd=root)


def test_a_step_solved_elsewhere_is_concluded_by_the_public_api():
    # What HardMagBeamVectorEnv uses of each copy: its episode's targets and conclude.
    task = tasks.make("table3")
    env, reference = HardMagBeamEnv(task), HardMagBeamEnv(task)
    curves = [Graph(lambda x: 0.02 * x**2)]
    env.reset(options={"targets": curves})
    reference.reset(options={"targets": curves})
    np.testing.assert_array_equal(env.targets, task.with_targets(curves).targets)
    x = np.full(task.dimension, 0.25)
    _, infos = task.evaluate_detailed(x[None], "static", env.targets[None])
    obs, reward, terminated, truncated, info = env.conclude(infos[0], x)
    want = reference.step(x)
    np.testing.assert_array_equal(obs, want[0])
    assert (reward, terminated, truncated) == want[1:4]
    assert reward == -info["error"] and info["step_errors"] == pytest.approx(want[4]["step_errors"])
