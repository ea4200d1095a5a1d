"""The benchmark sweep: resumable store (quarantine, lock), suites, reports, race, CLI errors."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from experiments import paper_tables
from hmenv import cli
from hmenv.benchmark import load_records, race, report, run_sweep
from hmenv.benchmark.runner import Settings
from hmenv.benchmark.store import REJECTED_NAME, RunStore
from hmenv.folderlock import LOCK_NAME, FolderLockedError

ROOT = Path(__file__).resolve().parents[1]
SUITE_TASKS = ["seg5-0", "steps2-1"]


def settings(out, **kwargs):
    base = {"agents": ["random", "ga"], "tasks": ["table3"], "seeds": [0, 1, 2], "budget": 12}
    return Settings(out=str(out), **{**base, **kwargs})


def suite_settings(out, **kwargs):
    base = {"agents": ["random", "cmaes"], "tasks": SUITE_TASKS, "seeds": [0, 1], "budget": 40}
    return Settings(out=str(out), suite="planted-v1", **{**base, **kwargs})


def lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def runs(records):
    return sorted((r["agent"], r["task"], r["seed"]) for r in records)


class Killed(Exception):
    pass


def test_killed_sweep_resumes_without_loss_or_duplicates(tmp_path):
    s = settings(tmp_path / "sweep")
    done = []

    def kill_after_two(record):
        done.append(record)
        if len(done) == 2:
            raise Killed

    with pytest.raises(Killed):
        run_sweep(s, on_record=kill_after_two)
    path = tmp_path / "sweep" / "runs.jsonl"
    assert len(lines(path)) == 2
    assert not (tmp_path / "sweep" / LOCK_NAME).exists()  # released on the way out
    rerun = []
    records = run_sweep(s, on_record=rerun.append)
    assert len(rerun) == 4  # only the missing runs ran
    expected = sorted((a, "table3", seed) for a in ("random", "ga") for seed in (0, 1, 2))
    assert runs(lines(path)) == runs(records) == expected
    fresh = run_sweep(settings(tmp_path / "fresh"))
    assert [r["best_x"] for r in fresh] == [r["best_x"] for r in records]


def _sweep_command(out):
    argv = ["--suite", "planted-v1", "--tasks", *SUITE_TASKS, "--agents", "random", "cmaes"]
    argv += ["--seeds", *map(str, range(6)), "--budget", "200", "--out", str(out)]
    return [sys.executable, "-m", "hmenv.cli", "benchmark", *argv]


@pytest.mark.slow
def test_a_sweep_killed_with_sigkill_resumes_to_the_same_report(tmp_path):
    out = tmp_path / "killed"
    path = out / "runs.jsonl"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        _sweep_command(out), cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 240
    while not (path.exists() and len(path.read_bytes().splitlines()) >= 5):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    assert (out / LOCK_NAME).exists()  # left behind by the kill: stale
    n_before = len(path.read_bytes().splitlines())
    assert 5 <= n_before < 24
    done = subprocess.run(_sweep_command(out), cwd=ROOT, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "stale lock" in done.stderr
    keys = [(r["agent"], r["task"], r["seed"]) for r in lines(path)]
    assert len(keys) == len(set(keys)) == 24  # none lost, none repeated
    # An uninterrupted sweep (in this process) gives the same report, file for file.
    argv = _sweep_command(tmp_path / "whole")[4:]
    assert cli.main(["benchmark", *argv]) == 0
    for name in ("killed", "whole"):
        assert cli.main(["report", str(tmp_path / name), "--out", str(tmp_path / f"r-{name}")]) == 0
    for file in ("report.md", "runs.csv", "ecdf.png", "ecdf_by_class.png"):
        a, b = (tmp_path / f"r-{n}" / file for n in ("killed", "whole"))
        assert a.read_bytes() == b.read_bytes(), file


def _children(pid):
    """PIDs of the live processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def _alive(pid):
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_pool_workers_end_when_the_sweep_is_killed(tmp_path):
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    argv = [*_sweep_command(out), "--workers", "2"]
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 240
    path = out / "runs.jsonl"
    while not (path.exists() and path.read_bytes().count(b"\n") >= 2):
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline")
               .read_bytes().decode(errors="replace")]  # fmt: skip
    assert len(workers) == 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 20
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    orphans = [w for w in workers if _alive(w)]
    for w in orphans:  # leave no orphan behind when the check fails
        os.kill(w, signal.SIGKILL)
    assert not orphans, "orphaned pool workers still run"


# --- P2: quarantine of broken lines ---------------------------------------------------------


