"""Reinforcement-learning agents: SAC and PPO from stable-baselines3 on the agents' interface.

``agents.make("sac")`` and ``agents.make("ppo")`` train a policy on ``HardMagBeam-v0``
(one-step episodes: the observation is the target, the action the design vector) and return
the same :class:`~agents.base.RunResult` as the search agents, so the benchmark compares them
on the same budget::

    run = agents.make("sac").run(hmenv.tasks.make("table1"), budget=3000, seed=0)
    run.best_error, run.policy_error, run.model       # best evaluated; deterministic policy's

**Budget.** It counts environment steps, which are forward solves. Training takes whole
vector steps of ``n_envs`` solves and stops before a step would pass ``budget - 1`` solves;
the last solve scores the deterministic policy's design. So ``n_evaluations <= budget``,
equal when ``budget - 1`` is a multiple of ``n_envs``.

**Vector envs.** SB3's ``DummyVecEnv`` of ``gym.make("hmenv:HardMagBeam-v0", task=...)``
(``make_vec_env``); it resets a finished episode in the same step, which is what a one-step
env needs.

**Callback and history.** After every vector step a step callback records the step's designs
X (n_envs, d) and errors (one history row per vector step) and calls the run's
``callback(step_index, X, errors, model)``; a :class:`hmenv.rerun_log.SearchRecorder` is one,
so the recording shows training like a search. Returning True stops training.

**Goal-conditioned training.** :meth:`RLAgent.train` with ``random_targets=True`` draws new
targets at every reset (:func:`hmenv.targets.sample_targets`), or with ``target_pool`` each
step's target from a pool of curves drawn beforehand (sampling a curve costs about two solves);
:func:`propose` then gives the policy's design for any target in one forward pass
(``experiments/amortized.py``).

**Reproducibility.** The seed sets torch's, numpy's and Python's generators (SB3's
``set_random_seed``) and env i's (seed + i); the callers' global generator states are restored
afterwards. The same seed gives the identical result on the same machine and thread count.
Any int >= 0 is a seed, ``np.int64`` too; one of 2**32 or more is first mapped to a 32-bit seed
by numpy's ``SeedSequence`` (SB3 seeds numpy's legacy generator, which takes 32 bits).

stable-baselines3 and torch are the optional ``rl`` extra; without them, making an RL agent
raises an ImportError that says how to install them (:func:`require_rl`).
"""

from __future__ import annotations

import contextlib
import logging
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any, ClassVar, cast

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from ..extras import RL
from .base import Agent, Callback, RunResult, RunTrace, check_int, setting

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv

    from hmenv.tasks import Task

log = logging.getLogger(__name__)

#: The env id with its module, so that any process imports hmenv before making it.
ENV_ID = "hmenv:HardMagBeam-v0"


def require_rl() -> ModuleType:
    """Import stable-baselines3 and torch; ImportError saying how to install them if missing."""
    try:
        import stable_baselines3
        import torch  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"{RL} ({exc})") from exc
    return stable_baselines3


@contextlib.contextmanager
def _global_random_restored():
    """Restore Python's, numpy's and torch's global generators after the block (SB3 seeds
    them), so that a run neither disturbs nor depends on other users of them."""
    import torch

    states = random.getstate(), np.random.get_state(), torch.get_rng_state()  # noqa: NPY002
    try:
        yield
    finally:
        random.setstate(states[0])
        np.random.set_state(states[1])  # noqa: NPY002
        torch.set_rng_state(states[2])


def _sb3_seed(seed: int | np.integer) -> int:
    """A seed SB3 and Gymnasium take (a Python int below 2**32, as ``np.random.seed`` needs):
    ``seed`` itself when it is one, else a 32-bit seed drawn from it by numpy's SeedSequence."""
    seed = int(seed)
    return seed if seed < 2**32 else int(np.random.SeedSequence(seed).generate_state(1)[0])


