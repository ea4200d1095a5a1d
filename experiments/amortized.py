"""Amortised inverse design: a goal-conditioned policy proposes a design for a new target in one
forward pass, and CMA-ES starts from that proposal.

    python -m experiments.amortized --figure docs/amortized.png     # the README's run
    python -m experiments.amortized --quick                         # a smoke run, about 1 min

For each task of :attr:`Settings.tasks` (its beam and design space; one- and two-step):

1. Train a policy (``agents.make(algorithm)``) on random targets: every episode draws new
   targets from ``families`` (parabolas, cosines, sines and arcs with random coefficients,
   :func:`hmenv.targets.sample_targets`), and the observation is the target. Drawing a curve
   costs about two solves, so by default each step's curve comes from a pool of
   ``target_pool`` curves drawn beforehand by sample_targets (a two-step episode picks two);
   ``target_pool=None`` uses the env's own random-target mode, a fresh draw per reset. The
   model is saved to ``<out>/<task>/model.zip`` with ``training.json`` (the agent's settings,
   its history, wall time); a rerun loads it instead of training again.
2. Draw ``n_targets`` held-out targets from a generator of their own (``target_seed``, which
   no training env uses). For each: the zero-shot error of the policy's single proposal;
   CMA-ES warm-started from the proposal (``x0``, ``warm_sigma0``) and from a cold start
   (uniform mean, ``cold_sigma0``), each run once at the largest budget with seed = the
   target's index. The error at budget b is the best of a run's first b solves, which is
   exactly what a run of budget b returns (CMA-ES never looks at its budget; a cut last
   generation is dropped). The warm start counts the proposal's own solve as the first of
   its b.

Each target's row is appended to ``<out>/rows.jsonl`` as it finishes
(:class:`hmenv.benchmark.store.RunStore`), so a killed run resumes where it stopped.
``<out>/settings.json`` holds the :class:`Settings` (a rerun into the same ``out`` with other
settings is refused), ``<out>/summary.md`` the table, ``<out>/results.json`` its numbers, and
the figure (``--figure``, default ``<out>/amortized.png``) the training curves and the median
best error against solves.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import hmenv
from hmenv import agents
from hmenv.agents.rl import RLAgent, propose
from hmenv.benchmark.store import KEY_FIELDS, RunStore, record_key
from hmenv.targets import FAMILIES, sample_targets

#: Solves at which the curves of a row are kept (besides the budgets).
GRID = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)


@dataclass
class Settings:
    """One amortised-design experiment: train per task, then test on held-out targets."""

    tasks: list[str] = field(default_factory=lambda: ["table3", "swimmer-parabola"])
    """Registered tasks (``hmenv.tasks.names()``): their beams and design spaces; targets are
    random."""
    families: list[str] = field(default_factory=lambda: list(FAMILIES))
    """Target families of training and of the held-out targets (``hmenv.targets.FAMILIES``)."""
    algorithm: str = "ppo"
    """The RL agent, ``ppo`` or ``sac``."""
    hyperparameters: dict = field(default_factory=lambda: {"net_arch": [128, 128]})
    """Keyword overrides of the RL agent's defaults."""
    train_steps: int = 120_000
    """Training solves per task (whole vector steps of ``n_envs``)."""
    target_pool: int | None = 2000
    """Training curves drawn beforehand (generator seeded ``[seed, 1]``), each episode's steps
    picking from them; None: the env's random-target mode (a fresh draw at every reset)."""
    seed: int = 0
    """Training seed: torch, numpy and Python; env i is seeded ``seed + i``."""
    n_targets: int = 50
    """Held-out targets per task."""
    target_seed: int = 2026
    """Seed of the held-out targets' generator; must differ from every training env's seed."""
    budgets: list[int] = field(default_factory=lambda: [100, 500, 2000])
    """Solves at which warm and cold CMA-ES are compared; the runs use the largest."""
    warm_sigma0: float = 0.2
    """CMA-ES step size from the policy's proposal, in [-1, 1] units."""
    cold_sigma0: float = 0.5
    """CMA-ES step size from a cold start (the agent's default)."""
    out: str = "results/amortized"
    """Output directory (settings.json, <task>/model.zip, rows.jsonl, summary.md, ...)."""
    figure: str | None = None
    """The figure's path; None: ``<out>/amortized.png``."""
    threads: int = 1
    """torch and numba threads."""

    def __post_init__(self):
        unknown = set(self.tasks) - set(hmenv.tasks.names())
        if not self.tasks or unknown:
            raise ValueError(f"tasks: expected registered task names, got {self.tasks!r}")
        hmenv.targets.check_families(self.families)
        if self.algorithm not in ("ppo", "sac"):
            raise ValueError(f"algorithm: expected 'ppo' or 'sac', got {self.algorithm!r}")
        for name in ("train_steps", "seed", "target_seed"):
            agents.base.check_int(name, getattr(self, name), 0)
        agents.base.check_int("n_targets", self.n_targets, 1)
        if self.target_pool is not None:
            agents.base.check_int("target_pool", self.target_pool, 1)
        agents.base.check_int("threads", self.threads, 1)
        if not self.budgets or any(
            isinstance(b, bool) or not isinstance(b, int) or b < 2 for b in self.budgets
        ):
            raise ValueError(f"budgets: expected ints >= 2, got {self.budgets!r}")
        self.budgets = sorted(set(self.budgets))
        for name in ("warm_sigma0", "cold_sigma0"):
            agents.base.check_float(name, getattr(self, name), 0.0, open_low=True)
        n_envs = self.agent().n_envs
        if self.seed <= self.target_seed < self.seed + n_envs:
            raise ValueError(
                f"target_seed: {self.target_seed} seeds a training env (seeds {self.seed}.."
                f"{self.seed + n_envs - 1}), so its targets would not be held out"
            )

    def agent(self) -> RLAgent:
        return agents.make(self.algorithm, **self.hyperparameters)

    @property
    def budget(self) -> int:
        return self.budgets[-1]

    @property
    def grid(self) -> list[int]:
        return sorted({g for g in GRID if g <= self.budget} | set(self.budgets))


