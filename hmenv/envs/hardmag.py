"""HardMagBeam-v0: one-step episodes of inverse design of a hard-magnetic soft beam."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..objective import WHOLE
from ..physics.simulate import SOLVERS
from ..plotting import render_frame
from ..targets import FAMILIES, check_families, sample_targets
from ..tasks import Task, make

RENDER_MODES = ("rgb_array",)
_RESET_OPTIONS = ("targets",)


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
             render_mode=None, random_targets=False, families=FAMILIES)
    ```
    - ``task``: a registered name (``hmenv.tasks.names()``) or a :class:`~hmenv.tasks.Task`.
    - ``solver``: ``"static"`` (Newton with continuation) or ``"explicit"`` (paper's scheme).
    - ``render_mode``: None or ``"rgb_array"`` (target against achieved shape per step).
    - ``random_targets``: sample new targets at every reset.
    - ``families``: target families for ``random_targets``, a subset of
      ``("parabola", "cosine", "sine", "arc")``.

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
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 2}

    def __init__(
        self,
        task: str | Task = "swimmer-parabola",
        solver: str = "static",
        render_mode: str | None = None,
        random_targets: bool = False,
        families: Sequence[str] = FAMILIES,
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
        if random_targets and self.task.comparison != WHOLE:
            raise ValueError(
                f"random_targets: random curves are cantilever targets; task {self.task.name!r} "
                "is a whole structure"
            )
        self.solver = solver
        self.render_mode = render_mode
        self.random_targets = bool(random_targets)
        self.families = check_families(families)
        n_obs = self.task.targets.size
        self.action_space = spaces.Box(-1.0, 1.0, (self.task.dimension,), np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, (n_obs,), np.float32)
        self._targets = self.task.targets
        self._info: dict[str, Any] | None = None  # the last step's info, for render
        #: When True, each step's info also holds ``path`` (the morphing sequence, from one
        #: more solve with the path recorded) and ``targets`` (n_steps, N + 1, 3) m; set by
        #: :class:`hmenv.envs.RecordRerun` for the episodes it logs. Results are unchanged.
        self.record_path = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = {} if options is None else dict(options)
        unknown = set(options) - set(_RESET_OPTIONS)
        if unknown:
            raise ValueError(f"options: unknown key(s) {sorted(unknown)}; known: {_RESET_OPTIONS}")
        info = {}
        if "targets" in options:
            self._targets = self.task.with_targets(options["targets"]).targets
        elif self.random_targets:
            t = self.task
            self._targets, info["families"] = sample_targets(
                self.np_random, t.n_steps, t.length, t.structure.n_elements, self.families
            )
        else:
            self._targets = self.task.targets
        self._info = None
        return self._observation(), info

    def step(self, action: npt.ArrayLike) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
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

    def _observation(self) -> np.ndarray:
        obs = (self._targets / self.task.length).ravel().astype(np.float32)
        return np.clip(obs, -1.0, 1.0)

    def conclude(
        self, info: dict[str, Any], x: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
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
        info["reward_shape"] = -info["shape_error"]
        info["reward_nonconverged"] = -info["penalty"]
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
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs: expected an int >= 1, got {num_envs!r}")
        task = _as_task(task)
        self.envs = [
            HardMagBeamEnv(task, solver, render_mode, random_targets, families)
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
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)  # type: ignore[arg-type]
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        obs: list[np.ndarray] = []
        infos: dict[str, Any] = {}
        for i, (env, s) in enumerate(zip(self.envs, seeds, strict=True)):
            o, info = env.reset(seed=s, options=options)
            obs.append(o)
            infos = self._add_info(infos, info, i)
        self._final = [None] * self.num_envs
        return np.stack(obs), infos

    def step(
        self, actions: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        x = self.task.space.clip(actions, "actions", batched=True)
        if x.shape[0] != self.num_envs:
            raise ValueError(f"actions: expected {self.num_envs} rows, got {x.shape[0]}")
        targets = np.stack([env.targets for env in self.envs])
        _, step_infos = self.task.evaluate_detailed(x, self.solver, targets)
        obs = np.empty((self.num_envs, self.task.targets.size), np.float32)
        rewards = np.empty(self.num_envs)
        infos: dict[str, Any] = {}
        for i, (env, info) in enumerate(zip(self.envs, step_infos, strict=True)):
            final_obs, rewards[i], _, _, final_info = env.conclude(info, x[i])
            self._final[i] = (env.targets, final_info)
            infos = self._add_info(infos, {"final_obs": final_obs, "final_info": final_info}, i)
            obs[i], reset_info = env.reset()
            infos = self._add_info(infos, reset_info, i)
        done = np.ones(self.num_envs, bool)
        return obs, rewards, done, ~done, infos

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
