"""Sweep records are untrusted input: the store and ``hmenv report`` check each line against the
record schema, quarantine what fails (counted by reason, not listed by line), and never let a
foreign line stop a resume or a report."""

from __future__ import annotations

import json
import logging

import pytest
from helpers import record

from hmenv.benchmark import RunStore, Settings
from hmenv.benchmark.report import load_records
from hmenv.benchmark.store import REJECTED_NAME, read_records

FOREIGN = {
    "no class": {k: v for k, v in record(seed=1).items() if k != "class"},
    "unknown agent": record(seed=2, agent="gpt"),
    "seed a string": record(seed="3"),
    "seed a bool": record(seed=True),
    "NaN error": record(seed=4, best_error=float("nan")),
    "negative error": record(seed=5, best_error=-0.1),
    "empty trace": record(seed=6, trace={"solves": [], "best_error": []}),
    "trace out of order": record(seed=7, trace={"solves": [4, 1], "best_error": [0.2, 0.05]}),
    "more solves than the budget": record(seed=8, n_evaluations=11),
    "hyperparameters a list": record(seed=9, hyperparameters=[]),
}


def write_lines(path, lines):
    path.write_text("".join(line + "\n" for line in lines), encoding="utf-8")


@pytest.mark.parametrize("case", FOREIGN)
def test_a_foreign_record_is_refused(tmp_path, case):
    path = tmp_path / "runs.jsonl"
    write_lines(path, [json.dumps(record()), json.dumps(FOREIGN[case])])
    records, rejected = read_records(path)
    assert len(records) == 1 and len(rejected) == 1, rejected


def test_deep_nesting_and_huge_integers_never_block_a_resume(tmp_path, caplog):
    path = tmp_path / "runs.jsonl"
    deep = "[" * 100_000 + "]" * 100_000
    huge = json.dumps(record(seed=1)).replace('"seed": 1', '"seed": ' + "9" * 5000)
    write_lines(path, [json.dumps(record()), deep, huge])
    with caplog.at_level(logging.WARNING):
        store = RunStore(path)
    assert len(store.records) == 1
    assert path.read_text().count("\n") == 1  # the store keeps whole records only
    (message,) = [r.getMessage() for r in caplog.records if REJECTED_NAME in r.getMessage()]
    assert "2 line(s) that are not whole records" in message and "nested deeper" in message
    assert "lines 2" not in message  # counted by reason, not listed by line number


def test_the_quarantine_file_stays_near_the_size_of_what_it_holds(tmp_path):
    path = tmp_path / "runs.jsonl"
    foreign = ["é" * 200 + f" {k}" for k in range(2000)]  # non-ASCII, each undecodable
    write_lines(path, [json.dumps(record()), *foreign])
    RunStore(path)
    size_in = sum(len(line.encode()) + 1 for line in foreign)
    assert (tmp_path / REJECTED_NAME).stat().st_size < 1.5 * size_in


def test_a_folder_of_foreign_lines_is_refused_not_rewritten(tmp_path):
    path = tmp_path / "runs.jsonl"
    write_lines(path, ["not json", json.dumps({"hello": 1})])
    before = path.read_bytes()
    with pytest.raises(ValueError, match="holds no record of a sweep"):
        RunStore(path)
    assert path.read_bytes() == before and not (tmp_path / REJECTED_NAME).exists()


def test_report_skips_foreign_records_and_counts_them(tmp_path, caplog):
    path = tmp_path / "runs.jsonl"
    write_lines(path, [json.dumps(record()), *(json.dumps(r) for r in FOREIGN.values())])
    with caplog.at_level(logging.WARNING):
        records = load_records(tmp_path)
    assert [r["seed"] for r in records] == [0]
    assert any(f"skipped {len(FOREIGN)} line(s)" in r.getMessage() for r in caplog.records)


def test_duplicate_jobs_run_once():
    settings = Settings(
        agents=["random", "random"], tasks=["table3", "table3"], seeds=[0, 0, 1], budget=5
    )
    assert [(j.agent, j.task, j.seed) for j in settings.jobs()] == [
        ("random", "table3", 0),
        ("random", "table3", 1),
    ]