def quick_settings(**overrides) -> Settings:
    """A smoke run: tiny training and few targets (about a minute)."""
    base = {
        "train_steps": 2048,
        "target_pool": 64,
        "n_targets": 3,
        "budgets": [20, 60],
        "hyperparameters": {"n_envs": 4, "n_steps": 64},
        "out": "results/amortized-quick",
    }
    return Settings(**{**base, **overrides})


# --- training -------------------------------------------------------------------------------


def trained_model(settings: Settings, task, directory: Path, held_out: np.ndarray):
    """The policy for ``task``: loaded from ``directory/model.zip``, else trained and saved.

    ``training.json`` also records, with a pool, the smallest distance (largest node
    distance, in L) of a held-out step's curve to a pool curve: > 0 means none is in the pool.
    """
    agent = settings.agent()
    path = directory / "model.zip"
    if path.exists():
        return agent.algorithm.load(path, device=agent.device)
    start = time.perf_counter()
    pool = training_pool(settings, task)
    model, tracker = agent.train(
        task,
        settings.train_steps,
        settings.seed,
        random_targets=pool is None,
        families=settings.families,
        target_pool=pool,
    )
    info = {
        "agent": agent.name,
        "settings": agent.settings,
        "solves": tracker.used,
        "wall_time": time.perf_counter() - start,
        "history": tracker.history().to_dict(),
    }
    if pool is not None:
        curves = held_out.reshape(-1, 1, *pool.shape[1:])
        gap = np.linalg.norm(curves - pool[None], axis=-1).max(axis=-1) / task.length
        info["held_out_distance_to_pool"] = float(gap.min())
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "training.json").write_text(json.dumps(info))
    model.save(path)
    return model


def training_pool(settings: Settings, task) -> np.ndarray | None:
    """(target_pool, N + 1, 3) m training curves (None without a pool)."""
    if settings.target_pool is None:
        return None
    rng = np.random.default_rng([settings.seed, 1])
    n = task.structure.n_elements
    draws = [sample_targets(rng, 1, task.length, n, settings.families)[0][0]
             for _ in range(settings.target_pool)]  # fmt: skip
    return np.stack(draws)


