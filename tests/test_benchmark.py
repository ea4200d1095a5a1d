"""The benchmark sweep: resumable runs.jsonl, summary, figures, backends, paper table."""

from __future__ import annotations

import json
import sys

import pytest

from experiments import benchmark, paper_tables


def settings(out, **kwargs):
    base = {"agents": ["random", "ga"], "tasks": ["table3"], "seeds": [0, 1, 2], "budget": 12}
    return benchmark.Settings(out=str(out), **{**base, **kwargs})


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
        benchmark.run_sweep(s, on_record=kill_after_two)
    path = tmp_path / "sweep" / "runs.jsonl"
    assert len(lines(path)) == 2
    # A kill during a write leaves a partial line: it is dropped, that run redone.
    with open(path, "a") as f:
        f.write(json.dumps(lines(path)[-1])[:40])

    rerun = []
    records = benchmark.run_sweep(s, on_record=rerun.append)
    assert len(rerun) == 4  # only the missing runs ran
    expected = sorted((a, "table3", seed) for a in ("random", "ga") for seed in (0, 1, 2))
    assert runs(lines(path)) == runs(records) == expected

    # The same as a sweep that was never interrupted.
    fresh = benchmark.run_sweep(settings(tmp_path / "fresh"))
    assert [r["best_error"] for r in fresh] == [r["best_error"] for r in records]
    assert [r["best_x"] for r in fresh] == [r["best_x"] for r in records]


def test_outputs(tmp_path):
    s = settings(tmp_path, agents=["random", "pso"], seeds=[0, 1])
    records = benchmark.run_sweep(s)
    saved = json.loads((tmp_path / "settings.json").read_text())
    assert benchmark.Settings(**saved) == s
    summary = (tmp_path / "summary.md").read_text().splitlines()
    assert summary[0].startswith("| agent | task | runs | median error (%) | IQR (%)")
    assert len(summary) == 4 and summary[2].startswith("| random | table3 | 2 |")
    assert (tmp_path / "convergence_table3.png").stat().st_size > 1000
    r = records[0]
    assert r["n_evaluations"] == 12 and r["budget"] == 12 and r["settings"] == {"batch": 100}
    assert r["evaluations_to_1pct"] is None and r["best_error"] > 0.01
    assert len(r["history"]["best_error"]) == 1


def test_budget_defaults_to_each_tasks_and_keys_include_hyperparameters(tmp_path):
    s = settings(tmp_path, budget=None, hyperparameters={"ga": {"pm": 0.05}})
    jobs = s.jobs()
    assert {j.budget for j in jobs} == {5000}
    assert [j.hyperparameters for j in jobs] == [{}] * 3 + [{"pm": 0.05}] * 3
    assert len({j.key for j in jobs}) == 6


def test_process_pool_gives_the_same_results(tmp_path):
    serial = benchmark.run_sweep(settings(tmp_path / "one", agents=["pso"], seeds=[0, 1]))
    pool = benchmark.run_sweep(settings(tmp_path / "two", agents=["pso"], seeds=[0, 1], workers=2))
    for a, b in zip(serial, pool, strict=True):
        assert (a["seed"], a["best_error"], a["best_x"]) == (
            b["seed"],
            b["best_error"],
            b["best_x"],
        )


def test_ray_backend_without_ray_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'hmenv\[dist\]'"):
        benchmark.run_sweep(settings(tmp_path, backend="ray"))


def test_local_ray_with_two_cpus_gives_the_same_results(tmp_path):
    pytest.importorskip("ray")
    kwargs = {"agents": ["pso", "sa"], "seeds": [0, 1]}
    local = benchmark.run_sweep(settings(tmp_path / "local", **kwargs))
    ray = benchmark.run_sweep(settings(tmp_path / "ray", backend="ray", workers=2, **kwargs))
    assert len(ray) == 4
    for a, b in zip(local, ray, strict=True):
        assert (a["agent"], a["seed"], a["best_error"], a["best_x"], a["n_evaluations"]) == (
            b["agent"],
            b["seed"],
            b["best_error"],
            b["best_x"],
            b["n_evaluations"],
        )
        a["history"].pop("wall_time"), b["history"].pop("wall_time")
        assert a["history"] == b["history"]


def test_command_line(tmp_path, capsys):
    out = tmp_path / "cli"
    argv = ["--agents", "random", "--tasks", "table3", "--seeds", "5", "--budget", "3"]
    benchmark.main([*argv, "--out", str(out)])
    assert "| random | table3 | 1 |" in capsys.readouterr().out
    assert runs(lines(out / "runs.jsonl")) == [("random", "table3", 5)]
    s = benchmark.settings_from_args(["--hyperparameters", '{"pso": {"v_max": 0.2}}'])
    assert s.hyperparameters == {"pso": {"v_max": 0.2}} and s.budget is None


def test_paper_table_sits_beside_the_published_errors():
    def record(agent, task, error):
        return {"agent": agent, "task": task, "best_error": error}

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
