"""The race view: one Rerun recording of every agent's runs on one task, on a ``solves`` timeline.

:func:`record_race` runs the recorded runs of one task again (each run is deterministic, so it
retraces its record; a run that does not is logged as a warning) and logs, at every
improvement, on the sequence timeline ``solves``:

- ``/race/<agent>/<seed>/best_shape``: LineStrips3D, the best design's shape in mm, every
  field step (one strip per step);
- ``/race/<agent>/<seed>/best_error``: Scalars, the best error so far (a fraction);
- ``/race/<agent>/target``: the target, static.

The blueprint, made here, puts one 3-D view per agent side by side above one time series of
every run's best error.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .. import rerun_log
from ..validation import check_cost
from .report import group, label
from .runner import Trace, resolve_task

log = logging.getLogger(__name__)


def blueprint(agent_names) -> rrb.Blueprint:
    """One 3-D view per agent (``/race/<agent>``) above the best-error time series."""
    views = [rrb.Spatial3DView(origin=f"/race/{a}", name=a) for a in agent_names]
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Grid(*views),
            rrb.TimeSeriesView(origin="/race", name="best error (fraction)"),
            row_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class _RaceLogger(Trace):
    """A :class:`~.runner.Trace` that also logs each improvement's shape and error."""

    def __init__(self, rec, task, prefix):
        super().__init__()
        self.rec, self.task, self.prefix = rec, task, prefix

    def __call__(self, generation, X, errors, state=None) -> None:
        before = len(self.solves)
        super().__call__(generation, X, errors, state)
        new = self.solves[before:]
        if not new:
            return
        _, infos = self.task.evaluate_detailed(np.asarray(X)[self.improved_rows])
        for solves, error, info in zip(new, self.best_error[before:], infos, strict=True):
            self.rec.set_time("solves", sequence=solves)
            strips = [step * rerun_log.SCALE for step in info["nodes"]]
            self.rec.log(f"{self.prefix}/best_shape", rr.LineStrips3D(strips))
            self.rec.log(f"{self.prefix}/best_error", rr.Scalars(error))


def race_runs(records: list[dict], task_name: str, force: bool = False) -> list[dict]:
    """The runs of ``records`` on ``task_name``; ValueError if there is none, or if their
    budgets add up to more than ``COSTS["race_solves"]`` (1,000,000 solves) and not
    ``force``."""
    runs = [r for r in records if r["task"] == task_name]
    if not runs:
        known = ", ".join(dict.fromkeys(r["task"] for r in records))
        raise ValueError(f"race: no run of task {task_name!r} in the results; tasks: {known}")
    what = f"solves (the budgets of {len(runs)} run(s) of {task_name!r})"
    budgets = [r.get("budget") for r in runs]  # a bad one is refused by Agent.run
    cost = sum(b for b in budgets if isinstance(b, int) and not isinstance(b, bool))
    check_cost("race", cost, "race_solves", what, force)
    return runs


def record_race(records: list[dict], task_name: str, path, force: bool = False) -> Path:
    """Race the runs of ``records`` on ``task_name`` again into the .rrd file ``path``.

    Refused as :func:`race_runs` refuses, before any solve. Returns ``path``.
    """
    from hmenv import agents

    runs = race_runs(records, task_name, force)
    task = resolve_task(task_name, runs[0].get("suite"))
    by_agent = group(runs, ("agent",))
    rec = rerun_log.open_recording(path)
    rec.send_blueprint(blueprint([a for (a,) in by_agent]))
    for (name,), rs in by_agent.items():
        target = [step * rerun_log.SCALE for step in task.targets]
        rec.log(
            f"/race/{name}/target", rr.LineStrips3D(target, colors=(128, 128, 128)), static=True
        )
        for r in rs:
            logger = _RaceLogger(rec, task, f"/race/{name}/{r['seed']}")
            agent = agents.make(r["agent"], **r["hyperparameters"])
            result = agent.run(task, r["budget"], r["seed"], callback=logger)
            if result.best_error != r["best_error"]:
                log.warning("race: %s seed %d did not retrace its record", label(r), r["seed"])
    rerun_log.close_recording(rec)
    return Path(path)
