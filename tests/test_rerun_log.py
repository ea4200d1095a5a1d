"""Rerun recordings: entity paths, timelines and row counts read back from the .rrd files."""

from __future__ import annotations

import logging
import socket

import numpy as np
import pytest
from rerun.chunk import RrdReader

import hmenv
from hmenv import rerun_log
from hmenv.targets import MM


def read(path) -> dict:
    """entity path -> {"rows": temporal rows, "static": static rows, "timelines": set, "data":
    list of record batches of the temporal chunks}."""
    out = {}
    for chunk in RrdReader(path).stream():
        entry = out.setdefault(
            chunk.entity_path, {"rows": 0, "static": 0, "timelines": set(), "data": []}
        )
        if chunk.is_static:
            entry["static"] += chunk.num_rows
        else:
            entry["rows"] += chunk.num_rows
            entry["timelines"] |= set(chunk.timeline_names) - {"log_time"}
            entry["data"].append(chunk.to_record_batch())
    return out


def column(entry, name) -> list:
    """All rows of one column of an entity's temporal chunks, in chunk order."""
    values = []
    for batch in entry["data"]:
        values += batch.column(batch.schema.names.index(name)).to_pylist()
    return values


def view_classes(path) -> list:
    """The view kinds of the recording's default blueprint."""
    reader = RrdReader(path)
    kinds = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kinds += batch.column("ViewBlueprint:class_identifier").to_pylist()[0]
    return sorted(kinds)


@pytest.fixture(scope="module")
def swimmer():
    task = hmenv.tasks.make("swimmer-parabola")
    x = np.random.default_rng(3).uniform(-1, 1, task.dimension)
    design = task.space.decode(x)
    return task, design


def test_morph_rows_timelines_and_units(tmp_path, swimmer):
    task, design = swimmer
    result = hmenv.simulate(task.structure, design)
    n = result.path.n_frames
    rec = rerun_log.open_recording(tmp_path / "m.rrd")
    assert rerun_log.log_morph(rec, task.structure, design, result, task.targets) == n
    rerun_log.close_recording(rec)
    got = read(tmp_path / "m.rrd")
    for name in ("beam", "magnetization", "field", "load", "error"):
        assert got[f"/morph/{name}"]["rows"] == n, name
        assert got[f"/morph/{name}"]["timelines"] == {"frame", "step"}, name
    assert got["/morph/target"]["rows"] == task.n_steps
    assert view_classes(tmp_path / "m.rrd") == ["3D", "TimeSeries"]

    beam = got["/morph/beam"]
    strips = column(beam, "LineStrips3D:strips")
    frames = column(beam, "frame")
    last = np.array(strips[frames.index(n - 1)][0])
    np.testing.assert_allclose(last, result.path.nodes[-1] / MM, rtol=1e-6, atol=1e-4)  # mm
    errors = np.array(column(got["/morph/error"], "Scalars:scalars")).ravel()
    want = hmenv.relative_error(result.nodes[-1], task.targets[-1])
    assert errors[column(got["/morph/error"], "frame").index(n - 1)] == pytest.approx(want)

    # Arrows: at load 0 the beam is straight, so R = I and each arrow is M itself, scaled so
    # the largest |M| spans ARROW_ELEMENTS element lengths.
    mag = got["/morph/magnetization"]
    assert result.path.load[0] == 0.0
    vectors = np.array(column(mag, "Arrows3D:vectors")[column(mag, "frame").index(0)])
    m = design.magnetization
    scale = rerun_log.ARROW_ELEMENTS * (task.length / task.structure.n_elements) / MM
    np.testing.assert_allclose(
        vectors, m / np.linalg.norm(m, axis=1).max() * scale, rtol=1e-5, atol=1e-6
    )


def test_morph_explicit_has_sim_time(tmp_path, swimmer):
    task, design = swimmer
    result = hmenv.simulate(
        task.structure, design, solver="explicit",
        options=hmenv.physics.ExplicitOptions(duration=0.05),
    )  # fmt: skip
    rec = rerun_log.open_recording(tmp_path / "e.rrd")
    rerun_log.log_morph(rec, task.structure, design, result, prefix="replay")
    rerun_log.close_recording(rec)
    got = read(tmp_path / "e.rrd")
    assert got["/replay/beam"]["rows"] == result.path.n_frames
    assert got["/replay/beam"]["timelines"] == {"frame", "step", "sim_time"}
    assert "/replay/target" not in got and "/replay/error" not in got  # no targets given


def test_morph_needs_a_path(tmp_path, swimmer):
    task, design = swimmer
    result = hmenv.simulate(task.structure, design, record_path=False)
    rec = rerun_log.open_recording(tmp_path / "p.rrd")
    with pytest.raises(ValueError, match="result"):
        rerun_log.log_morph(rec, task.structure, design, result)
    rerun_log.close_recording(rec)


def fake_search(recorder, task, generations, size, seed=0):
    """A search loop that calls ``recorder`` like agents do; returns the improving generations."""
    rng = np.random.default_rng(seed)
    best, improved = np.inf, []
    for g in range(generations):
        X = rng.uniform(-1, 1, (size, task.dimension))
        errors = task.evaluate(X)
        if errors.min() < best:
            best = errors.min()
            improved.append(g)
        recorder(g, X, errors, None)
    recorder.close()
    return improved


