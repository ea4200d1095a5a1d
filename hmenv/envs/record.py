"""Record the episodes of any agent on ``HardMagBeam-v0`` in Rerun, as Gymnasium wrappers.

:class:`RecordRerun` wraps one env, :class:`RecordRerunVector` a vector env (the native one,
or ``gym.make_vec(..., vectorization_mode="sync" | "async")``). Every ``every``-th finished
episode (of each copy) is logged by :func:`hmenv.rerun_log.log_env_episode`: the decoded action
(one magnetization arrow per segment, the field of each step), the beam morphing through every
field step (the solver's path frames), the target, the reward and the info flags, on the
timelines ``episode``, ``field_step`` and ``frame``. Only those episodes ask the solver for
their path (the env's ``record_path``), and the recording changes no observation or reward.

A ``rerun.RecordingStream`` does not pickle, so the recording lives in the process that holds
the wrapper: wrap an async vector env from outside (it logs what ``step`` returns), and give
each process of a multi-process SB3 ``SubprocVecEnv`` its own file.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from os import PathLike
from typing import Any

import gymnasium as gym
import numpy as np
import rerun as rr
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from .. import rerun_log
from ..tasks import Task
from .hardmag import HardMagBeamEnv, HardMagBeamVectorEnv

#: Info keys the env adds for a recorded step; the wrappers take them out of what they return.
_RECORD_KEYS = ("path", "targets")


class _Recording:
    """The stream both wrappers write to: their own .rrd file, or one the caller holds."""

    def __init__(self, path, recording, every, blueprint):
        if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
            raise ValueError(f"every: expected an int >= 1, got {every!r}")
        if (path is None) == (recording is None):
            raise ValueError(
                "path, recording: give exactly one, an .rrd path or a rerun.RecordingStream"
            )
        if recording is not None and not isinstance(recording, rr.RecordingStream):
            raise ValueError(f"recording: expected a rerun.RecordingStream, got {recording!r}")
        self.every = int(every)
        self.owned = recording is None
        self.rec = (
            rerun_log.open_recording(path, blueprint=blueprint, in_place=True)
            if self.owned
            else recording
        )
        self.closed = False
        self.warned = False

    def logs(self, episode: int) -> bool:
        """Whether episode ``episode`` is logged: every ``every``-th, and none after
        :meth:`close` (the first such episode warns)."""
        if self.closed:
            if not self.warned:
                warnings.warn(
                    "the recording is closed: episodes after close() are not recorded",
                    stacklevel=3,
                )
                self.warned = True
            return False
        return episode % self.every == 0

    def close(self) -> None:
        """Flush; close the stream too if it is the wrapper's own file. Idempotent."""
        if self.closed:
            return
        if self.owned:
            rerun_log.close_recording(self.rec)
        else:
            self.rec.flush()
        self.closed = True


class RecordRerun(gym.Wrapper):
    """Log every ``every``-th episode of a ``HardMagBeam-v0`` env to Rerun.

    Args:
        env: a :class:`~hmenv.envs.HardMagBeamEnv`, wrapped or not (e.g. ``gym.make(...)``).
        path: the .rrd file to write (parents are created); a path that cannot be written
            raises OSError here. Or None, with ``recording``.
        recording: a ``rerun.RecordingStream`` the caller holds (a live viewer, a shared file,
            e.g. from :func:`hmenv.rerun_log.open_recording`); it is flushed, never closed.
        every: log the episodes whose index (0, 1, ..., counting finished episodes) is a
            multiple of ``every``.
        prefix: entity path under which the episodes are logged.

    Each logged episode is flushed to the file when it ends, so a killed process leaves a file
    that holds every finished one. :meth:`close` flushes and closes. Attributes:
    ``episode_id`` (episodes finished), ``n_recorded`` (episodes logged), ``recording``.
    """

    def __init__(
        self,
        env: gym.Env,
        path: str | PathLike | None = None,
        *,
        recording: rr.RecordingStream | None = None,
        every: int = 1,
        prefix: str = "env",
    ):
        if not isinstance(env.unwrapped, HardMagBeamEnv):
            raise ValueError(
                f"env: expected a HardMagBeam-v0 env (hmenv.envs.HardMagBeamEnv), got {env!r}"
            )
        super().__init__(env)
        self._recording = _Recording(path, recording, every, rerun_log.default_blueprint())
        self.recording = self._recording.rec
        self.prefix = prefix
        self.episode_id = 0
        self.n_recorded = 0
        self._frame = 0

    def step(self, action):
        base = self.env.unwrapped
        base.record_path = logged = self._recording.logs(self.episode_id)
        obs, reward, terminated, truncated, info = self.env.step(action)
        extra = {key: info.pop(key) for key in _RECORD_KEYS if key in info}
        if terminated or truncated:
            if logged:
                info_logged = {**info, **extra}
                self._frame += rerun_log.log_env_episode(
                    self.recording,
                    base.task,
                    info_logged,
                    reward,
                    self.episode_id,
                    self.prefix,
                    self._frame,
                    styles=self.n_recorded == 0,
                )
                self.recording.flush()
                self.n_recorded += 1
            self.episode_id += 1
        return obs, reward, terminated, truncated, info

    def close(self):
        self._recording.close()
        super().close()


