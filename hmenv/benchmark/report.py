"""Reports of a sweep's records, made offline: COCO-style ERT, runtime ECDFs, a fight matrix.

Runtime is counted in forward solves. A run reaches the precision ``t`` of a task when its best
error falls to ``reference + t``: ``reference`` is 0 on planted instances (the optimum is known)
and, on the paper's tasks, the best error any record of that task ever found. The precisions
are :data:`TARGETS` (10 % down to 0.1 %, errors being fractions).

- ERT (COCO's expected running time) of a set of runs and a precision: the solves spent by
  all the runs (up to the hit for the runs that reached it, the whole run for the others),
  divided by the number of runs that reached it; infinite if none did.
- The runtime ECDF of an agent: over every (run, precision) pair of its runs, the share whose
  runtime is at most x solves.
- The fight matrix: for agents A (row) and B (column), the share of tasks on which A's median
  final error over its seeds is below B's (a tie counts one half).
- Best error against solves per task (class): each agent's median over its runs.

:func:`write_report` writes every output; only the records are read, nothing is solved.
"""

from __future__ import annotations

import csv
import io
import json
import logging
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .. import atomic
from .store import check_suite, count_reasons, read_records

log = logging.getLogger(__name__)

#: Precisions of the ERT table and the ECDFs (fractions: 0.1 = 10 %).
TARGETS = (0.1, 0.03, 0.01, 0.003, 0.001)


def _pct(t: float) -> str:
    return f"{100 * t:g} %"


# --- reading and ordering -------------------------------------------------------------------


def load_records(path) -> list[dict]:
    """The whole records of a sweep (a folder holding runs.jsonl, or the file itself), in
    :func:`canonical_order`. Lines that are not whole records are skipped with a warning; a
    file mixing suites, or from a suite version other than the installed one, or with no
    record, raises ValueError."""
    path = Path(path)
    file = path / "runs.jsonl" if path.is_dir() else path
    if not file.exists():
        raise ValueError(f"results: {file} does not exist")
    records, rejected = read_records(file)
    if rejected:
        log.warning("%s: skipped %s", file, count_reasons(rejected))
    if not records:
        raise ValueError(f"results: {file} holds no whole record")
    first = next(iter(records.values()))
    check_suite(records.values(), first.get("suite"), file)
    return canonical_order(records.values())


def label(record: dict) -> str:
    """The agent's name, with its hyperparameters when it has any."""
    hp = record["hyperparameters"]
    return record["agent"] + (json.dumps(hp, sort_keys=True) if hp else "")


def _agent_rank(name: str) -> tuple:
    from hmenv import agents

    known = agents.names()
    return (known.index(name) if name in known else len(known), name)


def canonical_order(records: Iterable[dict]) -> list[dict]:
    """Records sorted by class (a suite's own order), task, agent (registry order), seed and
    hyperparameters: the same order whatever order the runs finished in."""
    records = list(records)
    suite = records[0].get("suite") if records else None
    if suite is not None:
        from .. import suites

        order = suites.make(suite).class_names()
    else:
        order = tuple(sorted({r["class"] for r in records}))

    def key(r):
        hp = json.dumps(r["hyperparameters"], sort_keys=True)
        return (order.index(r["class"]), r["task"], _agent_rank(r["agent"]), hp, r["seed"])

    return sorted(records, key=key)


def group(records: Iterable[dict], by=("agent", "class")) -> dict[tuple, list[dict]]:
    """Records by the values of the keys ``by`` (``"agent"`` stands for :func:`label`), in
    first-seen order."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        k = tuple(label(r) if b == "agent" else r[b] for b in by)
        groups.setdefault(k, []).append(r)
    return groups


def median_error(records: list[dict]) -> float:
    """Median best error over the records (a fraction)."""
    return float(np.median([r["best_error"] for r in records]))


# --- runtimes -------------------------------------------------------------------------------


def references(records: Iterable[dict]) -> dict[str, float]:
    """Per task, the error precisions are measured from: 0 on a suite's planted instances,
    else the lowest best error of the task's records."""
    refs: dict[str, float] = {}
    for r in records:
        best = 0.0 if r.get("suite") is not None else r["best_error"]
        refs[r["task"]] = min(refs.get(r["task"], np.inf), best)
    return refs


