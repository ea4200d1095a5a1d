"""Rerun recordings (rerun-sdk 0.41) of morphing sequences, searches and RL runs.

Everything hmenv writes to Rerun goes through this module. Lengths in recordings are in
**millimetres** (the paper's unit; the SI arrays are scaled by 1e3 on the way out), with +z up.
Errors are fractions (Eq. 14: 0.01 = 1 %).

Entities and timelines (``P`` is the ``prefix`` argument):

- :func:`log_morph`, one row per path frame on the timelines ``frame`` (sequence), ``step``
  (sequence, the field step) and, for the explicit solver, ``sim_time`` (duration, s):
  ``P/beam`` LineStrips3D, the centreline; ``P/magnetization`` Arrows3D, R M of each element
  at its deformed midpoint, coloured by |M| (viridis); ``P/field`` Arrows3D, the applied field
  beside the clamp, labelled in mT; ``P/load`` Scalars, the ramp fraction λ in [0, 1] of the
  step; with targets, ``P/error`` Scalars, Eq. 14 of the frame against its step's target, and
  ``P/target`` LineStrips3D + Points3D, one row at the first frame of each step.
- :func:`log_search` / :class:`SearchRecorder`, one row per generation on the timelines
  ``generation`` and ``evaluations`` (solves so far): ``P/best_error`` (best so far) and
  ``P/mean_error`` (the generation's mean) Scalars, ``P/population`` Scalars (one instance per
  design of the generation, drawn as points); the best-so-far morph under ``P/best`` on the
  timeline ``best_frame`` (the successive bests play one after another) plus ``generation``.
- :func:`log_episode`: ``P/episode_error`` Scalars on the timeline ``episode``.
- :func:`log_env_episode` (used by :class:`hmenv.envs.RecordRerun`), one episode of
  ``HardMagBeam-v0``: its morph as :func:`log_morph` with one magnetization arrow per segment,
  the field step on the timeline ``field_step`` and every row also on ``episode``;
  ``P/reward`` Scalars (one row); per field step ``P/step_error`` and ``P/action/field``
  (Bx, By, Bz in mT) Scalars and ``P/flags/<flag>`` Scalars (1 = true) for each of the
  info's boolean flags ``converged``, ``stable``, ``left_plane`` present, on ``episode``,
  ``field_step`` and ``frame`` (the step's first frame).

Recordings are headless by default (:func:`open_recording` writes an .rrd file); a live viewer
(``spawn``) or a gRPC server (``serve``) can be added, and failures to start them are logged
as warnings, never raised. Read a file back with ``rerun.chunk.RrdReader(path).stream()``.
"""

from __future__ import annotations

import logging
import os
import sys
import time
import weakref
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb
from matplotlib import colormaps

from . import atomic
from .callbacks import solves_after
from .design import Design
from .objective import relative_error
from .physics.result import Path as SolverPath
from .physics.warmup import warm_up
from .plotting import millitesla

if TYPE_CHECKING:
    from .physics.result import SimulationResult
    from .structure import Structure
    from .tasks import Solution, Task

logger = logging.getLogger(__name__)

APPLICATION_ID = "hmenv"
#: Recording lengths per metre (recordings are in millimetres).
SCALE = 1e3
BEAM_COLOR = (220, 70, 40)
TARGET_COLOR = (150, 150, 150)
FIELD_COLOR = (40, 110, 220)
POPULATION_COLOR = (120, 120, 120)
#: Length of the longest magnetization arrow, in mean element lengths.
ARROW_ELEMENTS = 1.5
#: Length of the field arrow at the design's strongest field, in structure lengths.
FIELD_ARROW_LENGTH = 0.3
#: One millitesla in T (fields are logged in mT).
MILLITESLA = 1e-3
#: The temporary file and the file of each open recording of :func:`open_recording`.
_FILES: weakref.WeakKeyDictionary[rr.RecordingStream, tuple[Path, Path]] = (
    weakref.WeakKeyDictionary()
)
#: The boolean per-field-step info flags of ``HardMagBeam-v0`` that :func:`log_env_episode` logs.
ENV_FLAGS = ("converged", "stable", "left_plane")


# --- recordings and the blueprint -----------------------------------------------------------


