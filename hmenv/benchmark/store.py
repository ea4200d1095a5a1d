"""The sweep's store of finished runs (``runs.jsonl``).

``runs.jsonl`` holds one JSON record per line, appended and fsynced one run at a time. Opening
it for a sweep (:class:`RunStore`) moves every line that is not a whole record into
``runs.rejected.jsonl`` beside it, with a warning, and rewrites ``runs.jsonl`` without them:
a line that does not decode (a write cut off by a kill, with or without its newline, anywhere
in the file), a record missing one of :data:`REQUIRED_KEYS`, or a second record of a run
already there. Their runs are then simply missing, so the sweep runs them again.

:func:`hmenv.benchmark.run_sweep` holds the folder's :class:`hmenv.folderlock.FolderLock`.

A folder holds the runs of one suite at one version: :func:`check_suite` refuses records of
another (:func:`suite_digest`: a suite's version).
"""

from __future__ import annotations

import functools
import json
import logging
import os
from collections.abc import Iterable
from pathlib import Path

from .. import atomic, suites

log = logging.getLogger(__name__)

#: The fields that identify a run (:func:`job_key`).
KEY_FIELDS = ("agent", "task", "seed", "budget", "hyperparameters")
#: Keys a record needs to be kept: its identity, its result and its best-so-far trace.
REQUIRED_KEYS = (*KEY_FIELDS, "best_error", "n_evaluations", "trace")
REJECTED_NAME = "runs.rejected.jsonl"


@functools.lru_cache(maxsize=4)
def load_suite(name: str) -> suites.Suite:
    """The suite ``name`` (:func:`hmenv.suites.make`), read once per process."""
    return suites.make(name)


def suite_digest(suite: str | None) -> str | None:
    """The version (digest) of ``suite``, None for the paper tasks."""
    return None if suite is None else load_suite(suite).digest


def check_suite(records: Iterable[dict], suite: str | None, where: object) -> None:
    """ValueError unless every record comes from ``suite`` at its current version."""
    want = (suite, suite_digest(suite))
    for r in records:
        got = (r.get("suite"), r.get("suite_digest"))
        if got != want:
            raise ValueError(
                f"{where}: holds results of suite {got[0] or 'none (paper tasks)'} "
                f"(version {got[1]}), not of {suite or 'the paper tasks'} (version {want[1]}); "
                "use another --out"
            )


def job_key(agent, task, seed, budget, hyperparameters, symmetry=None) -> str:
    """The identity of a run in runs.jsonl (``symmetry`` only where a sweep set one, so the
    keys of earlier records stay as they were)."""
    parts = [agent, task, seed, budget, hyperparameters]
    return json.dumps(parts if symmetry is None else [*parts, symmetry], sort_keys=True)


def record_key(record: dict) -> str:
    """:func:`job_key` of a stored record."""
    agent, task, seed, budget, hyperparameters = (record[k] for k in KEY_FIELDS)
    return job_key(agent, task, seed, budget, hyperparameters, record.get("symmetry"))


def _problem(line: bytes, required) -> tuple[dict | None, str | None]:
    """(record, None) for a whole record (holding the keys ``required``), else (None, why)."""
    try:
        record = json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"undecodable: {exc}"
    if not isinstance(record, dict):
        return None, "not a JSON object"
    missing = [k for k in required if k not in record]
    if missing:
        return None, f"missing key(s) {missing}"
    return record, None


def read_records(path, required=REQUIRED_KEYS) -> tuple[dict[str, dict], list[dict]]:
    """The whole records (holding the keys ``required``) of a runs.jsonl file by
    :func:`record_key`, and the rejected lines (dicts: ``line`` number from 1, ``text``,
    ``reason``). Reads only; a missing file is empty."""
    path = Path(path)
    records: dict[str, dict] = {}
    rejected: list[dict] = []
    if not path.exists():
        return records, rejected
    for number, line in enumerate(path.read_bytes().split(b"\n"), start=1):
        if not line.strip():
            continue
        record, reason = _problem(line, required)
        if record is not None and record_key(record) in records:
            record, reason = None, "a second record of the same run"
        if record is None:
            text = line.decode("utf-8", errors="replace")
            rejected.append({"line": number, "text": text, "reason": reason})
        else:
            records[record_key(record)] = record
    return records, rejected


class RunStore:
    """``runs.jsonl`` of a sweep: the records so far (by :func:`record_key`) and appends.

    Opening it quarantines the lines that are not whole records (module docstring), so the
    file is always a sequence of whole, distinct records ending in a newline. ``required``:
    the keys a whole record holds (other stores of the same layout, e.g. an experiment's
    rows, need only :data:`KEY_FIELDS`).
    """

    def __init__(self, path, required=REQUIRED_KEYS):
        self.path = Path(path)
        self.records, rejected = read_records(self.path, required)
        if rejected:
            quarantine = self.path.with_name(REJECTED_NAME)
            with open(quarantine, "a", encoding="utf-8") as f:
                f.writelines(json.dumps(r) + "\n" for r in rejected)
            log.warning(
                "%s: %d line(s) not a whole record (lines %s) moved to %s; their runs are redone",
                self.path,
                len(rejected),
                ", ".join(str(r["line"]) for r in rejected),
                quarantine,
            )
        if self.path.exists() and (rejected or not self.path.read_bytes().endswith(b"\n")):
            lines = "".join(json.dumps(r) + "\n" for r in self.records.values())
            atomic.write_text(self.path, lines)

    def append(self, record: dict) -> None:
        """Append one record (a line, flushed and fsynced)."""
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.records[record_key(record)] = record