class PooledTargets(gym.Wrapper):
    """Each reset draws its targets from ``pool`` with the env's own generator (the env runs
    in fixed-target mode): from (K, N + 1, 3) m curves, one per step; from (K, n_steps,
    N + 1, 3) m whole targets (the planted family's, :func:`hmenv.planted.planted_targets`),
    one row."""

    def __init__(self, env: gym.Env, pool: np.ndarray):
        super().__init__(env)
        self.pool = pool

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self.env.reset(seed=seed)
        base: Any = self.env.unwrapped  # a HardMagBeamEnv
        if self.pool.ndim == 4:
            return self.env.reset(
                options={"targets": self.pool[base.np_random.integers(len(self.pool))]}
            )
        index = base.np_random.integers(len(self.pool), size=base.task.n_steps)
        return self.env.reset(options={"targets": self.pool[index]})


class _Tracker(RunTrace):
    """The run's books as an SB3 step callback (called with the algorithm's locals): each
    vector step's designs and errors are charged and recorded (the callback's state is the
    model); training stops before a vector step would pass ``limit`` solves."""

    def __init__(self, task: Task, limit: int, callback: Callback | None):
        super().__init__(limit, callback)
        self.task = task

    def __call__(self, locals_, globals_) -> bool:
        env = locals_["env"]
        X = self.task.space.clip(locals_["actions"], "actions", batched=True)
        errors = np.array([info["error"] for info in locals_["infos"]])
        self.add(X, errors, locals_["self"])
        return not self.stopped and self.used + env.num_envs <= self.budget

    def add(self, X: np.ndarray, errors: np.ndarray, model: Any) -> None:
        """Charge and record the solved designs X (n, d) with their ``errors`` (n,)."""
        self.charge(len(errors))
        self.record(X, errors, model)


@dataclass(frozen=True)
class RLRunResult(RunResult):
    """A :class:`~agents.base.RunResult` and the trained policy.

    Attributes (besides RunResult's; ``best_*`` is the best design evaluated, in training
    or the policy's own):
        policy_error: error of the deterministic policy's design (the run's last solve).
        policy_x: (d,) that design vector.
        model: the trained stable-baselines3 model (not in :meth:`to_dict`).
    """

    policy_error: float
    policy_x: np.ndarray
    model: Any = field(repr=False, compare=False)

    def to_dict(self) -> dict:
        return {
            **super().to_dict(),
            "policy_error": self.policy_error,
            "policy_x": self.policy_x.tolist(),
        }


