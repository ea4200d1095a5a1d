"""RecordRerun / RecordRerunVector: what the .rrd files hold, read back with RrdReader, and
that recording changes nothing the agent sees."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from rerun.chunk import RrdReader

from hmenv import rerun_log
from hmenv.envs import RecordRerun, RecordRerunVector
from hmenv.targets import MM

ROOT = Path(__file__).resolve().parents[1]
MORPH = ("beam", "magnetization", "field", "load", "error", "target")
PER_STEP = ("step_error", "action/field", "flags/converged", "flags/stable")


def read(path) -> dict:
    """entity path -> {"timelines": set, "columns": {name: list of the temporal rows' values}}."""
    out = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            continue
        entry = out.setdefault(chunk.entity_path, {"timelines": set(), "columns": {}})
        entry["timelines"] |= set(chunk.timeline_names) - {"log_time"}
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            entry["columns"].setdefault(name, []).extend(batch.column(name).to_pylist())
    return out


def view_origins(path) -> list[tuple[str, str]]:
    """(kind, origin) of every view of the recording's default blueprint."""
    reader = RrdReader(path)
    views = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kind = batch.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
            origin = batch.column("ViewBlueprint:space_origin").to_pylist()[0][0]
            views.append((kind, origin))
    return sorted(views)


def episodes(entry) -> list[int]:
    return sorted(set(entry["columns"]["episode"]))


def scalars(entry) -> np.ndarray:
    return np.array(entry["columns"]["Scalars:scalars"], float)


def play(env, n, seed=0):
    """n one-step episodes with seeded random actions: (observations, rewards, infos)."""
    rng = np.random.default_rng(seed)
    obs, rewards, infos = [], [], []
    for k in range(n):
        o, _ = env.reset(seed=seed + k)
        o2, r, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        assert terminated and not truncated
        obs += [o, o2]
        rewards.append(r)
        infos.append(info)
    return obs, rewards, infos


def make(**kwargs):
    return gym.make("HardMagBeam-v0", random_targets=True, **kwargs)


def test_single_env_seven_episodes(tmp_path):
    env = RecordRerun(make(), tmp_path / "one.rrd")
    _, rewards, infos = play(env, 7)
    env.close()
    task = env.unwrapped.task
    got = read(tmp_path / "one.rrd")
    for name in (*MORPH, "reward", *PER_STEP):
        assert episodes(got[f"/env/{name}"]) == list(range(7)), name
    assert got["/env/beam"]["timelines"] == {"episode", "field_step", "frame"}
    assert got["/env/reward"]["timelines"] == {"episode", "frame"}
    assert "/env/flags/left_plane" not in got or "left_plane" in infos[0]
    np.testing.assert_array_equal(scalars(got["/env/reward"]).ravel(), rewards)

    beam = got["/env/beam"]["columns"]
    frames = np.array(beam["frame"])
    assert np.array_equal(np.sort(frames), np.arange(frames.size))  # one frame numbering
    for e, info in enumerate(infos):
        rows = [i for i, v in enumerate(beam["episode"]) if v == e]
        # The last path frame is the equilibrium the env scored (its own solve, no path).
        last = np.array(beam["LineStrips3D:strips"][rows[-1]][0])
        np.testing.assert_allclose(last, info["nodes"][-1] / MM, atol=1e-4)
        assert "path" not in info and "targets" not in info  # taken out again
    # Targets: the episode's random targets, the first frame of each field step.
    target = got["/env/target"]["columns"]
    assert target["field_step"][:2] == [0, 1]
    obs0, _ = make().reset(seed=0)
    np.testing.assert_allclose(
        np.array(target["LineStrips3D:strips"][0][0]) * MM / task.length,
        obs0.reshape(task.n_steps, -1, 3)[0],
        atol=1e-6,
    )
    # One arrow per segment; at load 0 the beam is straight and each arrow is the segment's M.
    mag = got["/env/magnetization"]["columns"]
    vectors = np.array(mag["Arrows3D:vectors"][0])
    assert vectors.shape == (task.space.n_segments, 3)
    m = infos[0]["magnetization"][np.cumsum((0, *task.space.segments[:-1]))]
    length = np.linalg.norm(m, axis=1)
    shown = np.linalg.norm(vectors, axis=1)
    np.testing.assert_allclose(shown / shown.max(), length / length.max(), atol=1e-6)
    nonzero = length > 0
    np.testing.assert_allclose(
        vectors[nonzero] / shown[nonzero, None], m[nonzero] / length[nonzero, None], atol=1e-6
    )
    # ... centred on its segment of the straight beam (x from the clamp, mm).
    centres = np.array(mag["Arrows3D:origins"][0]) + 0.5 * vectors
    edges = np.cumsum((0, *task.space.segments)) * task.length / task.structure.n_elements
    np.testing.assert_allclose(centres[:, 0] * MM, 0.5 * (edges[1:] + edges[:-1]), atol=1e-9)
    np.testing.assert_allclose(centres[:, 1:], 0.0, atol=1e-6)
    fields = scalars(got["/env/action/field"]).reshape(7, task.n_steps, 3)
    np.testing.assert_allclose(fields[0] * 1e-3, infos[0]["fields"], rtol=1e-12, atol=1e-15)


def test_episodes_after_close_warn_and_are_not_counted(tmp_path):
    env = RecordRerun(make(), tmp_path / "one.rrd")
    play(env, 1)
    env.close()
    with pytest.warns(UserWarning, match="episodes after close"):
        play(env, 2)
    assert env.n_recorded == 1 and env.episode_id == 3


def test_same_results_with_and_without_the_wrapper(tmp_path):
    bare = play(make(), 4, seed=5)
    wrapped = play(RecordRerun(make(), tmp_path / "w.rrd"), 4, seed=5)
    for a, b in zip(bare[0], wrapped[0], strict=True):
        np.testing.assert_array_equal(a, b)
    assert bare[1] == wrapped[1]
    for a, b in zip(bare[2], wrapped[2], strict=True):
        assert a.keys() == b.keys()
        np.testing.assert_array_equal(a["nodes"], b["nodes"])

    def vector_run(wrap):
        venv = gym.make_vec("HardMagBeam-v0", 3, random_targets=True)
        venv = RecordRerunVector(venv, tmp_path / "v.rrd") if wrap else venv
        obs, _ = venv.reset(seed=2)
        rng = np.random.default_rng(1)
        out = [obs]
        for _ in range(2):
            obs, rewards, *_, infos = venv.step(rng.uniform(-1, 1, venv.action_space.shape))
            out += [obs, rewards, infos["final_obs"][0]]
            assert "path" not in infos["final_info"]
        venv.close()
        return out

    for a, b in zip(vector_run(False), vector_run(True), strict=True):
        np.testing.assert_array_equal(a, b)


def test_only_logged_episodes_ask_for_the_path(tmp_path, monkeypatch):
    from hmenv.tasks import Task

    calls = []
    solve = Task.solve
    monkeypatch.setattr(Task, "solve", lambda *a, **k: calls.append(1) or solve(*a, **k))
    env = RecordRerun(make(), tmp_path / "e.rrd", every=3)
    play(env, 7)
    env.close()
    assert len(calls) == 3 and env.n_recorded == 3 and env.episode_id == 7
    assert episodes(read(tmp_path / "e.rrd")["/env/beam"]) == [0, 3, 6]


def check_vector(path, n_envs, n_episodes):
    got = read(path)
    for i in range(n_envs):
        for name in ("beam", "target", "reward", "flags/converged"):
            assert episodes(got[f"/env/{i}/{name}"]) == list(range(n_episodes)), (i, name)
    assert not any(k.startswith(f"/env/{n_envs}") for k in got)
    return got


def test_native_vector_env_21_episodes(tmp_path):
    venv = RecordRerunVector(gym.make_vec("HardMagBeam-v0", 3), tmp_path / "n.rrd")
    venv.reset(seed=0)
    rewards = []
    for _ in range(7):
        rewards.append(venv.step(venv.action_space.sample())[1])
    venv.close()
    assert venv.n_recorded == 21
    got = check_vector(tmp_path / "n.rrd", 3, 7)
    assert view_origins(tmp_path / "n.rrd") == sorted(
        (kind, f"env/{i}") for i in range(3) for kind in ("3D", "TimeSeries")
    )
    for i in range(3):
        np.testing.assert_array_equal(
            scalars(got[f"/env/{i}/reward"]).ravel(), np.array(rewards)[:, i]
        )


@pytest.mark.parametrize(
    "mode, autoreset",
    [("sync", gym.vector.AutoresetMode.NEXT_STEP), ("async", gym.vector.AutoresetMode.SAME_STEP)],
)
def test_sync_and_async_vector_envs(tmp_path, mode, autoreset):
    venv = gym.make_vec(
        "HardMagBeam-v0",
        3,
        vectorization_mode=mode,
        vector_kwargs={"autoreset_mode": autoreset},
    )
    venv = RecordRerunVector(venv, tmp_path / f"{mode}.rrd", every=2)
    venv.reset(seed=0)
    steps = 7 if autoreset == gym.vector.AutoresetMode.SAME_STEP else 13  # every other resets
    for _ in range(steps):
        venv.step(venv.action_space.sample())
    venv.close()
    assert list(venv.episode_id) == [7, 7, 7] and venv.n_recorded == 12
    got = read(tmp_path / f"{mode}.rrd")
    for i in range(3):
        assert episodes(got[f"/env/{i}/beam"]) == [0, 2, 4, 6]


def test_caller_recording_and_left_plane_flag(tmp_path):
    rec = rerun_log.open_recording(tmp_path / "c.rrd")
    env = RecordRerun(make(), recording=rec, prefix="mine")
    _, rewards, _ = play(env, 1)
    env.close()  # flushes, leaves the caller's stream open
    base = make().unwrapped
    base.record_path = True
    base.reset(seed=3)
    _, reward, _, _, info = base.step(np.zeros(base.task.dimension, np.float32))
    info["left_plane"] = np.array([False, True])
    rerun_log.log_env_episode(rec, base.task, info, reward, 0, "other")
    rerun_log.close_recording(rec)
    got = read(tmp_path / "c.rrd")
    assert episodes(got["/mine/beam"]) == [0]
    np.testing.assert_array_equal(scalars(got["/other/flags/left_plane"]).ravel(), [0, 1])
    assert got["/other/flags/left_plane"]["columns"]["field_step"] == [0, 1]


KILLED = """
import sys, time, numpy as np, gymnasium as gym, hmenv
from hmenv.envs import RecordRerun
env = RecordRerun(gym.make("HardMagBeam-v0"), sys.argv[1])
for k in range(3):
    env.reset(seed=k)
    env.step(np.zeros(env.action_space.shape, np.float32))
print("3 episodes", flush=True)
time.sleep(120)
"""


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # killed before close() wrote it
@pytest.mark.slow
def test_a_killed_process_leaves_its_finished_episodes(tmp_path):
    path = tmp_path / "killed.rrd"
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED, str(path)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout.readline().strip() == "3 episodes"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    got = read(path)
    assert episodes(got["/env/beam"]) == [0, 1, 2]
    assert episodes(got["/env/reward"]) == [0, 1, 2]


def test_bad_arguments(tmp_path):
    for every in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="every"):
            RecordRerun(make(), tmp_path / "x.rrd", every=every)
    (tmp_path / "file").write_text("")
    for bad in (tmp_path / "file" / "x.rrd", tmp_path):
        with pytest.raises(OSError, match=re.escape(str(bad))):
            RecordRerun(make(), bad)
    with pytest.raises(ValueError, match="env"):
        RecordRerun(gym.make("CartPole-v1"), tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="env"):
        RecordRerunVector(gym.make_vec("CartPole-v1", 2), tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="env"):
        RecordRerunVector(make(), tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="path, recording"):
        RecordRerun(make())
    with pytest.raises(ValueError, match="recording"):
        RecordRerun(make(), recording="x.rrd")


@pytest.mark.slow
def test_sb3_vec_env(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    rec = rerun_log.open_recording(tmp_path / "ppo.rrd")
    venv = DummyVecEnv(
        [
            lambda i=i: RecordRerun(gym.make("HardMagBeam-v0"), recording=rec, prefix=f"env/{i}")
            for i in range(2)
        ]
    )
    sb3.PPO("MlpPolicy", venv, n_steps=4, batch_size=8, n_epochs=1, seed=0).learn(8)
    venv.close()
    rerun_log.close_recording(rec)
    check_vector(tmp_path / "ppo.rrd", 2, 4)