def default_blueprint(origins: Iterable[str] | None = None) -> rrb.Blueprint:
    """The 3-D view (beam, mm) beside the time series (errors, load); with ``origins`` (entity
    paths, e.g. one per env of a vector env), one such pair per origin, each in a tab."""

    def views(origin: str, name: str) -> rrb.Horizontal:
        return rrb.Horizontal(
            rrb.Spatial3DView(origin=origin, name=f"{name}beam (mm)"),
            rrb.TimeSeriesView(origin=origin, name=f"{name}time series"),
            column_shares=[3, 2],
            name=name.rstrip(": ") or None,
        )

    if origins is None:
        return rrb.Blueprint(views("/", ""))
    return rrb.Blueprint(rrb.Tabs(*(views(origin, f"{origin}: ") for origin in origins)))


def _has_display() -> bool:
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_recording(
    path: str | os.PathLike[str],
    *,
    spawn: bool = False,
    serve: bool = False,
    port: int = 9876,
    recording_id: str | None = None,
    blueprint: rrb.Blueprint | None = None,
    in_place: bool = False,
) -> rr.RecordingStream:
    """A ``rerun.RecordingStream`` that saves to the .rrd file ``path`` (parents are created),
    with ``blueprint`` (default :func:`default_blueprint`) as its default blueprint.

    ``spawn``: also stream to a newly started Rerun Viewer on ``port``; skipped with a warning
    where there is no display or no viewer executable. ``serve``: also host a gRPC server on
    ``port`` (its URI is logged at INFO) for a viewer to connect to; not with ``spawn``. Close
    it with :func:`close_recording`. A recording stream is not picklable: make one per process.
    A path that cannot be written raises OSError naming it, before anything is recorded.

    The file sink writes a temporary file beside ``path`` (:mod:`hmenv.atomic`), which
    replaces ``path`` only when :func:`close_recording` keeps it: a recording cut off midway
    never overwrites an earlier one. ``in_place``: write ``path`` itself as the recording
    goes instead, so that a killed process leaves what was flushed (a long stream's choice).
    """
    if spawn and serve:
        raise ValueError("spawn, serve: choose one live viewer option")
    path = Path(path)
    tmp = path if in_place else atomic.temporary_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb"):  # the file sink only reports failures in its own thread
            pass
    except OSError as exc:
        raise OSError(f"path: cannot write the recording {str(path)!r}: {exc}") from exc
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    if not in_place:
        _FILES[rec] = (tmp, path)
    sinks: list[rr.FileSink | rr.GrpcSink | rr.GrpcServerSink] = [rr.FileSink(str(tmp))]
    if spawn and not _has_display():
        logger.warning("spawn: no display found, not starting a viewer; saving to %s", path)
    elif spawn:
        try:
            rec.spawn(port=port, connect=False)
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
        except Exception as exc:  # no viewer executable, port taken, ...
            logger.warning("spawn: could not start a viewer (%s); saving to %s", exc, path)
    if serve:
        try:
            server = rr.GrpcServerSink(port=port)
            sinks.append(server)
            logger.info("serving the recording at %s", server.uri)
        except Exception as exc:
            logger.warning("serve: could not start a server (%s); saving to %s", exc, path)
    rec.set_sinks(*sinks, default_blueprint=blueprint or default_blueprint())
    return rec


def close_recording(rec: rr.RecordingStream, timeout: float = 10.0, keep: bool = True) -> None:
    """Flush ``rec`` (at most ``timeout`` s for live sinks) and close it (writes the footer).

    A recording of :func:`open_recording` then replaces its file if ``keep``; otherwise its
    temporary file is removed and the file is left as it was.
    """
    try:
        rec.flush(timeout_sec=timeout)
    except RuntimeError as exc:  # a viewer that went away
        logger.warning("recording: could not flush every sink (%s)", exc)
    rec.disconnect()
    files = _FILES.pop(rec, None)
    if files is not None and keep:
        atomic.commit(*files)
    elif files is not None:
        files[0].unlink(missing_ok=True)


# --- morphing sequences ---------------------------------------------------------------------


def _chains(structure: Structure) -> list[np.ndarray]:
    """Node index runs to draw as strips: the whole chain for a beam, else one per element."""
    el = structure.elements
    if np.array_equal(el[1:, 0], el[:-1, 1]):
        return [np.concatenate([el[:, 0], el[-1:, 1]])]
    return list(el)