def _broken(text, case):
    rows = text.splitlines()
    if case == "torn last line":
        return "\n".join(rows[:-1]) + "\n" + rows[-1][:40]
    if case == "torn last line with newline":
        return "\n".join(rows[:-1]) + "\n" + rows[-1][:40] + "\n"
    if case == "torn middle line":
        return "\n".join([rows[0], rows[1][:55], *rows[2:]]) + "\n"
    if case == "missing key":
        record = json.loads(rows[1])
        del record["trace"]
        return "\n".join([rows[0], json.dumps(record), *rows[2:]]) + "\n"
    if case == "not utf-8":
        return "\n".join([rows[0], "\udcff", *rows[2:]]) + "\n"
    assert case == "duplicate"
    return "\n".join([*rows, rows[0]]) + "\n"


@pytest.mark.parametrize(
    "case",
    ["torn last line", "torn last line with newline", "torn middle line", "missing key",
     "not utf-8", "duplicate"],
)  # fmt: skip
def test_broken_lines_are_quarantined_and_their_runs_redone(tmp_path, caplog, case):
    s = settings(tmp_path, agents=["random"], seeds=[0, 1, 2])
    first = run_sweep(s)
    path = tmp_path / "runs.jsonl"
    path.write_bytes(_broken(path.read_text(), case).encode("utf-8", "surrogateescape"))
    with caplog.at_level(logging.WARNING, logger="hmenv.benchmark.store"):
        redone = []
        again = run_sweep(s, on_record=redone.append)
    assert "moved to" in caplog.text and REJECTED_NAME in caplog.text
    quarantined = lines(tmp_path / REJECTED_NAME)
    assert len(quarantined) == 1 and quarantined[0]["reason"]
    assert len(redone) == (0 if case == "duplicate" else 1)
    assert runs(lines(path)) == runs(again) == runs(first)  # whole again, no duplicate
    assert [r["best_x"] for r in again] == [r["best_x"] for r in first]


def test_a_clean_store_is_left_as_it_is(tmp_path, caplog):
    run_sweep(settings(tmp_path, agents=["random"], seeds=[0]))
    before = (tmp_path / "runs.jsonl").read_bytes()
    with caplog.at_level(logging.WARNING):
        store = RunStore(tmp_path / "runs.jsonl")
    assert len(store.records) == 1 and not caplog.text
    assert (tmp_path / "runs.jsonl").read_bytes() == before
    assert not (tmp_path / REJECTED_NAME).exists()


# --- the lock -------------------------------------------------------------------------------


def test_a_second_sweep_on_a_folder_is_refused_while_the_first_lives(tmp_path, capsys):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / LOCK_NAME).write_text(f"{sleeper.pid}\n")
        with pytest.raises(
            FolderLockedError, match=f"{tmp_path}: another hmenv command \\(pid {sleeper.pid}"
        ):
            run_sweep(settings(tmp_path))
        argv = ["benchmark", "--agents", "random", "--seeds", "0", "--out", str(tmp_path)]
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"pid {sleeper.pid}" in err and str(tmp_path) in err
        assert not (tmp_path / "runs.jsonl").exists()  # nothing ran
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_stale_lock_is_taken_over_with_a_warning(tmp_path, caplog):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / LOCK_NAME).write_text(f"{dead.pid}\n")
    with caplog.at_level(logging.WARNING, logger="hmenv.folderlock"):
        records = run_sweep(settings(tmp_path, agents=["random"], seeds=[0]))
    assert len(records) == 1 and "stale lock" in caplog.text and str(dead.pid) in caplog.text
    assert not (tmp_path / LOCK_NAME).exists()


# --- suites in sweeps -----------------------------------------------------------------------


def test_suite_records_hold_the_suite_its_class_and_the_whole_trace(tmp_path):
    records = run_sweep(suite_settings(tmp_path, agents=["random"], seeds=[0]))
    assert [r["task"] for r in records] == SUITE_TASKS
    r = records[0]
    assert (r["suite"], r["class"], len(r["suite_digest"])) == ("planted-v1", "seg5", 16)
    trace = r["trace"]
    assert trace["solves"][0] == 1 and trace["best_error"][-1] == r["best_error"]
    assert np.all(np.diff(trace["solves"]) > 0) and np.all(np.diff(trace["best_error"]) < 0)
    # The trace is the running minimum of the errors, solve by solve: random search draws its
    # candidates in batches of 100 from one generator, so they can be drawn again here.
    from hmenv import suites

    task = suites.make("planted-v1").tasks["seg5-0"]
    X = np.random.default_rng(0).uniform(-1.0, 1.0, size=(100, task.dimension))[:40]
    running = np.minimum.accumulate(task.evaluate(X))
    improved = np.flatnonzero(np.diff(running, prepend=np.inf) < 0)
    assert trace["solves"] == (improved + 1).tolist()
    assert trace["best_error"] == running[improved].tolist()
    assert r["settings"] == {"batch": 100}