@dataclass(frozen=True, kw_only=True)
class RLAgent(Agent["Task"]):
    """Base of the SB3 agents: a policy trained on ``HardMagBeam-v0``, then asked once.

    Warm start: ``x0`` is evaluated first (one solve) and so bounds the run's best; it does
    not seed the policy (a map from targets to designs, to which one design is no prior), so
    training is a cold run's, one solve shorter.

    Args:
        n_envs: envs of the vector env (solves per vector step, >= 1).
        net_arch: hidden layer sizes of the policy's (and critics') MLP.
        learning_rate: Adam's step size (> 0).
        device: torch device of the networks (``"cpu"``: small MLPs are fastest there).
    """

    algorithm: ClassVar[type]
    n_envs: int = setting(8, low=1, high=1024, per_budget=True)
    net_arch: tuple[int, ...] = setting((64, 64), low=1, high=4096, length=(1, 16))
    learning_rate: float = setting(1e-3, low=1e-9, high=1.0)
    device: str = setting("cpu")

    def __post_init__(self):
        require_rl()
        super().__post_init__()

    def model_kwargs(self) -> dict:
        """Keyword arguments of the SB3 algorithm (besides policy, env, seed)."""
        return {
            "learning_rate": self.learning_rate,
            "policy_kwargs": {"net_arch": list(self.net_arch)},
            "device": self.device,
            "verbose": 0,
        }

    def make_env(
        self,
        task: Task,
        seed: int,
        random_targets: bool = False,
        families: Sequence[str] | None = None,
        target_pool: np.ndarray | None = None,
    ) -> VecEnv:
        """SB3 ``DummyVecEnv`` of ``n_envs`` copies of ``HardMagBeam-v0`` on ``task``; env i is
        seeded ``seed + i`` at its first reset (arguments as in :meth:`train`)."""
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv

        from hmenv.targets import FAMILIES

        kwargs = {
            "task": task,
            "random_targets": random_targets,
            "families": FAMILIES if families is None else tuple(families),
        }
        wrapper_kwargs = None
        if target_pool is not None:
            pool = np.asarray(target_pool, float)
            curves = pool.ndim == 3 and pool.shape[1:] == task.targets.shape[1:]
            whole = pool.ndim == 4 and pool.shape[1:] == task.targets.shape
            if random_targets or not (curves or whole):
                raise ValueError(
                    f"target_pool: expected (K, {task.targets.shape[1]}, 3) curves or (K, "
                    f"{', '.join(map(str, task.targets.shape))}) targets in m, and "
                    f"random_targets=False, got shape {pool.shape}"
                )
            wrapper_kwargs = {"pool": pool}
        return make_vec_env(
            ENV_ID, self.n_envs, seed, env_kwargs=kwargs, vec_env_cls=DummyVecEnv,
            wrapper_class=None if wrapper_kwargs is None else PooledTargets,  # type: ignore[arg-type]
            wrapper_kwargs=wrapper_kwargs,
        )  # fmt: skip

    def train(
        self,
        task: Task,
        steps: int,
        seed: int = 0,
        *,
        random_targets: bool = False,
        families: Sequence[str] | None = None,
        target_pool: np.ndarray | None = None,
        callback: Callback | None = None,
    ) -> tuple[BaseAlgorithm, _Tracker]:
        """Train a fresh model for at most ``steps`` solves (whole vector steps).

        ``random_targets``: goal-conditioned training on new targets at every reset, from
        ``families`` (default: all of :data:`hmenv.targets.FAMILIES`). ``target_pool``: (K,
        N + 1, 3) m curves instead, each step of an episode drawing one at random (from the
        env's generator), or (K, n_steps, N + 1, 3) m whole targets, each episode drawing
        one. Returns ``(model, tracker)``; the tracker holds ``used`` (solves),
        ``best_error``/``best_x`` (the best evaluated; with random targets, against different
        targets) and ``history()``.
        """
        check_int("steps", steps, 0)
        check_int("seed", seed, 0)
        tracker = _Tracker(task, steps, callback)
        return self._learn(tracker, seed, random_targets, families, target_pool), tracker

    def _learn(
        self,
        tracker: _Tracker,
        seed: int,
        random_targets: bool = False,
        families: Sequence[str] | None = None,
        target_pool: np.ndarray | None = None,
    ) -> BaseAlgorithm:
        """A fresh model trained on ``tracker``'s task and books, with the solves they have
        left (whole vector steps; arguments as in :meth:`train`)."""
        sb3_seed = _sb3_seed(seed)
        with _global_random_restored():
            env = self.make_env(tracker.task, sb3_seed, random_targets, families, target_pool)
            model = self.algorithm("MlpPolicy", env, seed=sb3_seed, **self.model_kwargs())
            vector_steps = (tracker.budget - tracker.used) // self.n_envs
            if vector_steps:
                model.learn(vector_steps * self.n_envs, callback=tracker)
        log.debug("%s seed %d: trained on %d solves", self.name, seed, tracker.used)
        return model

    def run(
        self,
        task: Task,
        budget: int | None = None,
        seed: int = 0,
        callback: Callback | None = None,
        force: bool = False,
    ) -> RLRunResult:
        """Train on ``task``'s targets with at most ``budget - 1`` solves (default
        ``task.budget``), then score the deterministic policy's design with the last one.
        A warm start ``x0`` is the first of those solves (so ``budget`` is at least 2).

        ``callback(step_index, X, errors, model)`` runs after each vector step and after the
        policy's solve (and with the model None after the warm start's); returning True
        stops training (the policy's solve still follows).
        """
        budget = task.budget if budget is None else budget
        check_int("budget", budget, 1 if self.x0 is None else 2)
        check_int("seed", seed, 0)
        self.check_run(int(task.dimension), budget, force)
        tracker = _Tracker(task, budget - 1, callback)
        if self.x0 is not None:
            x0 = np.array(self.x0)[None]
            tracker.add(x0, np.asarray(task.evaluate(x0), float), None)
        model = self._learn(tracker, seed)
        x = propose(model, task, task.targets[None])
        errors = np.asarray(task.evaluate(x), float)
        tracker.add(x, errors, model)
        result = tracker.result(
            self, seed, task, RLRunResult, policy_error=float(errors[0]), policy_x=x[0], model=model
        )
        return cast(RLRunResult, result)


