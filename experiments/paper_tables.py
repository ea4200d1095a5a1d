"""The paper's Tables 1-4 with its GA, PSO and SA at its budgets, beside the published errors.

    python -m experiments.paper_tables --seeds 0 1 2 3 4 [--out results/paper]

Runs through :func:`hmenv.benchmark.run_sweep` (same runner, same resumable
``<out>/runs.jsonl``, summary and figures), then prints a Markdown table: per case and
algorithm, our median best error over the seeds beside the paper's.
"""

from __future__ import annotations

import sys

from hmenv import paper
from hmenv.benchmark import report, run_sweep
from hmenv.cli import benchmark_settings

#: Published errors (fractions) per task and algorithm: paper Tables 1-4.
PUBLISHED = paper.ALGORITHM_ERRORS
ALGORITHMS = ("ga", "pso", "sa")


def comparison_markdown(records: list[dict]) -> str:
    """Per case: our median best error (%) and the paper's, per algorithm, and the best of each."""
    groups = report.group(records, ("agent", "task"))
    head = " | ".join(f"{a.upper()} ours | {a.upper()} paper" for a in ALGORITHMS)
    lines = [
        f"| case | runs | {head} | best ours | best paper |",
        "|---" * (4 + 2 * len(ALGORITHMS)) + "|",
    ]
    for task, published in PUBLISHED.items():
        ours = {a: report.median_error(groups[a, task]) for a in ALGORITHMS if (a, task) in groups}
        if not ours:
            continue
        seeds = min(len(groups[a, task]) for a in ours)
        cells = " | ".join(
            f"{100 * ours[a]:.2f} | {100 * published[a]:.2f}"
            if a in ours
            else f"— | {100 * published[a]:.2f}"
            for a in ALGORITHMS
        )
        best = min(ours, key=ours.get)
        paper_best = min(published, key=published.get)
        lines.append(
            f"| {task} | {seeds} | {cells} | {100 * ours[best]:.2f} ({best.upper()}) "
            f"| {100 * published[paper_best]:.2f} ({paper_best.upper()}) |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    defaults = ["--agents", *ALGORITHMS, "--tasks", *PUBLISHED, "--seeds", *"01234"]
    settings = benchmark_settings(
        [*defaults, "--out", "results/paper", *(sys.argv[1:] if argv is None else argv)]
    )
    records = run_sweep(settings)
    print(comparison_markdown(records), end="")
    print(f"\nErrors in %, median over seeds {settings.seeds}; spread: {settings.out}/summary.md")


if __name__ == "__main__":
    main()