def runtime(record: dict, precision: float, reference: float = 0.0) -> int | None:
    """Solves until the run's best error first fell to ``reference + precision``, or None."""
    trace = record["trace"]
    for solves, error in zip(trace["solves"], trace["best_error"], strict=True):
        if error <= reference + precision:
            return int(solves)
    return None


def ert(records: list[dict], precision: float, refs: dict[str, float]) -> tuple[float, int]:
    """(ERT in solves, number of runs that reached the precision); ERT is inf if none did."""
    spent, hits = 0, 0
    for r in records:
        rt = runtime(r, precision, refs[r["task"]])
        spent += r["n_evaluations"] if rt is None else rt
        hits += rt is not None
    return (spent / hits if hits else np.inf), hits


def runtimes(records: list[dict], refs: dict[str, float], targets=TARGETS) -> np.ndarray:
    """(runs x targets,) runtimes in solves of every (run, precision) pair; inf where missed."""
    out = [runtime(r, t, refs[r["task"]]) for r in records for t in targets]
    return np.array([np.inf if v is None else v for v in out], float)


def ecdf(values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Share of ``values`` at most each of ``x``."""
    return np.searchsorted(np.sort(values), x, side="right") / len(values)


def fight_matrix(records: list[dict]) -> tuple[list[str], np.ndarray]:
    """Agent labels and the (A, B) matrix of :mod:`this module <.report>`'s docstring; the
    diagonal is NaN."""
    medians = {k: median_error(rs) for k, rs in group(records, ("agent", "task")).items()}
    names = list(dict.fromkeys(label(r) for r in records))
    task_names = list(dict.fromkeys(r["task"] for r in records))
    share = np.full((len(names), len(names)), np.nan)
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if i == j:
                continue
            both = [t for t in task_names if (a, t) in medians and (b, t) in medians]
            wins = [np.sign(medians[b, t] - medians[a, t]) for t in both]
            share[i, j] = (np.mean(wins) + 1) / 2 if wins else np.nan
    return names, share


# --- tables ---------------------------------------------------------------------------------


def ert_markdown(records: list[dict], refs: dict[str, float]) -> str:
    """ERT (solves) per agent and class for each precision, with the runs that reached it."""
    head = " | ".join(f"ERT to {_pct(t)}" for t in TARGETS)
    lines = [f"| class | agent | runs | {head} |", "|---|---|---|" + "---|" * len(TARGETS)]
    for (cls, agent), rs in group(records, ("class", "agent")).items():
        cells = []
        for t in TARGETS:
            value, hits = ert(rs, t, refs)
            cells.append(("∞" if np.isinf(value) else f"{value:.0f}") + f" ({hits})")
        lines.append(f"| {cls} | {agent} | {len(rs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def fight_markdown(records: list[dict]) -> str:
    names, share = fight_matrix(records)
    lines = ["| A beats B | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for a, row in zip(names, share, strict=True):
        cells = ["—" if np.isnan(v) else f"{v:.2f}" for v in row]
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def runs_csv(records: list[dict], refs: dict[str, float]) -> str:
    """One row per run: its identity, final error and the solves to each precision."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["suite", "class", "task", "agent", "hyperparameters", "seed", "budget",
         "n_evaluations", "best_error", "reference"]
        + [f"solves_to_{_pct(t)}" for t in TARGETS]
    )  # fmt: skip
    for r in records:
        ref = refs[r["task"]]
        hits = [runtime(r, t, ref) for t in TARGETS]
        w.writerow(
            [r.get("suite") or "", r["class"], r["task"], r["agent"],
             json.dumps(r["hyperparameters"], sort_keys=True), r["seed"], r["budget"],
             r["n_evaluations"], repr(r["best_error"]), repr(ref)]
            + ["" if h is None else h for h in hits]
        )  # fmt: skip
    return buf.getvalue()


