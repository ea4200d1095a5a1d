"""Cold numba compile time, per kernel group and in all, each in a fresh process and cache.

    python experiments/bench_compile.py [--groups static,batch,...,all,quickstart] [--json FILE]

Each kernel group of ``hmenv.physics.compilecache.KERNEL_GROUPS`` runs its warm-up solve
(``hmenv.physics.warmup.RUNS``) alone in a fresh ``python -c`` with an empty
``NUMBA_CACHE_DIR``, so it pays the whole compile of what it calls, as a fresh installation does.
``all`` compiles every group in one process, one after the other (shared callees compile
once), and prints each group's share; ``lanes`` compiles every group as ``hmenv compile`` does
on two cores (:func:`hmenv.physics.warmup.compile_groups`: two processes, the static solver's
continuation in one and the assembly it links in beside it) and prints each group's time in
its lane: the figures ``KernelGroup.cold_seconds`` records. ``quickstart`` times the README's
Quick start command, cold. Columns: wall s, numba compilations (of this process; -1 where not
counted), and functions compiled for more than one signature.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hmenv.physics.compilecache import KERNEL_GROUPS  # noqa: E402

#: The README's Quick start, with ``--out`` appended.
QUICKSTART = [
    "design", "swimmer-parabola", "--agent", "inverse", "--budget", "500", "--seed", "0",
]  # fmt: skip

_PROBE = """
import collections, json, time
t0 = time.perf_counter()
from numba.core import event
from hmenv.physics.warmup import RUNS
shares = {}
with event.install_recorder("numba:compile") as rec:
    for name in NAMES:
        t = time.perf_counter()
        RUNS[name]()
        shares[name] = time.perf_counter() - t
counts = collections.Counter(
    getattr(e.data.get("dispatcher"), "py_func", None)
    for _, e in rec.buffer if e.is_start and isinstance(e.data, dict)
)
print(json.dumps({"wall": time.perf_counter() - t0, "shares": shares,
                  "compilations": sum(counts.values()),
                  "multi": sum(1 for n in counts.values() if n > 1)}))
"""


_LANES = """
import json, time
t0 = time.perf_counter()
from hmenv.physics.compilecache import KERNEL_GROUPS
from hmenv.physics.warmup import compile_groups
shares = {}
def progress(i, n, group, seconds):
    if seconds is not None:
        shares[group.name] = seconds
compile_groups(list(KERNEL_GROUPS), progress, jobs=2)
print(json.dumps({"wall": time.perf_counter() - t0, "shares": shares, "compilations": -1,
                  "multi": -1}))
"""


def _fresh_env(cache: str) -> dict[str, str]:
    return {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}


def run_groups(names: list[str] | None) -> dict:
    """Compile ``names`` in order in one fresh process with an empty cache (None: every group
    in two processes, :data:`_LANES`): its JSON line."""
    code = _LANES if names is None else _PROBE.replace("NAMES", repr(names))
    with tempfile.TemporaryDirectory() as cache:
        done = subprocess.run(
            [sys.executable, "-c", code], env=_fresh_env(cache), cwd=ROOT,
            capture_output=True, text=True,
        )  # fmt: skip
    if done.returncode:
        raise RuntimeError(done.stderr)
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_quickstart() -> dict:
    """The README's Quick start, cold: wall s of the whole command."""
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "hmenv", *QUICKSTART, "--out", out]
        t0 = time.perf_counter()
        done = subprocess.run(command, env=_fresh_env(cache), cwd=ROOT, capture_output=True)
        wall = time.perf_counter() - t0
    if done.returncode:
        raise RuntimeError(done.stderr.decode())
    return {"wall": wall, "compilations": -1, "multi": -1}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    names = [*KERNEL_GROUPS, "all", "lanes", "quickstart"]
    parser.add_argument("--groups", default=",".join(names), help="of " + ", ".join(names))
    parser.add_argument("--json", type=Path, help="also write the table here")
    args = parser.parse_args()
    rows = {}
    print(f"{'group':12s} {'cold s':>8s} {'compilations':>13s} {'multi-signature':>16s}")
    for name in args.groups.split(","):
        if name == "quickstart":
            row = run_quickstart()
        elif name == "lanes":
            row = run_groups(None)
        else:
            row = run_groups(list(KERNEL_GROUPS) if name == "all" else [name])
        rows[name] = row
        print(
            f"{name:12s} {row['wall']:8.1f} {row['compilations']:13d} {row['multi']:16d}",
            flush=True,
        )
        if name in ("all", "lanes"):
            for group, seconds in row["shares"].items():
                print(f"  then {group:8s} {seconds:6.1f}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
