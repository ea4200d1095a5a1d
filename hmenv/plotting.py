"""Plotting helpers: field labels in mT and the target-against-achieved picture of a design."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from . import atomic
from .targets import MM

if TYPE_CHECKING:
    from .tasks import Task


def millitesla(fields: npt.ArrayLike) -> np.ndarray:
    """Fields (..., 3) T in mT rounded to 0.1 mT, for labels (no "-0.0")."""
    return np.round(np.asarray(fields, float) * 1e3, 1) + 0.0


def render_frame(task: Task, targets: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
    """(H, W, 3) uint8: target (dashed) and achieved (solid) x-z shapes of each step, in mm.

    ``targets``: (n_steps, N + 1, 3) m; ``info``: a step info (nodes, step errors, fields) or
    None to draw the targets only. Uses matplotlib's Agg canvas (no display, no pyplot).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n_steps = targets.shape[0]
    fig = Figure(figsize=(3.2 * n_steps, 3.4), dpi=80, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    half = task.length / MM
    for k, ax in enumerate(fig.subplots(1, n_steps, squeeze=False)[0]):
        t = targets[k] / MM
        ax.plot(t[:, 0], t[:, 2], "o--", color="0.5", ms=3, label="target")
        title = f"step {k + 1}"
        if info is not None:
            x = info["nodes"][k] / MM
            ax.plot(x[:, 0], x[:, 2], "-", color="tab:red", lw=2, label="achieved")
            b = millitesla(info["fields"][k])
            title += f": {100 * info['step_errors'][k]:.2f} %, B = ({b[0]:.1f}, {b[2]:.1f}) mT"
            if not info["converged"][k]:
                title += " (not converged)"
        ax.set(xlim=(-half, half), ylim=(-half, half), xlabel="x (mm)", ylabel="z (mm)")
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=8)
        ax.legend(fontsize=7, loc="lower left")
    if info is not None:
        fig.suptitle(f"{task.name}: error {100 * info['error']:.2f} %", fontsize=9)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def write_shapes_png(path: str | Path, task: Task, info: dict[str, Any]) -> Path:
    """PNG of the target (dashed) against the achieved shape (solid) of each step, in mm.

    ``info``: a step info of :meth:`hmenv.tasks.Task.evaluate_one`. Returns the path.
    """
    from matplotlib.image import imsave

    with atomic.replacing(path) as tmp:
        imsave(tmp, render_frame(task, task.targets, info))
    return Path(path)


def write_training_png(path: str | Path, curve: list[dict], title: str) -> Path:
    """PNG of an amortised designer's training curve: the median error (%) of the training
    batches and of the validation targets against forward solves (:mod:`hmenv.amortized`);
    a point's None is left out."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    fig = Figure(figsize=(5.5, 3.4), dpi=100, layout="constrained")
    ax = fig.subplots()
    plain = FuncFormatter(lambda value, _: f"{value:g}")
    for key, label in (("train_median", "training batch"), ("validation_median", "validation")):
        points = [(p["solves"], 100 * p[key]) for p in curve if p[key] is not None]
        ax.plot(*zip(*points, strict=True), label=label)
    ax.set(xlabel="forward solves", ylabel="median error (%)", yscale="log")
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(plain)
    ax.set_title(f"{title}: designer trained through the solver", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return atomic.savefig(fig, path)