# --- held-out targets -----------------------------------------------------------------------


def held_out_targets(settings: Settings, task) -> tuple[np.ndarray, list]:
    """(n_targets, n_steps, N + 1, 3) m held-out targets of ``task`` and their families."""
    rng = np.random.default_rng(settings.target_seed)
    drawn = [
        sample_targets(rng, task.n_steps, task.length, task.structure.n_elements, settings.families)
        for _ in range(settings.n_targets)
    ]
    return np.stack([d[0] for d in drawn]), [list(d[1]) for d in drawn]


def cmaes_errors(task, budget: int, seed: int, **hyperparameters) -> np.ndarray:
    """The errors of every solve of one CMA-ES run, in order (at most ``budget``)."""
    seen = []
    agents.make("cmaes", **hyperparameters).run(
        task, budget, seed, callback=lambda g, X, errors, s: seen.append(np.array(errors))
    )
    return np.concatenate(seen)


def best_at(errors: np.ndarray, solves) -> list[float]:
    """Best of the first n errors for each n of ``solves`` (the last one past the end)."""
    best = np.minimum.accumulate(errors)
    return [float(best[min(n, len(best)) - 1]) for n in solves]


def target_row(settings: Settings, task, model, targets, families, i: int) -> dict:
    """Zero-shot, warm and cold CMA-ES on held-out target i: the row of rows.jsonl."""
    start = time.perf_counter()
    target_task = task.with_targets(targets[i])
    x = propose(model, task, targets[i][None])[0]
    zero_shot = float(target_task.evaluate(x[None])[0])
    warm = np.concatenate(
        [
            [zero_shot],
            cmaes_errors(
                target_task, settings.budget - 1, i, x0=tuple(x), sigma0=settings.warm_sigma0
            ),
        ]
    )
    cold = cmaes_errors(target_task, settings.budget, i, sigma0=settings.cold_sigma0)
    grid = settings.grid
    cold_best = best_at(cold, [settings.budget])[0]
    reached = np.flatnonzero(np.minimum.accumulate(warm) <= cold_best)
    return {
        **row_key(settings, task.name, i),
        "families": families[i],
        "targets": targets[i].tolist(),
        "zero_shot_error": zero_shot,
        "zero_shot_x": x.tolist(),
        "grid": grid,
        "warm": best_at(warm, grid),
        "cold": best_at(cold, grid),
        "warm_solves_to_cold_best": int(reached[0]) + 1 if reached.size else None,
        "wall_time": time.perf_counter() - start,
    }


def row_key(settings: Settings, task: str, i: int) -> dict:
    """The fields :class:`RunStore` identifies a row by: seed is the target's index (and the
    seed of both CMA-ES runs), budget the largest."""
    return {
        "agent": settings.algorithm,
        "task": task,
        "seed": i,
        "budget": settings.budget,
        "hyperparameters": {},
    }


# --- the experiment -------------------------------------------------------------------------


def check_settings_file(settings: Settings, out: Path) -> None:
    """Write ``out/settings.json``, or ValueError if it holds other settings (the figure's
    path aside)."""
    path = out / "settings.json"
    current = json.loads(json.dumps(dataclasses.asdict(settings)))
    before = json.loads(path.read_text()) if path.exists() else current
    if {**before, "figure": None} != {**current, "figure": None}:
        raise ValueError(
            f"out: {out} holds results of other settings ({path}); choose another --out"
        )
    path.write_text(json.dumps(current, indent=2))