def test_search_rows_per_generation(tmp_path, swimmer):
    task, _ = swimmer
    rec = rerun_log.open_recording(tmp_path / "s.rrd")
    recorder = rerun_log.SearchRecorder(rec, task, max_overhead=None)
    improved = fake_search(recorder, task, generations=6, size=5)
    rerun_log.close_recording(rec)
    got = read(tmp_path / "s.rrd")
    for name in ("best_error", "mean_error", "population"):
        assert got[f"/search/{name}"]["rows"] == 6, name
        assert got[f"/search/{name}"]["timelines"] == {"generation", "evaluations"}
    assert column(got["/search/best_error"], "evaluations") == [5, 10, 15, 20, 25, 30]
    population = column(got["/search/population"], "Scalars:scalars")
    assert [len(p) for p in population] == [5] * 6
    best = np.array(column(got["/search/best_error"], "Scalars:scalars")).ravel()
    assert np.all(np.diff(best) <= 0) and best[-1] == pytest.approx(recorder.best_error)
    # Every improvement's morph, one after another on the best_frame timeline.
    morph = got["/search/best/beam"]
    assert morph["timelines"] == {"best_frame", "step", "generation", "evaluations"}
    assert sorted(set(column(morph, "generation"))) == improved
    assert sorted(column(morph, "best_frame")) == list(range(morph["rows"]))


def test_search_options(tmp_path, swimmer):
    task, _ = swimmer
    rec = rerun_log.open_recording(tmp_path / "o.rrd")
    recorder = rerun_log.SearchRecorder(
        rec, task, every=2, log_population=False, max_overhead=1e-12
    )
    improved = fake_search(recorder, task, generations=5, size=4)
    rerun_log.close_recording(rec)
    got = read(tmp_path / "o.rrd")
    assert got["/search/best_error"]["rows"] == 3  # generations 0, 2, 4
    assert got["/search/population"]["rows"] == 0  # its style only
    # Over the overhead cap, only the last best is logged, by close().
    assert set(column(got["/search/best/beam"], "generation")) == {improved[-1]}


def test_search_logs_every_evaluation_on_request(tmp_path, swimmer):
    task, _ = swimmer
    rec = rerun_log.open_recording(tmp_path / "a.rrd")
    recorder = rerun_log.SearchRecorder(rec, task, log_best_morph=False, log_evaluations=True)
    fake_search(recorder, task, generations=2, size=3)
    rerun_log.close_recording(rec)
    got = read(tmp_path / "a.rrd")
    assert "/search/best/beam" not in got
    evaluations = got["/search/evaluations/beam"]
    assert sorted(set(column(evaluations, "evaluation"))) == list(range(6))


def test_search_with_a_real_agent(tmp_path, swimmer):
    agents = pytest.importorskip("hmenv.agents")
    task, _ = swimmer
    rec = rerun_log.open_recording(tmp_path / "r.rrd")
    recorder = rerun_log.SearchRecorder(rec, task)
    run = agents.make("random").run(task, budget=30, seed=0, callback=recorder)
    recorder.close()
    rerun_log.close_recording(rec)
    got = read(tmp_path / "r.rrd")
    assert got["/search/best_error"]["rows"] == len(run.history.n_evaluations)
    assert recorder.best_error == run.best_error
    np.testing.assert_array_equal(recorder.best_x, run.best_x)


def test_log_search_and_episodes(tmp_path):
    rec = rerun_log.open_recording(tmp_path / "l.rrd")
    for g in range(3):
        rerun_log.log_search(rec, g, [0.3, 0.2 - 0.01 * g], 0.2 - 0.01 * g, 0.25, 2 * (g + 1))
    rerun_log.log_episode(rec, 0, 0.5)
    rerun_log.log_episode(rec, [1, 2, 3], [0.4, 0.3, 0.2])
    with pytest.raises(ValueError, match="error"):
        rerun_log.log_episode(rec, [4, 5], [0.1])
    rerun_log.close_recording(rec)
    got = read(tmp_path / "l.rrd")
    assert got["/search/best_error"]["rows"] == 3
    assert got["/rl/episode_error"]["rows"] == 4
    assert got["/rl/episode_error"]["timelines"] == {"episode"}


def test_live_viewers_never_fail_headless(tmp_path, monkeypatch, caplog):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(rerun_log.sys, "platform", "linux")
    with caplog.at_level(logging.INFO, logger="hmenv"):
        rec = rerun_log.open_recording(tmp_path / "spawn.rrd", spawn=True)
        rerun_log.log_episode(rec, 0, 0.5)
        rerun_log.close_recording(rec)
        with socket.socket() as s:  # a free port for the server
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        rec = rerun_log.open_recording(tmp_path / "serve.rrd", serve=True, port=port)
        rerun_log.log_episode(rec, 0, 0.5)
        rerun_log.close_recording(rec)
    assert "no display" in caplog.text
    assert f":{port}" in caplog.text
    for name in ("spawn.rrd", "serve.rrd"):
        assert read(tmp_path / name)["/rl/episode_error"]["rows"] == 1
    with pytest.raises(ValueError, match="spawn"):
        rerun_log.open_recording(tmp_path / "both.rrd", spawn=True, serve=True)
