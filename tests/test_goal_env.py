"""HardMagBeam-v0 with goals: the GoalEnv dict observation, compute_reward, planted pools, the
vector env and SAC with HerReplayBuffer."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hmenv.envs import ENV_ID, HardMagBeamEnv, register_envs
from hmenv.objective import nonconverged_error

register_envs()

POOL = 8  # planted targets per pool: the draw solves one chunk of 256 designs whatever its size


@pytest.fixture(scope="module")
def planted():
    """A table3 env with planted goals, reset with seed 3 (its pool drawn)."""
    env = gym.make(ENV_ID, task="table3", goals="planted", goal_pool=POOL).unwrapped
    env.reset(seed=3)
    return env


def _steps(env, n, seed):
    """(achieved, desired, rewards, infos) of ``n`` one-step episodes of random actions."""
    env.action_space.seed(seed)
    out = []
    for i in range(n):
        env.reset(seed=seed if i == 0 else None)
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert terminated and not truncated and env.observation_space.contains(obs)
        assert reward == info["reward_shape"] + info["reward_nonconverged"]
        out.append((obs["achieved_goal"], obs["desired_goal"], reward, info))
    achieved, desired, rewards, infos = zip(*out, strict=True)
    return np.stack(achieved), np.stack(desired), np.array(rewards), infos


def test_both_env_checkers_pass_without_warnings(planted):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    for env in (planted, gym.make(ENV_ID, goals="random").unwrapped):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env, skip_render_check=True)  # render is the plain env's
            sb3_checker.check_env(env, warn=True)


def test_spaces_and_the_observation_before_the_step(planted):
    task = planted.task
    n_goal = task.targets.size + task.n_steps
    space = planted.observation_space
    assert set(space) == {"observation", "achieved_goal", "desired_goal"}
    assert space["observation"] == gym.spaces.Box(-1, 1, (task.dimension,), np.float32)
    assert space["achieved_goal"].shape == space["desired_goal"].shape == (n_goal,)
    obs, info = planted.reset(seed=4)
    row = planted.goal_pool.targets[info["goal_index"]]
    np.testing.assert_array_equal(planted.targets, row)
    np.testing.assert_array_equal(obs["desired_goal"][-1:], [1.0])
    np.testing.assert_allclose(obs["desired_goal"][:-1], (row / task.length).ravel())
    straight = np.broadcast_to(task.structure.nodes, row.shape) / task.length
    np.testing.assert_allclose(obs["achieved_goal"][:-1], straight.ravel())
    np.testing.assert_array_equal(obs["observation"], np.zeros(task.dimension))


def test_compute_reward_is_the_step_reward_batched(planted):
    achieved, desired, rewards, infos = _steps(planted, 6, seed=0)
    for a, d, r, info in zip(achieved, desired, rewards, infos, strict=True):
        assert planted.compute_reward(a, d, info) == r == planted.compute_reward(a, d, None)
        assert r == pytest.approx(-info["error"], rel=1e-9, abs=1e-12)  # the solve's own score
    np.testing.assert_array_equal(planted.compute_reward(achieved, desired, infos), rewards)
    batch = planted.compute_reward(achieved.reshape(2, 3, -1), desired.reshape(2, 3, -1), {})
    np.testing.assert_array_equal(batch, rewards.reshape(2, 3))
    np.testing.assert_array_equal(planted.compute_reward(achieved, achieved, None), 0.0)
    # Gymnasium-Robotics' multi-goal API: terminated and truncated recomputed alike
    assert planted.compute_terminated(achieved[0], desired[0], infos[0]) is True
    assert planted.compute_truncated(achieved[0], desired[0], infos[0]) is False
    np.testing.assert_array_equal(planted.compute_terminated(achieved, desired, infos), True)
    assert planted.compute_truncated(achieved.reshape(2, 3, -1), desired[0], None).shape == (2, 3)


def test_a_planted_goal_s_own_design_scores_0(planted):
    pool = planted.goal_pool
    assert pool.x.shape == (POOL, planted.task.dimension)
    for seed in range(3):
        _, info = planted.reset(seed=seed)
        obs, reward, *_ = planted.step(pool.x[info["goal_index"]])
        assert reward == 0.0
        np.testing.assert_array_equal(obs["achieved_goal"], obs["desired_goal"])
        np.testing.assert_array_equal(obs["observation"], np.float32(pool.x[info["goal_index"]]))


def test_the_goal_draws_replay_under_a_seed_and_keep_the_pool(planted):
    def goal_indices(seed):
        return [planted.reset(seed=seed if i == 0 else None)[1]["goal_index"] for i in range(6)]

    pool = planted.goal_pool
    assert goal_indices(9) == goal_indices(9) != goal_indices(10)
    assert planted.goal_pool is pool


def test_only_a_goal_env_has_compute_reward_and_it_pickles(planted):
    assert not hasattr(HardMagBeamEnv("table3"), "compute_reward")  # SB3: not a GoalEnv
    clone = pickle.loads(pickle.dumps(planted))
    obs, info = clone.reset(seed=3)
    assert info == planted.reset(seed=3)[1]
    a, d = obs["achieved_goal"], obs["desired_goal"]
    assert clone.compute_reward(a, d, None) == planted.compute_reward(a, d, None)


def test_user_goals_are_drawn_row_by_row_and_reset_options_still_set_the_target(planted):
    targets = planted.goal_pool.targets[:3]
    env = HardMagBeamEnv("table3", goals=targets)
    seen = set()
    for seed in range(20):
        _, info = env.reset(seed=seed)
        np.testing.assert_array_equal(env.targets, targets[info["goal_index"]])
        seen.add(info["goal_index"])
    assert seen == {0, 1, 2} and env.goal_pool is None
    obs, info = env.reset(options={"targets": planted.goal_pool.targets[5]})
    assert "goal_index" not in info
    np.testing.assert_array_equal(env.targets, planted.goal_pool.targets[5])


def test_a_nonconverged_step_is_flagged_in_the_goal_and_penalised():
    env = HardMagBeamEnv("swimmer-parabola", goals="random")
    env.reset(seed=0)
    x = np.zeros(22)
    _, (info,) = env.task.evaluate_detailed(x[None], targets=env.targets[None])
    info["converged"][1] = False  # as the solver reports a second step that failed
    info["nodes"][1] = np.nan
    obs, reward, _, _, info = env.conclude(info, x)
    task = env.task
    a, d = obs["achieved_goal"], obs["desired_goal"]
    assert info["converged"].tolist() == [True, False]
    np.testing.assert_array_equal(a[-2:], [1.0, 0.0])
    straight = task.structure.nodes / task.length
    np.testing.assert_allclose(a[:-2].reshape(task.targets.shape)[1], straight)
    assert np.isfinite(a).all()
    # charged from the goals alone: no info needed (HER's default keeps none)
    assert env.compute_reward(a, d, {}) == reward
    penalty = nonconverged_error(env.targets, task.length)[1]
    assert info["reward_nonconverged"] == pytest.approx(-penalty, rel=1e-12)
    # relabelled with its own achieved shape, it is still charged, never 0
    d_relabelled = a.copy()
    assert env.compute_reward(a, d_relabelled, None) < -1.0


def test_vector_env_with_goals_matches_single_envs(planted):
    venv = gym.make_vec(ENV_ID, num_envs=2, task="table3", goals="planted", goal_pool=POOL)
    obs, infos = venv.reset(seed=3)
    first, second = venv.unwrapped.envs
    assert second.goal_pool is first.goal_pool
    # copy 0, seeded 3, draws the fixture's pool and, although it draws the pool at this reset
    # and the fixture does not, the same goal; copy 1 is seeded 4
    np.testing.assert_array_equal(first.goal_pool.x, planted.goal_pool.x)
    np.testing.assert_array_equal(first.goal_pool.targets, planted.goal_pool.targets)
    expected = [planted.reset(seed=s)[1]["goal_index"] for s in (3, 4)]
    np.testing.assert_array_equal(infos["goal_index"], expected)
    assert venv.observation_space.contains(obs)
    actions = np.stack([planted.goal_pool.x[i] for i in infos["goal_index"]])
    obs, rewards, terminated, truncated, infos = venv.step(actions)
    np.testing.assert_array_equal(rewards, [0.0, 0.0])
    assert terminated.all() and not truncated.any() and venv.observation_space.contains(obs)
    for final in infos["final_obs"]:
        np.testing.assert_array_equal(final["achieved_goal"], final["desired_goal"])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"goals": "curves"}, "goals"),
        ({"goals": np.zeros((2, 1, 20, 3))}, "goals"),
        ({"goals": np.zeros((0, 1, 21, 3))}, "goals"),
        ({"goals": np.full((1, 1, 21, 3), np.nan)}, "goals"),
        ({"goals": np.full((1, 1, 21, 3), 0.02)}, "goals"),  # 20 mm: beyond L = 17.5 mm
        ({"goals": "planted", "random_targets": True}, "random_targets"),
        ({"goals": "planted", "goal_pool": 0}, "goal_pool"),
        ({"goals": "planted", "goal_pool": True}, "goal_pool"),
        ({"goals": "planted", "goal_pool": 2.5}, "goal_pool"),
        ({"goals": "planted", "goal_pool": 10**7}, "goal_pool"),
        ({"task": "chiral-network", "goals": "random"}, "goals"),
    ],
)
def test_invalid_goal_arguments(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        HardMagBeamEnv(**{"task": "table3", **kwargs})


def test_compute_reward_refuses_wrong_goal_vectors(planted):
    good = planted.reset(seed=0)[0]["desired_goal"]
    for a, d, name in [
        (good[:-1], good, "achieved_goal"),
        (good, np.full_like(good, np.nan), "desired_goal"),
        (np.float64(1.0), good, "achieved_goal"),
    ]:
        with pytest.raises(ValueError, match=f"^{name}:"):
            planted.compute_reward(a, d, None)


def test_sac_with_her_relabels_one_step_episodes(planted):
    sb3 = pytest.importorskip("stable_baselines3")
    import torch

    torch.set_num_threads(1)
    env = HardMagBeamEnv("table3", goals="planted", goal_pool=POOL)
    env.goal_pool = planted.goal_pool  # the fixture's pool: no second draw
    model = sb3.SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=sb3.HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        buffer_size=256,  # HER's buffer holds one info dict per slot: keep it small
        learning_starts=16,
        batch_size=16,
        policy_kwargs={"net_arch": [16]},
        seed=0,
    ).learn(64)
    batch = model.replay_buffer.sample(128)
    achieved = batch.next_observations["achieved_goal"].numpy()
    desired = batch.next_observations["desired_goal"].numpy()
    rewards = batch.rewards.numpy()[:, 0]
    # episodes of one step: "future" relabels a transition with its own achieved shape
    relabelled = (achieved == desired).all(axis=1)
    assert 0 < relabelled.sum() < len(relabelled)
    np.testing.assert_allclose(rewards, env.compute_reward(achieved, desired, None), rtol=1e-6)
    np.testing.assert_array_equal(rewards[relabelled & (achieved[:, -1] == 1.0)], 0.0)