@pytest.mark.slow
def test_results_of_another_suite_version_are_refused(tmp_path, capsys):
    run_sweep(suite_settings(tmp_path, agents=["random"], seeds=[0]))
    path = tmp_path / "runs.jsonl"
    path.write_text(path.read_text().replace('"suite_digest": "', '"suite_digest": "0ld'))
    with pytest.raises(ValueError, match="version 0ld"):
        run_sweep(suite_settings(tmp_path, agents=["random"], seeds=[0]))
    with pytest.raises(ValueError, match="not of planted-v1"):
        load_records(tmp_path)
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "r")]) == 2
    assert "version 0ld" in capsys.readouterr().err
    run_sweep(suite_settings(tmp_path / "mixed", agents=["random"], seeds=[0]))
    with pytest.raises(ValueError, match="suite planted-v1 .* not of the paper tasks"):
        run_sweep(settings(tmp_path / "mixed", agents=["random"], seeds=[0]))


# --- reports --------------------------------------------------------------------------------


def _record(agent, task, seed, trace, n=100, suite="planted-v1", cls="c"):
    solves, best = zip(*trace, strict=True) if trace else ((), ())
    return {"agent": agent, "task": task, "seed": seed, "budget": n, "hyperparameters": {},
            "n_evaluations": n, "best_error": best[-1] if best else 1.0, "suite": suite,
            "class": cls, "trace": {"solves": list(solves), "best_error": list(best)}}  # fmt: skip


def test_ert_against_a_hand_computed_example():
    runs_ = [
        _record("a", "t1", 0, [(1, 0.5), (10, 0.08), (40, 0.02), (90, 0.009)]),
        _record("a", "t1", 1, [(1, 0.5), (30, 0.05)]),
        _record("a", "t2", 0, [(3, 0.2)], n=60),
    ]
    refs = report.references(runs_)
    assert refs == {"t1": 0.0, "t2": 0.0}
    # 10 %: runs reach it at 10 and 30 solves; the third spends all its 60. (10+30+60)/2.
    assert report.ert(runs_, 0.1, refs) == (50.0, 2)
    # 3 %: only the first, at 40; the others spend 100 and 60. (40+100+60)/1.
    assert report.ert(runs_, 0.03, refs) == (200.0, 1)
    assert report.ert(runs_, 0.01, refs) == (250.0, 1)  # 90 + 100 + 60
    assert report.ert(runs_, 0.001, refs) == (np.inf, 0)
    # Runtimes of the 3 runs x 5 targets: 10, 40, 90 | 30 | -, the rest missed.
    rts = report.runtimes(runs_, refs)
    assert sorted(rts[np.isfinite(rts)]) == [10, 30, 40, 90]
    assert report.ecdf(rts, np.array([9, 10, 50, 100])).tolist() == [0, 1 / 15, 3 / 15, 4 / 15]
    # Paper tasks: precisions from the best error found on the task (0.009 here).
    paper = [dict(r, suite=None) for r in runs_]
    assert report.references(paper) == {"t1": 0.009, "t2": 0.2}
    assert report.runtime(paper[1], 0.05, 0.009) == 30  # 0.05 <= 0.009 + 0.05
    assert report.runtime(paper[1], 0.03, 0.009) is None


def test_best_so_far_is_the_trace_as_a_step_function():
    run = _record("a", "t1", 0, [(3, 0.5), (10, 0.08), (40, 0.02)])
    x = np.array([1, 3, 9, 10, 39, 40, 100])
    np.testing.assert_array_equal(
        report.best_so_far(run, x), [np.inf, 0.5, 0.5, 0.08, 0.08, 0.02, 0.02]
    )


def test_fight_matrix_counts_tasks_by_median_error():
    recs = []
    for task, (a, b) in {"t1": (0.1, 0.2), "t2": (0.3, 0.2), "t3": (0.1, 0.1)}.items():
        for seed, noise in enumerate((0.0, 0.05, -0.05)):
            recs.append(_record("a", task, seed, [(5, a + noise)]))
            recs.append(_record("b", task, seed, [(5, b + 2 * noise)]))
    names, share = report.fight_matrix(recs)
    assert names == ["a", "b"]
    assert share[0, 1] == 0.5 and share[1, 0] == 0.5  # a wins t1, b wins t2, t3 is a tie
    assert np.isnan(share[0, 0])


