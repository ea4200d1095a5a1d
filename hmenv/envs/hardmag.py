"""HardMagBeam-v0: one-step episodes of inverse design of a hard-magnetic soft beam."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

from ..objective import WHOLE, Score, score
from ..physics.simulate import SOLVERS
from ..planted import PlantedTargets, planted_targets
from ..plotting import render_frame
from ..targets import FAMILIES, check_families, sample_targets
from ..tasks import Task, make
from ..validation import check_cost, finite_array

RENDER_MODES = ("rgb_array",)
_RESET_OPTIONS = ("targets",)
#: The goal families of ``goals=``, beside an array of targets.
GOALS = ("planted", "random")


class HardMagBeamEnv(gym.Env):
    """Program a hard-magnetic beam so that it morphs into target shapes (one step per episode).

    ## Description
    A cantilever of hard-magnetic elastomer (paper: L = 17.5 mm, 20 elements, magnetization
    designed in 10 segments) bends under uniform magnetic fields applied one after another.
    The agent chooses, in one action, each segment's magnetization and every designed field
    step; the beam is solved to equilibrium at each step (field ramped from the previous
    step's equilibrium) and scored against the target shape of each step (paper Eq. 14/17).
    The task (structure, design space, targets) comes from :mod:`hmenv.tasks`; the default,
    ``swimmer-parabola`` (Table 4), designs both the magnetization and two field steps.

    ## Action Space
    ``Box(-1, 1, (d,), float32)``, decoded by the task's :class:`~hmenv.spaces.DesignSpace`
    (``env.unwrapped.task.space``: ``labels`` names each coordinate, ``levels`` marks the
    discrete ones; the decoding rules are in :mod:`hmenv.spaces`). Values outside [-1, 1],
    ±inf included, are clipped to it. An action that holds NaN, is not numeric or does not
    have shape (d,) raises ValueError naming the action.

    ## Observation Space
    ``Box(-1, 1, (n_steps * (N + 1) * 3,), float32)``: the target nodes of every step (step,
    node, xyz order) divided by the beam length L. Target nodes lie within L of the clamp at
    the origin, so they fit the bounds (the observation is clipped to them against rounding).
    The observation is the same before and after the step.

    ## Rewards
    ``reward = -error``, with error the sum over steps of Eq. 14 (0 is a perfect match). A
    step whose solve did not converge is charged ``1 + (N + 1) L / sum_i |x_target_i|``
    instead (:func:`hmenv.objective.nonconverged_error`), worse than any shape the beam can take.
    ``info["reward_shape"] + info["reward_nonconverged"] == reward``. The reward is a finite
    Python float; the env never returns NaN.

    ## Episode End
    Every episode is one step: ``terminated=True``, ``truncated=False``.

    ## Starting State
    ``reset(seed=None, options=None)`` sets the episode's targets: ``options={"targets": ...}``
    takes one curve per step (:class:`~hmenv.targets.Graph`, :class:`~hmenv.targets.Arc`, ...) or
    a (n_steps, N + 1, 3) array of nodes in m, for that episode only. Otherwise the task's
    targets are used, or, with ``random_targets=True``, targets sampled from ``families``
    with ``self.np_random`` (:func:`hmenv.targets.sample_targets`), one curve per field step of
    the task. Reset info holds ``families`` (the family of each step) in random mode.

    ## Info
    After ``step``: ``error``, ``shape_error``, ``penalty``, ``step_errors`` (n_steps,),
    ``converged``, ``stable`` (in 3-D) and ``left_plane`` (n_steps,) bool, the decoded design in SI
    (``magnetization`` (n_elements, 3) A/m, ``fields`` (n_steps, 3) T, ``shear_modulus``
    (n_elements,) Pa), ``nodes`` (n_steps, N + 1, 3) m as solved, and the reward terms
    ``reward_shape`` and ``reward_nonconverged``. With ``record_path`` on (what
    :class:`hmenv.envs.RecordRerun` sets for the episodes it logs), also ``path`` and ``targets``.

    ## Arguments
    ```python
    gym.make("HardMagBeam-v0", task="swimmer-parabola", solver="static",
             render_mode=None, random_targets=False, families=FAMILIES,
             goals=None, goal_pool=1024)
    ```
    - ``task``: a registered name (``hmenv.tasks.names()``) or a :class:`~hmenv.tasks.Task`.
    - ``solver``: ``"static"`` (Newton with continuation) or ``"explicit"`` (paper's scheme).
    - ``render_mode``: None or ``"rgb_array"`` (target against achieved shape per step).
    - ``random_targets``: sample new targets at every reset.
    - ``families``: target families for ``random_targets`` (or ``goals="random"``), a subset
      of ``("parabola", "cosine", "sine", "arc")``.
    - ``goals``: None (the plain env above), ``"planted"``, ``"random"`` or an array of target
      nodes (k, n_steps, N + 1, 3) m, each coordinate within L of the origin: a
      goal-conditioned env (see Goals); not with ``random_targets``.
    - ``goal_pool``: the number of planted targets of ``goals="planted"``, an int >= 1 (it
      costs ``goal_pool`` x n_steps field-step solves, at the first reset).

    ## Goals
    With ``goals`` set the env is goal-conditioned (Gymnasium-Robotics' ``GoalEnv`` API, which
    stable-baselines3's ``HerReplayBuffer`` takes): each reset draws the episode's target, the
    *desired goal*, and the observation is a ``Dict``:

    - ``desired_goal``: the target, as a goal vector (below).
    - ``achieved_goal``: the shape the beam holds, as a goal vector: before the step the
      undeformed beam (no field), after it the solved shape of the action.
    - ``observation``: ``Box(-1, 1, (d,), float32)``, the design that made ``achieved_goal``:
      zeros before the step, the clipped action after it.

    A goal vector is ``Box(float64)`` of size ``n_steps * (N + 1) * 3 + n_steps``: the nodes of
    every step over L (step, node, xyz order, clipped to [-1, 1]), then one flag per step, 1
    where the shape is an equilibrium and 0 where its solve did not converge (the nodes of such
    a step are the undeformed beam's, never NaN). A desired goal's flags are 1.
    ``compute_reward(achieved_goal, desired_goal, info)`` takes goal vectors with any leading
    batch shape and returns minus the penalised error of :func:`hmenv.objective.score`
    computed from them alone: a step counts as converged when both flags are 1, and is
    otherwise charged :func:`~hmenv.objective.nonconverged_error` of the desired nodes.
    ``info`` is not read, so a relabelled transition gets the right reward even where
    ``HerReplayBuffer`` keeps no infos (its default ``copy_info_dict=False``), and a shape
    that did not converge never scores as reached. The step's reward *is*
    ``compute_reward(obs["achieved_goal"], obs["desired_goal"], info)`` (and ``info``'s reward
    terms come from the same score); it differs from ``-info["error"]``, the solve's own
    score, only by the rounding of nodes / L. ``compute_terminated`` (True) and
    ``compute_truncated`` (False) of Gymnasium-Robotics' multi-goal API take the same
    arguments. The three exist only in goal mode: stable-baselines3 takes any env with a
    ``compute_reward`` for a goal env.

    ``goals="planted"``: the desired goal is drawn uniformly from a pool of ``goal_pool``
    planted targets (:func:`hmenv.planted.planted_targets`: the solved shapes of designs drawn
    uniformly from the task's space, by the static solver whatever ``solver`` is). The pool is
    solved once, at the first reset (the default 1024 took 3 s on table3, 11 s on the two-step
    swimmer, on 2 busy cores), with a seed drawn from a child of ``self.np_random``
    (``spawn``, which leaves its stream as it was: ``reset(seed=s)`` draws the same goals
    whether or not the pool is drawn then); later resets keep it. ``env.unwrapped.goal_pool``
    holds it (``x`` (k, d), ``targets`` (k, n_steps, N + 1, 3) m), and reset info
    ``goal_index`` names the episode's row: the action ``goal_pool.x[goal_index]`` gets reward
    0. ``goals=`` an array (k, n_steps, N + 1, 3) of target nodes in m draws from its rows
    instead (reset info ``goal_index`` too). ``goals="random"`` draws random curves from
    ``families``, as ``random_targets`` does (reset info ``families``).
    ``reset(options={"targets": ...})`` still sets one episode's desired goal.

    Episodes stay one step long. For HER's ``"future"``, ``"final"`` and ``"episode"``
    strategies alike, the goal a transition is then relabelled with is its own achieved shape:
    the hindsight a one-shot design needs ("the design ``a`` makes the shape ``g``": reward 0
    at desired goal ``g``, or the penalty where ``a`` did not converge).

    ## Vectorisation
    ``gym.make_vec("HardMagBeam-v0", num_envs=n)`` (``vectorization_mode="vector_entry_point"``,
    the default here) gives :class:`HardMagBeamVectorEnv`, which solves the whole batch in one
    ``simulate_batch``. With ``vectorization_mode="sync"`` or ``"async"`` pass
    ``vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}``: under the default
    next-step autoreset every second step of a one-step env is a wasted reset.

    ## Version History
    * v0: Initial version: one-step episodes whose action is the whole design vector of a
      :mod:`hmenv.tasks` task, solved by hmenv's static (or explicit) Kirchhoff rod solver;
      reward minus the paper's Eq. 17 error, non-converged steps charged a constant penalty;
      the observation is the targets over the beam length; fixed, per-episode or random
      targets; a native vector env solving all copies in one batch.
      Goal-conditioned with ``goals=`` (Dict observations and ``compute_reward``); the
      default, ``goals=None``, is unchanged.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 2}

    def __init__(
        self,
        task: str | Task = "swimmer-parabola",
        solver: str = "static",
        render_mode: str | None = None,
        random_targets: bool = False,
        families: Sequence[str] = FAMILIES,
        goals: str | npt.ArrayLike | None = None,
        goal_pool: int = 1024,
    ):
        self.task = _as_task(task)
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {SOLVERS}, got {solver!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode: expected None or one of {RENDER_MODES}, got {render_mode!r}"
            )
        if not isinstance(random_targets, bool | np.bool_):
            raise ValueError(f"random_targets: expected a bool, got {random_targets!r}")
        self._goal_mode, self._goal_targets = _check_goals(goals, self.task)
        if random_targets and self._goal_mode is not None:
            raise ValueError("random_targets: not with goals (use goals='random')")
        if (random_targets or self._goal_mode == "random") and self.task.comparison != WHOLE:
            name = "random_targets" if random_targets else "goals"
            raise ValueError(
                f"{name}: random curves are cantilever targets; task {self.task.name!r} "
                "is a whole structure"
            )
        _check_count("goal_pool", goal_pool)
        if self._goal_mode == "planted":
            n = goal_pool * self.task.n_steps
            check_cost("goal_pool", n, "target_solves", "field-step solves")
        self.solver = solver
        self.render_mode = render_mode
        self.random_targets = bool(random_targets)
        self.families = check_families(families)
        self._goal_pool_size = int(goal_pool)
        #: ``goals="planted"``: the pool of planted targets, drawn at the first reset (None
        #: before, and in the other modes).
        self.goal_pool: PlantedTargets | None = None
        n_obs = self.task.targets.size
        d = self.task.dimension
        self.action_space = spaces.Box(-1.0, 1.0, (d,), np.float32)
        self.observation_space: spaces.Box | spaces.Dict
        if self._goal_mode is None:
            self.observation_space = spaces.Box(-1.0, 1.0, (n_obs,), np.float32)
        else:
            low = np.concatenate([np.full(n_obs, -1.0), np.zeros(self.task.n_steps)])
            goal = spaces.Box(low, 1.0, dtype=np.float64)
            self.observation_space = spaces.Dict(
                {
                    "observation": spaces.Box(-1.0, 1.0, (d,), np.float32),
                    "achieved_goal": goal,
                    "desired_goal": goal,
                }
            )
        self._straight = np.broadcast_to(self.task.structure.nodes, self.task.targets.shape)
        self._design, self._achieved = self._start()  # goal mode: observation, achieved_goal
        if self._goal_mode is not None:
            # only then: stable-baselines3 takes an env with compute_reward for a GoalEnv
            self.compute_reward = self._compute_reward
            self.compute_terminated = self._compute_terminated
            self.compute_truncated = self._compute_truncated
        self._targets = self.task.targets
        self._info: dict[str, Any] | None = None  # the last step's info, for render
        #: When True, each step's info also holds ``path`` (the morphing sequence, from one
        #: more solve with the path recorded) and ``targets`` (n_steps, N + 1, 3) m; set by
        #: :class:`hmenv.envs.RecordRerun` for the episodes it logs. Results are unchanged.
        self.record_path = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        options = {} if options is None else dict(options)
        unknown = set(options) - set(_RESET_OPTIONS)
        if unknown:
            raise ValueError(f"options: unknown key(s) {sorted(unknown)}; known: {_RESET_OPTIONS}")
        info: dict[str, Any] = {}
        if "targets" in options:
            self._targets = self.task.with_targets(options["targets"]).targets
        elif self.random_targets or self._goal_mode == "random":
            t = self.task
            self._targets, info["families"] = sample_targets(
                self.np_random, t.n_steps, t.length, t.structure.n_elements, self.families
            )
        elif self._goal_mode is not None:
            pool = self._pool()
            info["goal_index"] = int(self.np_random.integers(len(pool)))
            self._targets = pool[info["goal_index"]]
        else:
            self._targets = self.task.targets
        self._info = None
        self._design, self._achieved = self._start()
        return self._observation(), info

    def _start(self) -> tuple[np.ndarray, np.ndarray]:
        """Goal mode's ``observation`` and ``achieved_goal`` before the step: the zero design
        and the undeformed beam."""
        ok = np.ones(self.task.n_steps, bool)
        return np.zeros(self.task.dimension, np.float32), self.goal_vector(self._straight, ok)

    def _pool(self) -> np.ndarray:
        """(k, n_steps, N + 1, 3) m: the goal targets, the planted pool drawn on first use."""
        if self._goal_targets is not None:
            return self._goal_targets
        if self.goal_pool is None:  # a child generator: the goal draws are the same either way
            seed = int(self.np_random.spawn(1)[0].integers(2**32))
            self.goal_pool = planted_targets(self.task, self._goal_pool_size, seed)
        return self.goal_pool.targets

    def goal_vector(self, nodes: npt.ArrayLike, converged: npt.ArrayLike) -> np.ndarray:
        """The goal vector (see Goals) of ``nodes`` (n_steps, N + 1, 3) m and the per-step
        flags ``converged`` (n_steps,): a step that did not converge holds the undeformed
        beam's nodes."""
        ok = np.asarray(converged, bool)
        nodes = np.where(ok[:, None, None], nodes, self._straight)
        scaled = np.clip(nodes / self.task.length, -1.0, 1.0)
        return np.concatenate([scaled.ravel(), ok.astype(np.float64)])

    def _compute_reward(
        self, achieved_goal: npt.ArrayLike, desired_goal: npt.ArrayLike, info: Any = None
    ) -> float | np.ndarray:
        """``compute_reward`` of goal mode: minus the penalised error (Eq. 17) of achieved
        against desired goal vectors, each (..., n_goal) with broadcastable leading shapes; a
        float for one pair, else an array of the leading shape. ``info`` is not read (see
        Goals)."""
        sc, lead = self._goal_score(achieved_goal, desired_goal)
        return float(-sc.error[0]) if lead == () else -sc.error.reshape(lead)

    def _compute_terminated(
        self, achieved_goal: npt.ArrayLike, desired_goal: npt.ArrayLike, info: Any = None
    ) -> bool | np.ndarray:
        """``compute_terminated`` of goal mode: True (every episode is one step), a bool for
        one pair, else an array of the leading shape."""
        return _per_pair(achieved_goal, desired_goal, True)

    def _compute_truncated(
        self, achieved_goal: npt.ArrayLike, desired_goal: npt.ArrayLike, info: Any = None
    ) -> bool | np.ndarray:
        """``compute_truncated`` of goal mode: False, shaped as ``compute_terminated``."""
        return _per_pair(achieved_goal, desired_goal, False)

    def _goal_score(
        self, achieved_goal: npt.ArrayLike, desired_goal: npt.ArrayLike
    ) -> tuple[Score, tuple[int, ...]]:
        """The score of goal vectors (..., n_goal), flattened to (D,), and their leading shape."""
        t = self.task
        n_goal = t.targets.size + t.n_steps
        goals = []
        for name, value in (("achieved_goal", achieved_goal), ("desired_goal", desired_goal)):
            g = finite_array(name, value)
            if g.ndim == 0 or g.shape[-1] != n_goal:
                raise ValueError(f"{name}: expected shape (..., {n_goal}), got {g.shape}")
            goals.append(g)
        a, d = np.broadcast_arrays(*goals)
        lead = a.shape[:-1]
        a, d = a.reshape(-1, n_goal), d.reshape(-1, n_goal)
        m = t.targets.size
        converged = (a[:, m:] > 0.5) & (d[:, m:] > 0.5)
        nodes = a[:, :m].reshape(-1, *t.targets.shape) * t.length
        targets = d[:, :m].reshape(-1, *t.targets.shape) * t.length
        return score(nodes, converged, targets, t.length, t.comparison), lead

    def step(self, action: npt.ArrayLike) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        x = self.task.space.clip(action, "action")
        _, infos = self.task.evaluate_detailed(x[None], self.solver, self._targets[None])
        return self.conclude(infos[0], x)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render: no render_mode was set (use render_mode='rgb_array')")
            return None
        return render_frame(self.task, self._targets, self._info)

    @property
    def targets(self) -> np.ndarray:
        """(n_steps, N + 1, 3) m: the current episode's target nodes (set by ``reset``)."""
        return self._targets

    def _observation(self) -> Any:
        """The target nodes / L (float32), or with goals the Dict observation (see Goals)."""
        if self._goal_mode is not None:
            return {
                "observation": self._design.copy(),
                "achieved_goal": self._achieved.copy(),
                "desired_goal": self._desired_goal(),
            }
        obs = (self._targets / self.task.length).ravel().astype(np.float32)
        return np.clip(obs, -1.0, 1.0)

    def _desired_goal(self) -> np.ndarray:
        return self.goal_vector(self._targets, np.ones(self.task.n_steps, bool))

    def conclude(
        self, info: dict[str, Any], x: np.ndarray
    ) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Finish a step whose solve was made elsewhere and return the step's 5-tuple.

        ``info``: the solve's info dict (:meth:`hmenv.tasks.Task.evaluate_detailed` against
        :attr:`targets`) for the clipped action ``x`` (d,); the reward terms (and, with
        ``record_path``, the path and targets) are added to it. :meth:`step` solves one
        action and ends here; :class:`HardMagBeamVectorEnv` solves all its copies' actions
        in one batch and ends each copy's step here.
        """
        if self.record_path:
            design = self.task.space.decode(x)
            info["path"] = self.task.solve(design, self.solver).result.path
            info["targets"] = self._targets.copy()
        shape_error, penalty = info["shape_error"], info["penalty"]
        if self._goal_mode is not None:  # the reward of the goals, as compute_reward gives it
            self._design = x.astype(np.float32)
            self._achieved = self.goal_vector(info["nodes"], info["converged"])
            sc, _ = self._goal_score(self._achieved, self._desired_goal())
            shape_error, penalty = float(sc.shape_error[0]), float(sc.penalty[0])
        info["reward_shape"] = -shape_error
        info["reward_nonconverged"] = -penalty
        self._info = info
        reward = float(info["reward_shape"] + info["reward_nonconverged"])
        return self._observation(), reward, True, False, info


class HardMagBeamVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`HardMagBeamEnv` whose step is one ``simulate_batch``.

    Same arguments as :class:`HardMagBeamEnv` (all copies share the task). Autoreset is
    same-step (``metadata["autoreset_mode"]``): every step ends every episode, resets each copy
    and returns the new episodes' observations; the finished episodes' observations and infos
    are in ``infos["final_obs"]`` and ``infos["final_info"]``. ``reset(seed=s)`` seeds copy i
    with ``s + i`` (or pass a list of seeds), so copy i replays a single env seeded ``s + i``.
    With ``goals`` the observations are Dicts of batched arrays; with ``goals="planted"`` every
    copy draws from copy 0's pool (drawn at the first reset): copy i replays a single env
    seeded ``s + i`` that has the same ``goal_pool``.
    """

    metadata = {
        "render_modes": list(RENDER_MODES),
        "render_fps": 2,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        task: str | Task = "swimmer-parabola",
        solver: str = "static",
        render_mode: str | None = None,
        random_targets: bool = False,
        families: Sequence[str] = FAMILIES,
        goals: str | npt.ArrayLike | None = None,
        goal_pool: int = 1024,
    ):
        _check_count("num_envs", num_envs)
        task = _as_task(task)
        self.envs = [
            HardMagBeamEnv(task, solver, render_mode, random_targets, families, goals, goal_pool)
            for _ in range(int(num_envs))
        ]
        self.num_envs = int(num_envs)
        self.task, self.solver, self.render_mode = task, solver, render_mode
        self.single_action_space = self.envs[0].action_space
        self.single_observation_space = self.envs[0].observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        # (targets, info) of each copy's last episode
        self._final: list[tuple[np.ndarray, dict[str, Any]] | None] = [None] * self.num_envs

    def reset(
        self,
        *,
        seed: int | Sequence[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)  # type: ignore[arg-type]
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        obs: list[Any] = []
        infos: dict[str, Any] = {}
        for i, (env, s) in enumerate(zip(self.envs, seeds, strict=True)):
            if env.goal_pool is None:  # planted goals: one pool, copy 0's
                env.goal_pool = self.envs[0].goal_pool
            o, info = env.reset(seed=s, options=options)
            obs.append(o)
            infos = self._add_info(infos, info, i)
        self._final = [None] * self.num_envs
        return self._batch(obs), infos

    def _batch(self, obs: list[Any]) -> Any:
        """The copies' observations as one batch of ``observation_space``."""
        out: Any = create_empty_array(self.single_observation_space, self.num_envs)
        return concatenate(self.single_observation_space, obs, out)

    def step(
        self, actions: npt.ArrayLike
    ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        x = self.task.space.clip(actions, "actions", batched=True)
        if x.shape[0] != self.num_envs:
            raise ValueError(f"actions: expected {self.num_envs} rows, got {x.shape[0]}")
        targets = np.stack([env.targets for env in self.envs])
        _, step_infos = self.task.evaluate_detailed(x, self.solver, targets)
        obs: list[Any] = []
        rewards = np.empty(self.num_envs)
        infos: dict[str, Any] = {}
        for i, (env, info) in enumerate(zip(self.envs, step_infos, strict=True)):
            final_obs, rewards[i], _, _, final_info = env.conclude(info, x[i])
            self._final[i] = (env.targets, final_info)
            infos = self._add_info(infos, {"final_obs": final_obs, "final_info": final_info}, i)
            o, reset_info = env.reset()
            obs.append(o)
            infos = self._add_info(infos, reset_info, i)
        done = np.ones(self.num_envs, bool)
        return self._batch(obs), rewards, done, ~done, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One frame per copy: its last finished episode (or its current targets)."""
        if self.render_mode is None:
            gym.logger.warn("render: no render_mode was set (use render_mode='rgb_array')")
            return None
        return tuple(
            render_frame(self.task, *(final or (env.targets, None)))
            for env, final in zip(self.envs, self._final, strict=True)
        )


def _as_task(task) -> Task:
    if isinstance(task, str):
        return make(task)
    if not isinstance(task, Task):
        raise ValueError(f"task: expected a task name or a hmenv.tasks.Task, got {task!r}")
    return task


def _check_goals(goals, task: Task) -> tuple[str | None, np.ndarray | None]:
    """(mode, targets) of a ``goals`` argument: mode None, ``"planted"``, ``"random"`` or
    ``"array"``, with the (k, n_steps, N + 1, 3) m targets of an array."""
    if goals is None:
        return None, None
    if isinstance(goals, str):
        if goals not in GOALS:
            raise ValueError(f"goals: expected None, one of {GOALS} or an array, got {goals!r}")
        return goals, None
    targets = finite_array("goals", goals, (None, *task.targets.shape))
    if len(targets) == 0:
        raise ValueError("goals: expected at least one target, got an empty array")
    reach = np.abs(targets).max() / task.length
    if reach > 1.0 + 1e-9:  # a goal vector's nodes / L lie in [-1, 1]
        raise ValueError(f"goals: a node lies {reach:.3g} L from the origin; expected <= L")
    return "array", targets


def _per_pair(achieved_goal: npt.ArrayLike, desired_goal: npt.ArrayLike, value: bool):
    """``value`` for one pair of goal vectors, else an array of their leading shape."""
    lead = np.broadcast_shapes(np.shape(achieved_goal)[:-1], np.shape(desired_goal)[:-1])
    return value if lead == () else np.full(lead, value)


def _check_count(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name}: expected an int >= 1, got {value!r}")