def set_threads(threads: int) -> None:
    import numba
    import torch

    torch.set_num_threads(threads)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def run(settings: Settings, on_row=None) -> dict:
    """Run (or resume) the experiment; returns the results (as in ``results.json``).

    ``on_row(row)`` is called after each target's row is stored.
    """
    set_threads(settings.threads)
    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    check_settings_file(settings, out)
    store = RunStore(out / "rows.jsonl", required=KEY_FIELDS)
    rows = {}
    for name in settings.tasks:
        task = hmenv.tasks.make(name)
        targets, families = held_out_targets(settings, task)
        keys = [record_key(row_key(settings, name, i)) for i in range(settings.n_targets)]
        if any(k not in store.records for k in keys):
            model = trained_model(settings, task, out / name, targets)
            for i, key in enumerate(keys):
                if key not in store.records:
                    store.append(target_row(settings, task, model, targets, families, i))
                    if on_row is not None:
                        on_row(store.records[key])
        rows[name] = [store.records[k] for k in keys]
    results = summarise(settings, rows)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    (out / "summary.md").write_text(summary_markdown(results))
    plot(settings, rows, Path(settings.figure) if settings.figure else out / "amortized.png")
    return results


# --- reports --------------------------------------------------------------------------------


def _quartiles(values) -> list[float]:
    return [float(q) for q in np.percentile(values, [25, 50, 75])]


def summarise(settings: Settings, rows: dict[str, list[dict]]) -> dict:
    """Per task: quartiles (25, 50, 75 %) of the zero-shot error and of warm and cold CMA-ES
    at each budget; the share of targets where warm at b is at or below cold at the largest
    budget; the median solves warm took to reach cold's best at the largest budget."""
    results = {}
    for name, rs in rows.items():
        grid = rs[0]["grid"]
        at = {b: grid.index(b) for b in settings.budgets}
        cold_best = np.array([r["cold"][at[settings.budget]] for r in rs])
        to_cold = [r["warm_solves_to_cold_best"] for r in rs]
        training = Path(settings.out) / name / "training.json"
        results[name] = {
            "n_targets": len(rs),
            "zero_shot": _quartiles([r["zero_shot_error"] for r in rs]),
            "cold": {b: _quartiles([r["cold"][j] for r in rs]) for b, j in at.items()},
            "warm": {b: _quartiles([r["warm"][j] for r in rs]) for b, j in at.items()},
            "warm_reaches_cold_best": {
                b: float(np.mean(np.array([r["warm"][j] for r in rs]) <= cold_best))
                for b, j in at.items()
            },
            "median_warm_solves_to_cold_best": float(
                np.median([np.inf if n is None else n for n in to_cold])
            ),
        }
        if training.exists():
            info = json.loads(training.read_text())
            results[name]["training_wall_time"] = info["wall_time"]
            results[name]["held_out_distance_to_pool"] = info.get("held_out_distance_to_pool")
    return results


