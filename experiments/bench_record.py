"""Overhead of recording HardMagBeam-v0 episodes in Rerun (hmenv.envs.RecordRerun).

Times reset + step of the bare env against the same env wrapped with ``every=1`` and
``every=100``, in interleaved rounds on the same seeds and actions, and prints the time per
step and its ratio to the bare env's (median over rounds; ratios measured side by side in one
run hold under a shared machine's load, absolute times do not).

    python -m experiments.bench_record [--steps 400] [--rounds 5] [--task swimmer-parabola]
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


def time_steps(env, actions, seed) -> float:
    """s per reset + step over ``actions`` (n, d)."""
    t0 = time.perf_counter()
    for k, action in enumerate(actions):
        env.reset(seed=seed + k)
        env.step(action)
    return (time.perf_counter() - t0) / len(actions)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=400, help="episodes per round and variant")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--task", default="swimmer-parabola")
    args = parser.parse_args(argv)
    if args.steps < 100 or args.rounds < 1:
        parser.error("--steps must be >= 100 and --rounds >= 1")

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
        for env in variants.values():  # warm up: compiled solver, first recording rows
            time_steps(env, rng.uniform(-1, 1, (3, d)), seed=10**6)
        times = {name: [] for name in variants}
        for r in range(args.rounds):
            actions = rng.uniform(-1, 1, (args.steps, d))
            for name, env in variants.items():
                times[name].append(time_steps(env, actions, seed=r * args.steps))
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
        t = np.array(t)
        ratio = np.median(t / bare)
        size = f"{sizes[name] / 1e3 / recorded[name]:18.1f}" if name in sizes else ""
        print(f"{name:<10} {1e3 * np.median(t):10.3f} {ratio:14.3f} {size}")


if __name__ == "__main__":
    main()