def _strips(chains: Sequence[np.ndarray], nodes: np.ndarray) -> list[np.ndarray]:
    """Strips (mm) of each frame of ``nodes`` (F, n_nodes, 3) m, frame-major."""
    return [frame[c] * SCALE for frame in nodes for c in chains]


def _arrow_anchors(
    elements: np.ndarray, segments: npt.ArrayLike | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node pairs (a, b) whose mean places each arrow, and the element whose M it shows.

    ``segments`` None: one arrow per element at its midpoint. Else (n_segments,) sizes of runs
    of consecutive elements: one arrow per segment at its middle, the middle element's
    midpoint for an odd size and the middle node for an even one.
    """
    if segments is None:
        return elements[:, 0], elements[:, 1], np.arange(elements.shape[0])
    sizes = np.asarray(segments, np.int64)
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    middle = elements[first + sizes // 2]
    odd = sizes % 2 == 1
    return middle[:, 0], np.where(odd, middle[:, 1], middle[:, 0]), first


def _colors(values: npt.ArrayLike) -> np.ndarray:
    """(n, 3) uint8 viridis colours of ``values`` in [0, 1]."""
    return (colormaps["viridis"](np.clip(values, 0.0, 1.0))[:, :3] * 255).astype(np.uint8)


def log_morph(
    rec: rr.RecordingStream,
    structure: Structure,
    design: Design,
    result: SimulationResult | SolverPath,
    targets: npt.ArrayLike | None = None,
    prefix: str = "morph",
    *,
    frame_timeline: str = "frame",
    step_timeline: str = "step",
    first_frame: int = 0,
    times: Mapping[str, int] | None = None,
    magnetization_scale: float | None = None,
    segments: npt.ArrayLike | None = None,
    styles: bool = True,
) -> int:
    """Log ``result.path`` (the morphing sequence of ``design`` on ``structure``) to ``rec``.

    Entities and timelines as in the module docstring; every frame is sent in one columnar
    call per entity, so the recording's time cursor (``rec.set_time``) is neither used nor
    changed.

    Args:
        result: a simulation result with a path, or the path itself.
        targets: (n_steps, n_nodes, 3) m target nodes per step, or None (no target, no error).
        frame_timeline: name of the frame timeline; frames are numbered from ``first_frame``.
        step_timeline: name of the field step's timeline.
        times: extra sequence timelines held constant over the sequence, e.g.
            ``{"generation": 7}``.
        magnetization_scale: |M| (A/m) that gets the longest arrow and the top colour; default
            the design's largest.
        segments: (n_segments,) sizes of the runs of consecutive elements that share one
            magnetization, to draw one arrow per segment; None draws one per element.
        styles: also log the static rows (view coordinates, series names); False when an
            earlier call under the same ``prefix`` logged them.

    Returns the number of frames logged (F = ``result.path.n_frames``).
    """
    path = result if isinstance(result, SolverPath) else result.path
    if path is None:
        raise ValueError("result: has no path; simulate with record_path=True")
    n = path.n_frames
    frames = first_frame + np.arange(n)

    def index(rows: slice | np.ndarray) -> list[rr.TimeColumn]:
        cols = [
            rr.TimeColumn(frame_timeline, sequence=frames[rows]),
            rr.TimeColumn(step_timeline, sequence=path.step[rows]),
        ]
        if path.time is not None:
            cols.append(rr.TimeColumn("sim_time", duration=path.time[rows]))
        cols += [
            rr.TimeColumn(name, sequence=np.full(len(frames[rows]), value))
            for name, value in (times or {}).items()
        ]
        return cols

    every = slice(None)
    chains = _chains(structure)
    el = structure.elements
    lengths = structure.element_lengths()
    radius = 0.5 * SCALE * float(np.mean(structure.thickness))
    if styles:
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.send_columns(
        f"{prefix}/beam",
        index(every),
        rr.LineStrips3D.columns(
            strips=_strips(chains, path.nodes),
            radii=np.full(n * len(chains), radius, np.float32),
            colors=np.tile(np.array(BEAM_COLOR, np.uint8), (n * len(chains), 1)),
        ).partition(np.full(n, len(chains))),
    )

    # Magnetization R M at each element's (or segment's) deformed midpoint, R the mean of the
    # rotations of the two anchor nodes.
    a, b, shown = _arrow_anchors(el, segments)
    m = design.magnetization[shown]
    m_norm = np.linalg.norm(m, axis=1)
    m_ref = float(magnetization_scale or m_norm.max() or 1.0)
    rot = 0.5 * (path.rotations[:, a] + path.rotations[:, b])
    vec = np.einsum("feij,ej->fei", rot, m)
    vec *= (m_norm / np.maximum(np.linalg.norm(vec, axis=-1), 1e-300))[..., None]
    arrow = ARROW_ELEMENTS * SCALE * float(lengths.mean())
    vec *= arrow / m_ref
    mid = 0.5 * (path.nodes[:, a] + path.nodes[:, b]) * SCALE
    n_arrows = len(shown)
    rec.send_columns(
        f"{prefix}/magnetization",
        index(every),
        rr.Arrows3D.columns(
            vectors=(vec.reshape(-1, 3)),
            origins=(mid - 0.5 * vec).reshape(-1, 3),
            colors=np.tile(_colors(m_norm / m_ref), (n, 1)),
            radii=np.full(n * n_arrows, 0.04 * arrow, np.float32),
        ).partition(np.full(n, n_arrows)),
    )

    # The applied field, centred beside the clamp, against the structure's extent.
    extent = SCALE * float(lengths.sum())
    b_ref = float(np.linalg.norm(design.fields, axis=1).max() or 1.0)
    b_vec = path.fields / b_ref * FIELD_ARROW_LENGTH * extent
    ref = structure.nodes * SCALE
    anchor = np.array([ref[:, 0].min() - FIELD_ARROW_LENGTH * extent, *ref[:, 1:].mean(axis=0)])
    rec.send_columns(
        f"{prefix}/field",
        index(every),
        rr.Arrows3D.columns(
            vectors=b_vec,
            origins=anchor - 0.5 * b_vec,
            colors=np.tile(np.array(FIELD_COLOR, np.uint8), (n, 1)),
            radii=np.full(n, 0.02 * FIELD_ARROW_LENGTH * extent, np.float32),
            labels=[
                f"B = ({b[0]:.1f}, {b[1]:.1f}, {b[2]:.1f}) mT" for b in millitesla(path.fields)
            ],
        ),
    )
    if styles:
        rec.log(f"{prefix}/load", rr.SeriesLines(names="load λ"), static=True)
    rec.send_columns(f"{prefix}/load", index(every), rr.Scalars.columns(scalars=path.load))

    if targets is not None:
        target_nodes = np.asarray(targets, float)
        error = relative_error(path.nodes, target_nodes[path.step])
        if styles:
            rec.log(f"{prefix}/error", rr.SeriesLines(names="node error (Eq. 14)"), static=True)
        rec.send_columns(f"{prefix}/error", index(every), rr.Scalars.columns(scalars=error))
        first = np.flatnonzero(np.r_[True, np.diff(path.step) != 0])
        shown_targets = target_nodes[path.step[first]]
        n_nodes = shown_targets.shape[1]
        rec.send_columns(
            f"{prefix}/target",
            index(first),
            [
                *rr.LineStrips3D.columns(
                    strips=_strips(chains, shown_targets),
                    radii=np.full(len(first) * len(chains), 0.3 * radius, np.float32),
                    colors=np.tile(np.array(TARGET_COLOR, np.uint8), (len(first) * len(chains), 1)),
                ).partition(np.full(len(first), len(chains))),
                *rr.Points3D.columns(
                    positions=shown_targets.reshape(-1, 3) * SCALE,
                    radii=np.full(len(first) * n_nodes, 0.6 * radius, np.float32),
                    colors=np.tile(np.array(TARGET_COLOR, np.uint8), (len(first) * n_nodes, 1)),
                ).partition(np.full(len(first), n_nodes)),
            ],
        )
    return n


# --- searches -------------------------------------------------------------------------------


def _log_search_styles(rec: rr.RecordingStream, prefix: str) -> None:
    rec.log(f"{prefix}/best_error", rr.SeriesLines(names="best error", widths=2.0), static=True)
    rec.log(f"{prefix}/mean_error", rr.SeriesLines(names="mean error"), static=True)
    rec.log(
        f"{prefix}/population",
        rr.SeriesPoints(colors=POPULATION_COLOR, marker_sizes=1.5),
        static=True,
    )


def _send_search(
    rec: rr.RecordingStream,
    prefix: str,
    generations: Sequence[int],
    evaluations: Sequence[int],
    best: Sequence[float],
    mean: Sequence[float],
    populations: Sequence[np.ndarray] | None = None,
) -> None:
    """One row per generation: best-so-far and mean errors, and optionally the population's."""
    index = [
        rr.TimeColumn("generation", sequence=generations),
        rr.TimeColumn("evaluations", sequence=evaluations),
    ]
    rec.send_columns(f"{prefix}/best_error", index, rr.Scalars.columns(scalars=best))
    rec.send_columns(f"{prefix}/mean_error", index, rr.Scalars.columns(scalars=mean))
    if populations is not None:
        sizes = [len(p) for p in populations]
        rec.send_columns(
            f"{prefix}/population",
            index,
            rr.Scalars.columns(scalars=np.concatenate(populations)).partition(sizes),
        )


def write_training_rrd(path: str | os.PathLike[str], curve: Sequence[dict]) -> Path:
    """A recording of an amortised designer's training curve (:mod:`hmenv.amortized`): the
    median error of the training batches and of the validation targets, on the timelines
    ``step`` and ``evaluations`` (forward solves); a point's None is left out."""
    rec = open_recording(path, blueprint=rrb.Blueprint(rrb.TimeSeriesView(origin="training")))
    try:
        for key in ("train_median", "validation_median"):
            points = [p for p in curve if p[key] is not None]
            index = [
                rr.TimeColumn("step", sequence=[p["step"] for p in points]),
                rr.TimeColumn("evaluations", sequence=[p["solves"] for p in points]),
            ]
            rec.log(f"training/{key}", rr.SeriesLines(names=key.replace("_", " ")), static=True)
            scalars = [p[key] for p in points]
            rec.send_columns(f"training/{key}", index, rr.Scalars.columns(scalars=scalars))
    except BaseException:
        close_recording(rec, keep=False)
        raise
    close_recording(rec)
    return Path(path)


def log_search(
    rec: rr.RecordingStream,
    generation: int,
    errors: npt.ArrayLike | None,
    best_error: float,
    mean_error: float,
    n_evaluations: int,
    prefix: str = "search",
) -> None:
    """Log one generation of a search: ``errors`` (n,) of its designs (or None), the best error
    so far, the generation's mean error and the solves so far (timelines ``generation`` and
    ``evaluations``)."""
    _log_search_styles(rec, prefix)
    pop = None if errors is None else [np.asarray(errors, float).ravel()]
    _send_search(rec, prefix, [generation], [n_evaluations], [best_error], [mean_error], pop)


class SearchRecorder:
    """A search callback that records it: ``agent.run(task, budget, seed, callback=recorder)``.

    Called as ``recorder(generation, X, errors, state)`` with X (n, d) normalised designs in
    [-1, 1] and their errors (n,); returns None (never stops the search). Rows are buffered
    and sent every ``flush_interval`` s; call :meth:`close` at the end.

    Args:
        rec: a ``rerun.RecordingStream``.
        task: the :class:`hmenv.tasks.Task` being searched.
        every: log the scalars (and population) of every ``every``-th generation.
        log_population: log each logged generation's errors as points.
        log_best_morph: when the best improves, re-simulate it (``solver``) and log its morph
            under ``prefix/best``.
        log_evaluations: re-simulate and log every evaluated design's morph under
            ``prefix/evaluations`` (timelines ``evaluation``, ``evaluation_frame``): one extra
            solve per evaluation, so off by default and exempt from ``max_overhead``.
        max_overhead: largest share of the search's own wall time the best-morph logging may
            take (default 0.03); a best that must wait is logged at the next chance or by
            :meth:`close`. None logs every improvement at once.
        solver: forward solver of the re-simulations.
        prefix: entity path prefix.
        flush_interval: s between sends of the buffered per-generation rows.
        gradient: the search descends on gradients, so the warm-up compiles the adjoint too.

    Attributes: ``best_error``, ``best_x`` (d,), ``n_evaluations``, ``overhead`` (s spent in
    the callback). Making a recorder that re-simulates warms the solver up first
    (:func:`hmenv.physics.warm_up`), so that loading it is not charged to the search.
    :meth:`close` returns the solve of ``best_x`` it logged, so that a caller need not solve
    the winner again.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        task: Task,
        every: int = 1,
        log_population: bool = True,
        log_best_morph: bool = True,
        log_evaluations: bool = False,
        *,
        max_overhead: float | None = 0.03,
        solver: str = "static",
        prefix: str = "search",
        flush_interval: float = 0.5,
        gradient: bool = False,
    ) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every: expected an int >= 1, got {every!r}")
        if max_overhead is not None and not max_overhead > 0:
            raise ValueError(
                f"max_overhead: expected a positive fraction or None, got {max_overhead!r}"
            )
        self.rec, self.task, self.every, self.prefix = rec, task, every, prefix
        self.log_population, self.log_best_morph = log_population, log_best_morph
        self.log_evaluations, self.max_overhead = log_evaluations, max_overhead
        self.solver, self.flush_interval = solver, flush_interval
        self.best_error: float = np.inf
        self.best_x: np.ndarray | None = None
        self.n_evaluations = 0
        self.overhead = 0.0
        self._calls = 0
        # generation, evaluations, best, mean, population
        self._rows: tuple[list[int], list[int], list[float], list[float], list[np.ndarray]] = (
            [],
            [],
            [],
            [],
            [],
        )
        self._pending: tuple[int, int] | None = None  # (generation, evaluations) of a best
        self._morph_cost = 0.0
        self._frames = {"best_frame": 0, "evaluation_frame": 0}
        self._best_solution: Solution | None = None
        if log_best_morph or log_evaluations:  # load the compiled solver before the clock starts
            warm_up(solver, gradient)
        self._start = self._last_flush = time.perf_counter()
        _log_search_styles(rec, prefix)

    def __call__(
        self,
        generation: int,
        X: npt.ArrayLike,
        errors: npt.ArrayLike,
        state: Mapping[str, Any] | None = None,
    ) -> None:
        t0 = time.perf_counter()
        errs = np.array(errors, dtype=float).ravel()  # a copy: agents may reuse their arrays
        if errs.size == 0:
            return
        designs = np.asarray(X, float).reshape(errs.size, -1)
        if self.log_evaluations:
            for k, x in enumerate(designs):
                self._log_morph(
                    x, "evaluations", "evaluation_frame", evaluation=self.n_evaluations + k
                )
        self.n_evaluations = solves_after(state, self.n_evaluations, errs.size)
        i = int(np.argmin(errs))
        if errs[i] < self.best_error:
            self.best_error, self.best_x = float(errs[i]), designs[i].copy()
            if self.log_best_morph:
                self._pending = (int(generation), self.n_evaluations)
        if self._calls % self.every == 0:
            generations, evaluations, best, mean, populations = self._rows
            generations.append(int(generation))
            evaluations.append(self.n_evaluations)
            best.append(self.best_error)
            mean.append(float(errs.mean()))
            populations.append(errs)
        self._calls += 1
        now = time.perf_counter()
        if self._pending is not None and self._may_spend(now, now - t0):
            self._log_best()
        if now - self._last_flush >= self.flush_interval:
            self._flush()
        self.overhead += time.perf_counter() - t0

    def close(self) -> Solution | None:
        """Send the buffered rows and the last best's morph if it is still waiting; return the
        solve (with its path) of ``best_x`` that was logged, or None if none was."""
        self._flush()
        if self._pending is not None:
            self._log_best()
        return self._best_solution

    def _may_spend(self, now: float, current: float) -> bool:
        if self.max_overhead is None:
            return True
        spent = self.overhead + current
        return spent + self._morph_cost <= self.max_overhead * (now - self._start - spent)

    def _log_morph(self, x: np.ndarray, name: str, frame_timeline: str, **times: int) -> Solution:
        design = self.task.space.decode(x)
        solution = self.task.solve(design, self.solver)
        self._frames[frame_timeline] += log_morph(
            self.rec,
            self.task.structure,
            design,
            solution.result,
            self.task.targets,
            f"{self.prefix}/{name}",
            frame_timeline=frame_timeline,
            first_frame=self._frames[frame_timeline],
            times=times,
            magnetization_scale=self.task.space.magnetization.max_magnitude,
        )
        return solution

    def _log_best(self) -> None:
        assert self._pending is not None and self.best_x is not None  # a best is waiting
        t0 = time.perf_counter()
        generation, evaluations = self._pending
        self._best_solution = self._log_morph(
            self.best_x, "best", "best_frame", generation=generation, evaluations=evaluations
        )
        self._pending = None
        self._morph_cost = time.perf_counter() - t0

    def _flush(self) -> None:
        generations, evaluations, best, mean, pops = self._rows
        if generations:
            _send_search(
                self.rec,
                self.prefix,
                generations,
                evaluations,
                best,
                mean,
                pops if self.log_population else None,
            )
        for row in self._rows:
            row.clear()
        self._last_flush = time.perf_counter()


# --- reinforcement learning -----------------------------------------------------------------


def log_episode(
    rec: rr.RecordingStream, episode: npt.ArrayLike, error: npt.ArrayLike, prefix: str = "rl"
) -> None:
    """Log the error of one episode, or of several at once (``episode`` (E,) int, ``error``
    (E,)), as ``prefix/episode_error`` on the timeline ``episode``."""
    episodes = np.atleast_1d(np.asarray(episode, np.int64))
    errors = np.atleast_1d(np.asarray(error, float))
    if episodes.shape != errors.shape or episodes.ndim != 1:
        raise ValueError(
            f"error: expected the shape of episode {episodes.shape}, got {errors.shape}"
        )
    rec.send_columns(
        f"{prefix}/episode_error",
        [rr.TimeColumn("episode", sequence=episodes)],
        rr.Scalars.columns(scalars=errors),
    )


def log_env_episode(
    rec: rr.RecordingStream,
    task: Task,
    info: Mapping[str, Any],
    reward: float,
    episode: int,
    prefix: str = "env",
    first_frame: int = 0,
    *,
    styles: bool = True,
) -> int:
    """Log one finished episode of ``HardMagBeam-v0`` (entities in the module docstring).

    Args:
        task: the env's :class:`hmenv.tasks.Task`.
        info: the episode's step info, taken with the env's ``record_path`` on: it holds
            ``path`` and ``targets`` besides the decoded design, ``step_errors`` and the flags.
        reward: the reward the step returned.
        episode: the episode's index (timeline ``episode``).
        first_frame: number of the episode's first frame on the timeline ``frame``.
        styles: also log the static rows, as in :func:`log_morph`.

    Returns the number of frames logged.
    """
    path = info.get("path")
    if path is None:
        raise ValueError("info: has no path; set the env's record_path before its step")
    design = Design(info["magnetization"], info["fields"], info["shear_modulus"])
    n = log_morph(
        rec,
        task.structure,
        design,
        path,
        info["targets"],
        prefix,
        step_timeline="field_step",
        first_frame=first_frame,
        times={"episode": episode},
        magnetization_scale=task.space.magnetization.max_magnitude,
        segments=task.space.segments,
        styles=styles,
    )
    n_steps = design.n_steps
    steps = np.arange(n_steps)
    step_frames = first_frame + np.minimum(np.searchsorted(path.step, steps), max(n - 1, 0))
    per_step = [
        rr.TimeColumn("episode", sequence=np.full(n_steps, episode)),
        rr.TimeColumn("field_step", sequence=steps),
        rr.TimeColumn("frame", sequence=step_frames),
    ]
    if styles:
        rec.log(f"{prefix}/reward", rr.SeriesLines(names="reward"), static=True)
        rec.log(f"{prefix}/step_error", rr.SeriesPoints(names="step error (Eq. 14)"), static=True)
        rec.log(
            f"{prefix}/action/field",
            rr.SeriesPoints(names=["Bx (mT)", "By (mT)", "Bz (mT)"]),
            static=True,
        )
        for flag in ENV_FLAGS:
            rec.log(f"{prefix}/flags/{flag}", rr.SeriesPoints(names=flag), static=True)
    rec.send_columns(
        f"{prefix}/reward",
        [
            rr.TimeColumn("episode", sequence=[episode]),
            rr.TimeColumn("frame", sequence=[first_frame]),
        ],
        rr.Scalars.columns(scalars=[float(reward)]),
    )
    rec.send_columns(
        f"{prefix}/step_error",
        per_step,
        rr.Scalars.columns(scalars=np.asarray(info["step_errors"], float)),
    )
    rec.send_columns(
        f"{prefix}/action/field",
        per_step,
        rr.Scalars.columns(scalars=(design.fields / MILLITESLA).ravel()).partition(
            np.full(n_steps, 3)
        ),
    )
    for flag in ENV_FLAGS:
        if flag in info:
            values = np.broadcast_to(np.asarray(info[flag], float), (n_steps,))
            rec.send_columns(f"{prefix}/flags/{flag}", per_step, rr.Scalars.columns(scalars=values))
    return n