def summary_markdown(records: list[dict]) -> str:
    """Per agent x task (a class for suites): the median and IQR of the best error (%), the
    median wall time (s) and the median solves to reach 1 % ("—" when half or more never
    did)."""
    what = "class" if records and records[0].get("suite") else "task"
    lines = [
        f"| agent | {what} | runs | median error (%) | IQR (%) | median wall time (s) "
        "| median solves to 1 % | reached 1 % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (agent, cls), rs in group(records).items():
        err = 100 * np.array([r["best_error"] for r in rs])
        q1, q3 = np.percentile(err, [25, 75])
        wall = np.median([r["wall_time"] for r in rs])
        hits = [r["evaluations_to_1pct"] for r in rs]
        to_1 = np.median([np.inf if h is None else h for h in hits])
        reached = sum(h is not None for h in hits)
        lines.append(
            f"| {agent} | {cls} | {len(rs)} | {np.median(err):.3f} | {q1:.3f}–{q3:.3f} "
            f"| {wall:.1f} | {'—' if np.isinf(to_1) else f'{to_1:.0f}'} | {reached}/{len(rs)} |"
        )
    return "\n".join(lines) + "\n"


# --- figures --------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_ecdf_panel(ax, records, refs, title) -> None:
    budget = max(r["budget"] for r in records)
    x = np.unique(np.geomspace(1, budget, 400).round())
    for agent, rs in group(records, ("agent",)).items():
        ax.step(x, ecdf(runtimes(rs, refs), x), where="post", label=agent[0], lw=1.4)
    ax.set(xscale="log", xlim=(1, budget), ylim=(0, 1), xlabel="forward solves", title=title)
    ax.grid(alpha=0.3)


def plot_ecdf(records: list[dict], refs: dict[str, float], path, by_class=False) -> Path:
    """Runtime ECDF PNG, one line per agent, over every run and precision of :data:`TARGETS`
    (``by_class``: one panel per class). Returns ``path``."""
    plt = _pyplot()
    groups = group(records, ("class",)) if by_class else {("all",): records}
    n = len(groups)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols + 1.5, 3.4 * rows), squeeze=False)
    for ax, ((cls,), rs) in zip(axes.flat, groups.items(), strict=False):
        tasks = len({r["task"] for r in rs})
        title = f"{cls}: {tasks} tasks, {len(rs)} runs" if by_class else f"{tasks} tasks"
        _plot_ecdf_panel(ax, rs, refs, title)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("share of (run, target) pairs")
    targets = ", ".join(_pct(t) for t in TARGETS)
    axes[0, -1].legend(loc="upper left", bbox_to_anchor=(1.02, 1), fontsize="small")
    fig.suptitle(f"runtime ECDF, targets {targets}", fontsize="medium")
    fig.tight_layout()
    atomic.savefig(fig, path, dpi=120, metadata={"Software": None})
    plt.close(fig)
    return Path(path)


def best_so_far(record: dict, x: np.ndarray) -> np.ndarray:
    """A run's best error after ``x`` (n,) solves, from its trace (inf before its first
    design: a gradient agent's relaxed designs are not of the task's space)."""
    trace = record["trace"]
    solves, best = np.asarray(trace["solves"]), np.asarray(trace["best_error"], float)
    k = np.searchsorted(solves, x, side="right") - 1
    return np.where(k >= 0, best[np.maximum(k, 0)], np.inf)


