"""Benchmark search agents on hmenv tasks: ``hmenv benchmark`` as a script (a leaf: the runner
is :mod:`hmenv.benchmark`).

    python -m experiments.benchmark --agents ga pso sa cmaes --tasks table3 --seeds 0 1 2 \\
        --budget 5000 --out results/bench
    python -m experiments.benchmark --suite planted-v1 --agents cmaes de --seeds 0 1 2 3 4

``python -m experiments.benchmark --help`` lists the options; ``hmenv report OUT --out DIR``
then makes the ERT table, runtime ECDFs and fight matrix.
"""

from __future__ import annotations

import sys

from hmenv import cli


def main(argv=None) -> int:
    """Run ``hmenv benchmark`` with ``argv`` (default ``sys.argv[1:]``); the exit code."""
    return cli.main(["benchmark", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
