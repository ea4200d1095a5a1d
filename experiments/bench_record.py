"""Overhead of recording HardMagBeam-v0 episodes in Rerun (hmenv.envs.RecordRerun).

Times reset + step of the bare env against the same env wrapped with ``every=1`` and
``every=100``, taking turns of ``--chunk`` episodes on the same seeds and actions, and prints
the time per step and its ratio to the bare env's (median over rounds; ratios measured side
by side in one run hold under a shared machine's load, absolute times do not).

    python -m experiments.bench_record [--steps 400] [--rounds 5] [--chunk 20]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import hmenv  # noqa: F401  (registers HardMagBeam-v0)
from hmenv.envs import RecordRerun


def time_steps(envs, actions, seed, chunk) -> np.ndarray:
    """s per reset + step of each env of ``envs`` over ``actions`` (n, d): the envs take
    ``chunk`` episodes in turn (the first of them rotating), so that all see the same load."""
    spent = np.zeros(len(envs))
    for c, start in enumerate(range(0, len(actions), chunk)):
        for j in range(len(envs)):
            i = (j + c) % len(envs)
            t0 = time.perf_counter()
            for k in range(start, min(start + chunk, len(actions))):
                envs[i].reset(seed=seed + k)
                envs[i].step(actions[k])
            spent[i] += time.perf_counter() - t0
    return spent / len(actions)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=400, help="episodes per round and variant")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--chunk", type=int, default=20, help="episodes per turn")
    parser.add_argument("--task", default="swimmer-parabola")
    args = parser.parse_args(argv)
    if args.steps < 100 or args.rounds < 1 or args.chunk < 1:
        parser.error("--steps must be >= 100, --rounds and --chunk >= 1")

    def make():
        return gym.make("HardMagBeam-v0", task=args.task, random_targets=True)

    with tempfile.TemporaryDirectory() as tmp:
        variants = {
            "bare": make(),
            "every=1": RecordRerun(make(), Path(tmp) / "every1.rrd", every=1),
            "every=100": RecordRerun(make(), Path(tmp) / "every100.rrd", every=100),
        }
        d = variants["bare"].action_space.shape[0]
        rng = np.random.default_rng(0)
        envs = list(variants.values())
        time_steps(envs, rng.uniform(-1, 1, (3, d)), 10**6, 3)  # warm up: compiled solver
        rounds = [
            time_steps(envs, rng.uniform(-1, 1, (args.steps, d)), r * args.steps, args.chunk)
            for r in range(args.rounds)
        ]
        times = dict(zip(variants, np.array(rounds).T, strict=True))
        for env in variants.values():
            env.close()
        sizes = {
            name: (Path(tmp) / f"{name.replace('=', '')}.rrd").stat().st_size
            for name in variants
            if name != "bare"
        }
        recorded = {name: variants[name].n_recorded for name in sizes}

    bare = np.array(times["bare"])
    print(f"task {args.task}, {args.rounds} rounds x {args.steps} episodes (one step each)")
    print(f"{'variant':<10} {'ms/step':>10} {'ratio to bare':>14} {'kB/logged episode':>18}")
    for name, t in times.items():
        ratio = np.median(t / bare)
        size = f"{sizes[name] / 1e3 / recorded[name]:18.1f}" if name in sizes else ""
        print(f"{name:<10} {1e3 * np.median(t):10.3f} {ratio:14.3f} {size}")


if __name__ == "__main__":
    main()
