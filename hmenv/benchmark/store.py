"""The sweep's store of finished runs (``runs.jsonl``).

``runs.jsonl`` holds one JSON record per line, appended and fsynced one run at a time. Opening
it for a sweep (:class:`RunStore`) moves every line that is not a whole record into
``runs.rejected.jsonl`` beside it, with one warning counting them by reason, and rewrites
``runs.jsonl`` without them: a line that does not decode (a write cut off by a kill, with or
without its newline, anywhere in the file; nesting deeper than :data:`MAX_DEPTH`; an integer
too long to read), a record missing one of :data:`REQUIRED_KEYS` or off the record schema
(:func:`_schema_problem`), or a second record of a run already there. Their runs are then
simply missing, so the sweep runs them again. A file with no whole record at all is refused.

:func:`hmenv.benchmark.run_sweep` holds the folder's :class:`hmenv.folderlock.FolderLock`.

A folder holds the runs of one suite at one version: :func:`check_suite` refuses records of
another (:func:`suite_digest`: a suite's version).
"""

from __future__ import annotations

import functools
import json
import logging
import math
import os
from collections.abc import Iterable
from pathlib import Path

from .. import atomic, suites

log = logging.getLogger(__name__)

#: The fields that identify a run (:func:`job_key`).
KEY_FIELDS = ("agent", "task", "seed", "budget", "hyperparameters")
#: Keys a record needs to be kept: its identity, its result and its best-so-far trace.
REQUIRED_KEYS = (*KEY_FIELDS, "best_error", "n_evaluations", "trace", "class")
REJECTED_NAME = "runs.rejected.jsonl"
#: Nesting a stored line may have (a record's own is 3 deep); deeper is refused unread.
MAX_DEPTH = 32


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


def _is_int(value, low: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


def _is_error(value) -> bool:
    """A finite, non-negative error (a bool is not one)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    return ok and math.isfinite(value) and value >= 0


def _schema_problem(record: dict) -> str | None:
    """Why a decoded record with every key is not one a sweep writes, or None.

    Checked: the identity's types (``agent`` a registered agent, ``task`` and ``class``
    strings, ``seed`` an int >= 0, ``budget`` >= 1, ``hyperparameters`` a dict), ``best_error``
    finite and >= 0, ``n_evaluations`` an int in [0, budget], and ``trace`` two lists of equal,
    non-zero length: ``solves`` ints in [1, n_evaluations], non-decreasing, and ``best_error``
    finite errors, non-increasing.
    """
    from hmenv import agents

    if not (isinstance(record["agent"], str) and record["agent"] in agents.names()):
        return f"agent: {record['agent']!r} is not a registered agent"
    for key in ("task", "class"):
        if not (isinstance(record[key], str) and record[key]):
            return f"{key}: expected a name, got {record[key]!r}"
    if not _is_int(record["seed"], 0) or not _is_int(record["budget"], 1):
        return "seed, budget: expected ints >= 0 and >= 1"
    if not isinstance(record["hyperparameters"], dict):
        return "hyperparameters: expected a JSON object"
    if not _is_error(record["best_error"]):
        return f"best_error: expected a finite error >= 0, got {record['best_error']!r}"
    n = record["n_evaluations"]
    if not (_is_int(n, 0) and n <= record["budget"]):
        return f"n_evaluations: expected an int in [0, budget], got {n!r}"
    trace = record["trace"]
    solves = trace.get("solves") if isinstance(trace, dict) else None
    errors = trace.get("best_error") if isinstance(trace, dict) else None
    if not (
        isinstance(solves, list) and isinstance(errors, list) and 0 < len(solves) == len(errors)
    ):
        return "trace: expected {solves, best_error}, two lists of equal, non-zero length"
    if not all(_is_int(k, 1) and k <= n for k in solves) or solves != sorted(solves):
        return "trace.solves: expected non-decreasing ints in [1, n_evaluations]"
    if not all(_is_error(e) for e in errors) or errors != sorted(errors, reverse=True):
        return "trace.best_error: expected non-increasing finite errors >= 0"
    return None


def _depth_exceeds(line: bytes, limit: int) -> bool:
    """Whether the brackets of a JSON line nest deeper than ``limit`` (strings skipped)."""
    if line.count(b"[") + line.count(b"{") <= limit:  # the common case, at C speed
        return False
    depth, in_string, escaped = 0, False, False
    for byte in line:
        if in_string:
            if escaped:
                escaped = False
            elif byte == 0x5C:  # backslash
                escaped = True
            elif byte == 0x22:  # quote
                in_string = False
        elif byte == 0x22:
            in_string = True
        elif byte in (0x5B, 0x7B):  # [ {
            depth += 1
            if depth > limit:
                return True
        elif byte in (0x5D, 0x7D):
            depth -= 1
    return False


def _problem(line: bytes, required) -> tuple[dict | None, str | None]:
    """(record, None) for a whole record (holding the keys ``required``, and of a sweep's
    schema where it holds all of :data:`REQUIRED_KEYS`), else (None, why)."""
    if _depth_exceeds(line, MAX_DEPTH):
        return None, f"nested deeper than {MAX_DEPTH}"
    try:
        record = json.loads(line)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # incl. a huge integer
        return None, f"undecodable: {type(exc).__name__}"
    if not isinstance(record, dict):
        return None, "not a JSON object"
    missing = [k for k in required if k not in record]
    if missing:
        return None, f"missing key(s) {missing}"
    if all(k in record for k in REQUIRED_KEYS):
        why = _schema_problem(record)
        if why is not None:
            return None, why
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


def count_reasons(rejected: list[dict]) -> str:
    """``N line(s) that are not whole records (k: reason; ...)``, the three commonest reasons."""
    counts: dict[str, int] = {}
    for r in rejected:
        kind = r["reason"].split(":")[0]
        counts[kind] = counts.get(kind, 0) + 1
    common = sorted(counts.items(), key=lambda kv: -kv[1])
    shown = "; ".join(f"{n}: {kind}" for kind, n in common[:3])
    more = f"; {len(common) - 3} more kinds" if len(common) > 3 else ""
    return f"{len(rejected)} line(s) that are not whole records ({shown}{more})"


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
        if rejected and not self.records:
            raise ValueError(
                f"{self.path}: holds no record of a sweep ({len(rejected)} foreign line(s)); "
                "use another --out"
            )
        if rejected:
            quarantine = self.path.with_name(REJECTED_NAME)
            with open(quarantine, "a", encoding="utf-8") as f:
                f.writelines(json.dumps(r, ensure_ascii=False) + "\n" for r in rejected)
            log.warning(
                "%s: %s moved to %s; their runs are redone",
                self.path, count_reasons(rejected), quarantine,
            )  # fmt: skip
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