def summary_markdown(results: dict) -> str:
    """The README's table: median [IQR] error (%) of the policy alone and of cold and warm
    CMA-ES per budget; the share of targets where warm at the second largest budget is at or
    below cold at the largest; the median solves warm took to get there."""
    budgets = list(next(iter(results.values()))["cold"])
    top, middle = budgets[-1], budgets[-2] if len(budgets) > 1 else budgets[-1]
    head = ["task", "policy alone (1 solve)"]
    head += [f"{start} {b}" for b in budgets for start in ("cold", "warm")]
    head += [f"warm {middle} ≤ cold {top}", f"warm solves to cold {top} (median)"]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]

    def cell(q):
        return f"{100 * q[1]:.2f} [{100 * q[0]:.2f}–{100 * q[2]:.2f}]"

    for name, r in results.items():
        cells = [name, cell(r["zero_shot"])]
        cells += [cell(r[start][b]) for b in budgets for start in ("cold", "warm")]
        to_cold = r["median_warm_solves_to_cold_best"]
        cells += [f"{100 * r['warm_reaches_cold_best'][middle]:.0f} % of targets",
                  "never" if np.isinf(to_cold) else f"{to_cold:.0f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(settings: Settings, rows: dict[str, list[dict]], path: Path) -> None:
    """Per task: the training curve (mean error of the last vector steps) and the median
    (IQR band) best error against solves of warm and cold CMA-ES, the zero-shot proposal at
    one solve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    fig, axes = plt.subplots(len(rows), 2, figsize=(9, 3.3 * len(rows)), squeeze=False)
    for (train_ax, ax), (name, rs) in zip(axes, rows.items(), strict=True):
        training = Path(settings.out) / name / "training.json"
        if training.exists():
            h = json.loads(training.read_text())["history"]
            n, mean = np.array(h["n_evaluations"]), 100 * np.array(h["mean_error"])
            window = max(1, len(mean) // 100)
            smooth = np.convolve(mean, np.ones(window) / window, mode="valid")
            train_ax.plot(n[window - 1 :], smooth, color="tab:purple")
        train_ax.set(yscale="log", xlabel="training solves", ylabel="episode error (%)")
        train_ax.set_title(f"{name}: {settings.algorithm} on random targets", fontsize=9)
        train_ax.xaxis.set_major_formatter(EngFormatter())
        grid = np.array(rs[0]["grid"])
        for key, color, label in (("cold", "black", "CMA-ES, cold"),
                                  ("warm", "tab:red", "CMA-ES from the policy")):  # fmt: skip
            q = 100 * np.percentile([r[key] for r in rs], [25, 50, 75], axis=0)
            ax.fill_between(grid, q[0], q[2], color=color, alpha=0.15, lw=0)
            ax.plot(grid, q[1], "o-", color=color, ms=3, label=label)
        zero = 100 * np.percentile([r["zero_shot_error"] for r in rs], [25, 50, 75])
        ax.errorbar([1], [zero[1]], [[zero[1] - zero[0]], [zero[2] - zero[1]]], fmt="s",
                    color="tab:red", capsize=3, label="policy alone")  # fmt: skip
        for b in settings.budgets:
            ax.axvline(b, color="0.8", lw=0.8, zorder=0)
        ax.set(xscale="log", yscale="log", xlabel="forward solves", ylabel="best error (%)")
        ax.set_title(f"{name}: {len(rs)} held-out targets (median, IQR)", fontsize=9)
        ax.legend(fontsize="small")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- command line ---------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    defaults = Settings()
    p.add_argument("--quick", action="store_true", help="a smoke run (tiny training, 3 targets)")
    p.add_argument("--tasks", nargs="+", choices=hmenv.tasks.names(), default=defaults.tasks)
    p.add_argument("--families", nargs="+", choices=FAMILIES, default=defaults.families)
    p.add_argument("--algorithm", choices=("ppo", "sac"), default=defaults.algorithm)
    p.add_argument("--hyperparameters", type=json.loads, default=defaults.hyperparameters,
                   help='JSON overrides of the RL agent, e.g. \'{"n_envs": 4}\'')  # fmt: skip
    p.add_argument("--train-steps", type=int, default=defaults.train_steps)
    p.add_argument("--seed", type=int, default=defaults.seed)
    p.add_argument("--n-targets", type=int, default=defaults.n_targets)
    p.add_argument("--target-seed", type=int, default=defaults.target_seed)
    p.add_argument("--budgets", nargs="+", type=int, default=defaults.budgets)
    p.add_argument("--warm-sigma0", type=float, default=defaults.warm_sigma0)
    p.add_argument("--cold-sigma0", type=float, default=defaults.cold_sigma0)
    p.add_argument("--out", default=None, help="default results/amortized(-quick)")
    p.add_argument("--figure", default=None, help="default OUT/amortized.png")
    p.add_argument("--threads", type=int, default=defaults.threads)
    return p


def settings_from_args(argv=None) -> Settings:
    p = parser()
    args = vars(p.parse_args(argv))
    quick = args.pop("quick")
    if quick:  # the quick run's own sizes, unless given on the command line
        given = {k: v for k, v in args.items() if v != p.get_default(k)}
        return quick_settings(**{k: v for k, v in given.items() if v is not None})
    args["out"] = args["out"] or Settings.out
    return Settings(**args)


def main(argv=None) -> None:
    from tqdm import tqdm

    settings = settings_from_args(argv)
    total = len(settings.tasks) * settings.n_targets
    with tqdm(total=total, desc="held-out targets", unit="target") as bar:
        results = run(settings, on_row=lambda row: bar.update())
    print((Path(settings.out) / "summary.md").read_text(), end="")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