def propose(model: BaseAlgorithm, task: Task, targets: npt.ArrayLike) -> np.ndarray:
    """(n, d) the deterministic policy's design vectors for ``targets`` (n, n_steps, N + 1, 3)
    m, one forward pass of the policy (no solve)."""
    from hmenv.envs import HardMagBeamEnv

    env = HardMagBeamEnv(task)
    obs = np.stack([env.reset(options={"targets": t})[0] for t in np.asarray(targets, float)])
    actions, _ = model.predict(obs, deterministic=True)
    return task.space.clip(actions, "actions", batched=True)


@dataclass(frozen=True, kw_only=True)
class SAC(RLAgent):
    """Soft actor-critic (``stable_baselines3.SAC``), automatic entropy tuning.

    Episodes are one step, so the critic's target is the reward itself (no bootstrap).

    Args (besides :class:`RLAgent`'s):
        learning_starts: solves of uniform random actions before the first update (>= 0).
        batch_size: transitions per gradient step (>= 1).
        gradient_steps: gradient steps per vector step of ``n_envs`` solves (>= 1).
        buffer_size: replay buffer capacity, transitions (>= 1).
        tau: soft update coefficient of the target critics, in (0, 1].
    """

    name = "sac"
    learning_starts: int = setting(256, low=0, high=10**8)
    batch_size: int = setting(256, low=1, high=10**6)
    gradient_steps: int = setting(1, low=1, high=10**4)
    buffer_size: int = setting(200_000, low=1, high=10**8)
    tau: float = setting(0.005, low=0.0, high=1.0, open_low=True)

    @property
    def algorithm(self) -> type[BaseAlgorithm]:  # type: ignore[override]
        return require_rl().SAC

    def model_kwargs(self) -> dict:
        return {
            **super().model_kwargs(),
            "learning_starts": self.learning_starts,
            "batch_size": self.batch_size,
            "train_freq": 1,
            "gradient_steps": self.gradient_steps,
            "buffer_size": self.buffer_size,
            "tau": self.tau,
        }


@dataclass(frozen=True, kw_only=True)
class PPO(RLAgent):
    """Proximal policy optimisation (``stable_baselines3.PPO``), Gaussian policy.

    Episodes are one step, so the advantage is the reward less the value (GAE does not act).

    Args (besides :class:`RLAgent`'s):
        n_steps: vector steps per rollout (a rollout is ``n_steps * n_envs`` solves, >= 1).
        batch_size: minibatch size (>= 2).
        n_epochs: passes over each rollout (>= 1).
        ent_coef: entropy bonus (>= 0).
        log_std_init: initial log standard deviation of the actions.
    """

    name = "ppo"
    n_steps: int = setting(32, low=1, high=10**6)
    batch_size: int = setting(64, low=2, high=10**6)
    n_epochs: int = setting(10, low=1, high=10**4)
    ent_coef: float = setting(0.0, low=0.0, high=10.0)
    log_std_init: float = setting(-0.5, low=-20.0, high=5.0)

    def __post_init__(self):
        super().__post_init__()
        if self.n_steps * self.n_envs < 2:
            raise ValueError("n_steps: a rollout of n_steps * n_envs needs at least 2 solves")

    @property
    def algorithm(self) -> type[BaseAlgorithm]:  # type: ignore[override]
        return require_rl().PPO

    def model_kwargs(self) -> dict:
        kwargs = super().model_kwargs()
        kwargs["policy_kwargs"]["log_std_init"] = self.log_std_init
        return {
            **kwargs,
            "n_steps": self.n_steps,
            "batch_size": self.batch_size,
            "n_epochs": self.n_epochs,
            "ent_coef": self.ent_coef,
        }
