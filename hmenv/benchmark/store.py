"""The sweep's store of finished runs (``runs.jsonl``) and the lock that keeps one sweep per folder.

``runs.jsonl`` holds one JSON record per line, appended and fsynced one run at a time. Opening
it for a sweep (:class:`RunStore`) moves every line that is not a whole record into
``runs.rejected.jsonl`` beside it, with a warning, and rewrites ``runs.jsonl`` without them:
a line that does not decode (a write cut off by a kill, with or without its newline, anywhere
in the file), a record missing one of :data:`REQUIRED_KEYS`, or a second record of a run
already there. Their runs are then simply missing, so the sweep runs them again.

:class:`SweepLock` (``sweep.lock``, holding the owner's pid) refuses a second sweep on a folder
while the first one lives; a lock left by a dead process is taken over with a warning.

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

from .. import suites

log = logging.getLogger(__name__)

#: The fields that identify a run (:func:`job_key`).
KEY_FIELDS = ("agent", "task", "seed", "budget", "hyperparameters")
#: Keys a record needs to be kept: its identity, its result and its best-so-far trace.
REQUIRED_KEYS = (*KEY_FIELDS, "best_error", "n_evaluations", "trace")
REJECTED_NAME = "runs.rejected.jsonl"
LOCK_NAME = "sweep.lock"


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


def _write_durably(path: Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (a temporary file, fsynced, then renamed)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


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
            _write_durably(self.path, lines.encode())

    def append(self, record: dict) -> None:
        """Append one record (a line, flushed and fsynced)."""
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.records[record_key(record)] = record


class SweepLockedError(RuntimeError):
    """Another live process holds the folder's sweep lock."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


class SweepLock:
    """``<folder>/sweep.lock``, created exclusively with this process's pid; a context manager.

    Entering raises :class:`SweepLockedError` (naming the folder and the owner's pid) while
    another live process holds it; a lock whose pid is dead, or that names no pid, is stale
    and is taken over with a warning. Exiting removes it.
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME

    def __enter__(self) -> SweepLock:
        while True:
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self._clear_stale()
                continue
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n")
            return self

    def _clear_stale(self) -> None:
        try:
            text = self.path.read_text().strip()
        except FileNotFoundError:
            return  # released meanwhile
        pid = int(text) if text.isdigit() else None
        if pid is not None and pid != os.getpid() and _alive(pid):
            raise SweepLockedError(
                f"{self.folder}: another sweep (pid {pid}) is running on this folder "
                f"(lock {self.path}); wait for it, or use another --out"
            )
        log.warning("%s: taking over a stale lock (pid %s is not running)", self.path, text)
        self.path.unlink(missing_ok=True)

    def __exit__(self, *exc) -> None:
        self.path.unlink(missing_ok=True)
