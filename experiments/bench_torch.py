"""The torch layer's backward (the batch adjoint) against its forward (the batch solve).

    python -m experiments.bench_torch [--batch 64] [--batches 5]

For each task, a batch of planted designs (``hmenv.planted.planted_targets``: random designs
of the task's space that converge, so every row has a gradient): the forward pass
``hmenv.torch.error(task, x)`` and its backward ``.sum().backward()``, each the best of
``batches`` timed runs, alternating, on all cores. The issue's aim: backward <= 2x forward.
"""

from __future__ import annotations

import argparse
import time

import torch

import hmenv.tasks
import hmenv.torch as hmtorch
from hmenv.planted import planted_targets


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--batches", type=int, default=5)
    parser.add_argument("--tasks", nargs="+", default=["table3", "swimmer-parabola"])
    args = parser.parse_args(argv)
    print("task               batch  forward ms  backward ms  backward / forward")
    for name in args.tasks:
        task = hmenv.tasks.make(name)
        x0 = torch.tensor(planted_targets(task, args.batch, seed=1).x)
        forward = backward = float("inf")
        for _ in range(args.batches):
            x = x0.clone().requires_grad_()
            t0 = time.perf_counter()
            err = hmtorch.error(task, x)
            t1 = time.perf_counter()
            err.sum().backward()
            t2 = time.perf_counter()
            forward, backward = min(forward, t1 - t0), min(backward, t2 - t1)
        print(
            f"{name:18s} {args.batch:5d}  {1e3 * forward:10.1f}  {1e3 * backward:11.1f}  "
            f"{backward / forward:18.2f}"
        )


if __name__ == "__main__":
    main()