def plot_best_so_far(records: list[dict], path) -> Path:
    """Best error against forward solves, one panel per class (task), one line per agent:
    the median over its runs, with the range of its runs shaded; log-log, in %. Returns
    ``path``."""
    plt = _pyplot()
    classes = group(records, ("class",))
    n = len(classes)
    fig, axes = plt.subplots(1, n, figsize=(5 * n + 1.5, 3.8), squeeze=False)
    for ax, ((cls,), rs) in zip(axes[0], classes.items(), strict=True):
        budget = max(r["budget"] for r in rs)
        x = np.unique(np.geomspace(1, budget, 300).round())
        for (agent,), runs in group(rs, ("agent",)).items():
            curves = 100 * np.array([best_so_far(r, x) for r in runs])
            # A run with no design yet counts as the worst: the median shows once half have one.
            median, low, high = (
                np.where(np.isfinite(c), c, np.nan)
                for c in (np.median(curves, axis=0), curves.min(axis=0), curves.max(axis=0))
            )
            (line,) = ax.plot(x, median, lw=1.4, label=f"{agent} ({len(runs)} runs)")
            ax.fill_between(x, low, high, color=line.get_color(), alpha=0.12, lw=0)
        ax.set(xscale="log", yscale="log", xlim=(1, budget), xlabel="forward solves", title=cls)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].set_ylabel("best error (%), median and range")
    axes[0, -1].legend(loc="upper left", bbox_to_anchor=(1.02, 1), fontsize="small")
    fig.tight_layout()
    atomic.savefig(fig, path, dpi=120, metadata={"Software": None})
    plt.close(fig)
    return Path(path)


def plot_convergence(records: list[dict], path) -> None:
    """One panel per agent (paper Fig. 3 a-c): best-so-far error (lines) and each
    generation's mean error (dots) against forward solves, every run, log scale in %."""
    plt = _pyplot()
    groups = group(records)
    if not groups:
        return
    fig, axes = plt.subplots(1, len(groups), figsize=(4 * len(groups), 3.4), squeeze=False)
    for ax, ((agent, cls), rs) in zip(axes[0], groups.items(), strict=True):
        for i, r in enumerate(rs):
            h = r["history"]
            n = np.array(h["n_evaluations"])
            mean_label, best_label = ("generation mean", "best so far") if i == 0 else (None, None)
            ax.plot(n, 100 * np.array(h["mean_error"]), ".", color="tab:blue", ms=1.5, alpha=0.4,
                    label=mean_label)  # fmt: skip
            ax.plot(n, 100 * np.array(h["best_error"]), "-", color="black", lw=1, label=best_label)
        ax.set(yscale="log", xlabel="forward solves", title=f"{agent}: {cls} ({len(rs)} runs)")
    axes[0, 0].set_ylabel("error (%)")
    axes[0, 0].legend(loc="upper right", fontsize="small", markerscale=4)
    fig.tight_layout()
    atomic.savefig(fig, path, dpi=120)
    plt.close(fig)


# --- everything -----------------------------------------------------------------------------


def write_report(records: list[dict], out) -> dict[str, Path]:
    """Write ``report.md`` (ERT table and fight matrix), ``runs.csv``, ``ecdf.png``,
    ``ecdf_by_class.png`` and ``best_so_far.png`` into ``out``; returns them by name. The
    outputs depend only on the records (not on their order, nor on wall times)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    records = canonical_order(records)
    refs = references(records)
    suite = records[0].get("suite")
    measured = "0 (planted)" if suite else "the best error found on each task"
    md = (
        f"# {suite or 'paper tasks'}: {len(records)} runs\n\n"
        f"Precisions measured from {measured}. ERT in solves (runs that reached it).\n\n"
        + ert_markdown(records, refs)
        + "\nShare of tasks on which A's median final error beats B's:\n\n"
        + fight_markdown(records)
    )
    files = {
        "report": out / "report.md",
        "runs": out / "runs.csv",
        "ecdf": out / "ecdf.png",
        "ecdf_by_class": out / "ecdf_by_class.png",
        "best_so_far": out / "best_so_far.png",
    }
    atomic.write_text(files["report"], md)
    atomic.write_text(files["runs"], runs_csv(records, refs))
    plot_ecdf(records, refs, files["ecdf"])
    plot_ecdf(records, refs, files["ecdf_by_class"], by_class=True)
    plot_best_so_far(records, files["best_so_far"])
    return files