@pytest.mark.slow  # every figure of a report
def test_report_outputs(tmp_path, capsys):
    run_sweep(suite_settings(tmp_path))
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "| class | agent | runs | ERT to 10 % |" in out and "| seg5 | random | 2 |" in out
    rows = (tmp_path / "r" / "runs.csv").read_text().splitlines()
    assert len(rows) == 1 + 8 and rows[1].startswith("planted-v1,seg5,seg5-0,cmaes,{},0,40,40,")
    for png in ("ecdf.png", "ecdf_by_class.png", "best_so_far.png"):
        assert (tmp_path / "r" / png).stat().st_size > 5000
    summary = (tmp_path / "summary.md").read_text().splitlines()
    assert summary[0].startswith("| agent | class | runs |") and len(summary) == 6


def test_race_recording(tmp_path):
    records = run_sweep(suite_settings(tmp_path, tasks=["seg5-0"]))
    path = race.record_race(records, "seg5-0", tmp_path / "race.rrd")
    entities, blueprints = {}, []
    reader = RrdReader(path)
    for chunk in reader.stream():
        if not chunk.is_static:
            assert "solves" in chunk.timeline_names
        entities[chunk.entity_path] = entities.get(chunk.entity_path, 0) + chunk.num_rows
    for store in reader.blueprints():  # the default one and the race's
        views = []
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            if "ViewBlueprint:class_identifier" in batch.schema.names:
                views += batch.column("ViewBlueprint:class_identifier").to_pylist()[0]
        blueprints.append(sorted(views))
    for r in records:
        prefix = f"/race/{r['agent']}/{r['seed']}"
        n = len(r["trace"]["solves"])  # one row per improvement: the run retraced its record
        assert entities[f"{prefix}/best_shape"] == entities[f"{prefix}/best_error"] == n
    assert entities["/race/random/target"] == entities["/race/cmaes/target"] == 1
    assert ["3D", "3D", "TimeSeries"] in blueprints  # one 3-D view per agent, one time series
    with pytest.raises(ValueError, match="race: no run of task 'seg10-0'"):
        race.record_race(records, "seg10-0", tmp_path / "none.rrd")


# --- settings, backends and the command line ------------------------------------------------


@pytest.mark.slow
def test_outputs_and_settings_file(tmp_path):
    s = settings(tmp_path, agents=["random", "pso"], seeds=[0, 1])
    records = run_sweep(s)
    assert Settings(**json.loads((tmp_path / "settings.json").read_text())) == s
    summary = (tmp_path / "summary.md").read_text().splitlines()
    assert summary[0].startswith("| agent | task | runs | median error (%) | IQR (%)")
    assert len(summary) == 4 and summary[2].startswith("| random | table3 | 2 |")
    assert (tmp_path / "convergence_table3.png").stat().st_size > 1000
    r = records[0]
    assert r["n_evaluations"] == 12 and r["budget"] == 12 and r["settings"] == {"batch": 100}
    assert r["evaluations_to_1pct"] is None and r["best_error"] > 0.01
    assert (r["suite"], r["suite_digest"], r["class"]) == (None, None, "table3")
    # Paper tasks are reported the same way, from the best error found on each task.
    files = report.write_report(records, tmp_path / "r")
    text = files["report"].read_text()
    assert text.startswith("# paper tasks: 4 runs") and "| table3 | pso | 2 |" in text
    winner = min(records, key=lambda x: x["best_error"])
    best, hit = winner["best_error"], winner["trace"]["solves"][-1]
    # The best run reaches every precision when it finds its best; it is the reference.
    assert f",{best!r},{best!r}," + ",".join([str(hit)] * 5) in files["runs"].read_text()


def test_budget_defaults_to_each_tasks_and_keys_include_hyperparameters(tmp_path):
    s = settings(tmp_path, budget=None, hyperparameters={"ga": {"pm": 0.05}})
    jobs = s.jobs()
    assert {j.budget for j in jobs} == {5000}
    assert [j.hyperparameters for j in jobs] == [{}] * 3 + [{"pm": 0.05}] * 3
    assert len({j.key for j in jobs}) == 6
    assert len(suite_settings(tmp_path, tasks=[]).jobs()) == 2 * 30 * 2  # the whole suite


@pytest.mark.slow
def test_process_pool_gives_the_same_results(tmp_path):
    serial = run_sweep(settings(tmp_path / "one", agents=["pso"], seeds=[0, 1]))
    pool = run_sweep(settings(tmp_path / "two", agents=["pso"], seeds=[0, 1], workers=2))
    for a, b in zip(serial, pool, strict=True):
        assert (a["seed"], a["best_x"], a["trace"]) == (b["seed"], b["best_x"], b["trace"])