class RecordRerunVector(VectorWrapper):
    """:class:`RecordRerun` for a vector env: copy i is logged under ``prefix/i``.

    Args:
        env: ``gym.make_vec("HardMagBeam-v0", n)`` (native, the default), or a sync or async
            vector env of HardMagBeam-v0 envs; any autoreset mode.
        path, recording, every, prefix: as in :class:`RecordRerun`; ``every`` counts the
            episodes of each copy.

    Each copy has its own ``episode`` and ``frame`` numbering. A file written by the wrapper
    gets a blueprint with one tab per copy. Attributes: ``episode_id`` (num_envs,) episodes
    finished per copy, ``n_recorded`` episodes logged in all.
    """

    def __init__(
        self,
        env: VectorEnv,
        path: str | PathLike | None = None,
        *,
        recording: rr.RecordingStream | None = None,
        every: int = 1,
        prefix: str = "env",
    ):
        self._tasks, self._set_record_path = _copies(env)
        super().__init__(env)
        n = self.num_envs
        self.prefix = prefix
        blueprint = rerun_log.default_blueprint([f"{prefix}/{i}" for i in range(n)])
        self._recording = _Recording(path, recording, every, blueprint)
        self.recording = self._recording.rec
        self.autoreset_mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self.episode_id = np.zeros(n, np.int64)
        self.n_recorded = 0
        self._frames = np.zeros(n, np.int64)
        self._styled = np.zeros(n, bool)  # the copy's static rows are logged
        self._flags = None  # record_path as last set on each copy
        self._resetting = np.zeros(n, bool)  # copies whose next step is a next-step autoreset

    def reset(self, *, seed=None, options=None):
        out = self.env.reset(seed=seed, options=options)
        mask = None if options is None else options.get("reset_mask")
        self._resetting[... if mask is None else np.asarray(mask, bool)] = False
        return out

    def step(self, actions):
        flags = np.array([self._recording.logs(e) for e in self.episode_id])
        if self._flags is None or not np.array_equal(flags, self._flags):
            self._set_record_path([bool(f) for f in flags])
            self._flags = flags
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        done = np.logical_or(terminations, truncations)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            ended, source = done, infos.get("final_info", {})
        else:
            ended, source = done & ~self._resetting, infos
        logged = False
        for i in np.flatnonzero(ended):
            if flags[i]:
                self._frames[i] += rerun_log.log_env_episode(
                    self.recording,
                    self._tasks[i],
                    _info_of(source, i),
                    rewards[i],
                    int(self.episode_id[i]),
                    f"{self.prefix}/{i}",
                    int(self._frames[i]),
                    styles=not self._styled[i],
                )
                self._styled[i] = True
                self.n_recorded += 1
                logged = True
            self.episode_id[i] += 1
        if logged:
            self.recording.flush()
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._resetting = done
        for key in _RECORD_KEYS:
            source.pop(key, None)
            source.pop(f"_{key}", None)
        return obs, rewards, terminations, truncations, infos

    def close(self, **kwargs):
        self._recording.close()
        super().close(**kwargs)


def _copies(env) -> tuple[list[Task], Callable[[list[bool]], None]]:
    """The task of each copy of a HardMagBeam-v0 vector env, and a setter of their
    ``record_path`` flags (one bool per copy)."""
    base: Any = env.unwrapped if isinstance(env, VectorEnv) else None
    if isinstance(base, HardMagBeamVectorEnv):

        def set_native(flags):
            for copy, flag in zip(base.envs, flags, strict=True):
                copy.record_path = flag

        return [base.task] * base.num_envs, set_native
    try:
        copies = base.get_attr("unwrapped")
    except Exception:  # not a vector env, or no sub-environments to ask
        copies = None
    if not copies or not all(isinstance(c, HardMagBeamEnv) for c in copies):
        raise ValueError(
            "env: expected a vector env of HardMagBeam-v0 (gym.make_vec('HardMagBeam-v0', ...)),"
            f" got {env!r}"
        )
    return [c.task for c in copies], lambda flags: base.set_attr("record_path", flags)


def _info_of(infos: dict, i: int) -> dict:
    """Copy i's info out of a vector info dict (arrays with ``_key`` masks, nested dicts)."""
    out = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        if isinstance(value, dict):
            out[key] = _info_of(value, i)
        elif infos.get(f"_{key}", np.ones(i + 1, bool))[i]:
            out[key] = value[i]
    return out