@pytest.mark.slow
def test_local_ray_with_two_cpus_gives_the_same_results(tmp_path):
    pytest.importorskip("ray")
    kwargs = {"agents": ["pso", "sa"], "seeds": [0, 1]}
    local = run_sweep(suite_settings(tmp_path / "local", **kwargs))
    ray = run_sweep(suite_settings(tmp_path / "ray", backend="ray", workers=2, **kwargs))
    assert len(ray) == 8
    for a, b in zip(local, ray, strict=True):
        a.pop("wall_time"), b.pop("wall_time")
        a["history"].pop("wall_time"), b["history"].pop("wall_time")
        assert a == b


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seeds", "-1"], "argument --seeds: expected an int >= 0, got '-1'"),
        (["--budget", "0"], "argument --budget: expected an int >= 1, got '0'"),
        (["--workers", "0"], "argument --workers: expected an int >= 1, got '0'"),
        (["--hyperparameters", '{"random": {"bacth": 3}}'], "hyperparameters: random: "),
        (["--hyperparameters", '{"pso": {"v_max": 0.2}}'], "not among the sweep's agents"),
        (["--hyperparameters", "[1]"], "expected a JSON object"),
        (["--agents", "annealing"], "agents: unknown agent 'annealing'"),
        (["--suite", "planted-v0"], "suite: unknown suite 'planted-v0'"),
        (["--suite", "planted-v1", "--tasks", "table3"], "tasks: unknown task 'table3'"),
        (["--tasks", "table9"], "tasks: unknown task 'table9'"),
        (["--backend", "ray"], "backend: ray is not installed; pip install 'hmenv[dist]'"),
    ],
)
def test_command_line_mistakes_give_one_line_and_exit_2(
    tmp_path, capsys, monkeypatch, argv, message
):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    base = ["benchmark", "--agents", "random", "--out", str(tmp_path / "out")]
    assert cli.main([*base, *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hmenv: error: ") and message in err, err
    assert not (tmp_path / "out").exists()


def test_report_mistakes_exit_2(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["report", str(tmp_path)]) == 2
    assert "--out" in capsys.readouterr().err


def test_command_line(tmp_path, capsys):
    out = tmp_path / "cli"
    argv = ["--agents", "random", "--tasks", "table3", "--seeds", "5", "--budget", "3"]
    assert cli.main(["benchmark", *argv, "--out", str(out)]) == 0
    assert "| random | table3 | 1 |" in capsys.readouterr().out
    assert runs(lines(out / "runs.jsonl")) == [("random", "table3", 5)]
    s = cli.benchmark_settings(["--agents", "pso", "--hyperparameters", '{"pso": {"v_max": 0.2}}'])
    assert s.hyperparameters == {"pso": {"v_max": 0.2}} and s.budget is None
    assert s.tasks == ["table3"]
    for command in ("benchmark", "report"):
        with pytest.raises(SystemExit) as exc:
            cli.main([command, "--help"])
        assert exc.value.code == 0 and f"usage: hmenv {command}" in capsys.readouterr().out


def test_paper_table_sits_beside_the_published_errors():
    def record(agent, task, error):
        return {"agent": agent, "task": task, "best_error": error, "hyperparameters": {}}

    records = [record(a, "table3", e) for a, e in (("ga", 0.015), ("pso", 0.003), ("sa", 0.02))]
    records += [record("pso", "table3", 0.005)]
    table = paper_tables.comparison_markdown(records).splitlines()
    assert len(table) == 3  # header, rule, table3 only
    assert table[2] == (
        "| table3 | 1 | 1.50 | 1.80 | 0.40 | 0.40 | 2.00 | 1.78 | 0.40 (PSO) | 0.40 (PSO) |"
    )
    assert set(paper_tables.PUBLISHED) == {
        "table1", "table2", "table3", "swimmer-parabola", "swimmer-sine",
    }  # fmt: skip


def test_a_sweep_takes_the_tasks_physics_and_keeps_it_apart(tmp_path):
    from hmenv.benchmark import Settings, run_sweep

    common = dict(agents=["random"], tasks=["table3"], seeds=[0], budget=3, out=str(tmp_path))
    run_sweep(Settings(**common, symmetry="planar"))
    run_sweep(Settings(**common))  # the task's own physics: another run, not a resumed one
    records = [json.loads(line) for line in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert sorted(str(r["symmetry"]) for r in records) == ["None", "planar"]
    with pytest.raises(ValueError, match="symmetry"):
        Settings(**common, symmetry="flat")
