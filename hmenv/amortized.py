"""Amortised inverse design: a network from target shapes to designs, trained through the solver.

A :class:`DesignNetwork` maps a target (the nodes of every field step, over the beam length) to
a design vector in [-1, 1]^d in one forward pass. :func:`train` fits it by gradient descent on
the solved error itself: each step proposes designs for a batch of targets, solves them and
back-propagates the task's Eq. 17 error through the exact adjoint (:mod:`hmenv.torch`, with the
straight-through gradient on set coordinates). No design labels are needed, and a target may
have many designs that fit it: the network learns one of them.

The targets come from a *family*: ``"planted"`` (the solved shapes of designs drawn uniformly
from the task's space, :func:`hmenv.planted.planted_targets`, so the optimum is 0) or a curve
family of :data:`hmenv.targets.FAMILIES`. The training budget counts every forward solve: the
planted targets drawn, the training batches and the validation checks.

A training run writes into one folder, which it locks (:mod:`hmenv.folderlock`):
``settings.json``, ``pool.npz`` (the training targets), ``checkpoint.pt`` (every
``checkpoint_every`` steps and on an interruption; a rerun resumes from it),
``curve.json``, ``training.png`` and ``training.rrd`` (the curve), and when done ``designer.pt``
and ``designer.json``. :func:`load` reads a finished folder::

    designer = hmenv.amortized.load("runs/table3-designer")
    x = designer.propose(targets)  # (B, n_steps, n_nodes, 3) m -> (B, d) in [-1, 1]
"""

from __future__ import annotations

import dataclasses
import io
import json
import logging
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .extras import TORCH

try:
    import torch
except ImportError as exc:  # without the torch extra
    raise ImportError(f"hmenv.amortized {TORCH} ({exc})") from exc

from . import atomic
from . import torch as hmtorch
from .folderlock import FolderLock
from .planted import planted_targets
from .targets import FAMILIES, sample_targets
from .tasks import Task
from .validation import check_cost, finite_array

log = logging.getLogger(__name__)

#: The generator seed of held-out planted targets (:func:`held_out_targets`); training refuses
#: it, so a held-out target is never a training one.
HELD_OUT_SEED = 2_147_483_647
FAMILY_NAMES = ("planted", *FAMILIES)
LOSSES = ("log", "mean")


@dataclass(frozen=True)
class TrainSettings:
    """How :func:`train` fits a designer (JSON-ready; written to ``settings.json``).

    Attributes:
        family: where the targets come from (:data:`FAMILY_NAMES`).
        train_solves: forward solves of the whole run: targets drawn (planted), training
            batches and validation checks.
        batch: targets per training step.
        pool_share: the share of ``train_solves`` spent drawing the training targets.
        validation: targets of the pool held back to check the network as it trains.
        validate_every: training steps between checks (and points of the curve).
        hidden: widths of the hidden layers.
        learning_rate: Adam's, decayed along a cosine to 5 % of it.
        seed: the seed of the targets' generator and of the network's initial weights
            (not :data:`HELD_OUT_SEED`).
        checkpoint_every: training steps between checkpoints.
        warmup_epochs: planted family only: epochs of regression onto the pool's own designs
            before the solver's error takes over (no solves; 0: none). It starts the network
            in the basin of a design that fits each target exactly.
        loss: what each step descends on: ``"log"``, the mean over the batch of the log of
            each target's error (every target's relative improvement counts alike, so the
            median falls), or ``"mean"``, the mean error.
    """

    family: str = "planted"
    train_solves: int = 120_000
    batch: int = 64
    pool_share: float = 0.2
    validation: int = 64
    validate_every: int = 50
    hidden: tuple[int, ...] = (256, 256, 256)
    learning_rate: float = 2e-3
    seed: int = 0
    checkpoint_every: int = 50
    loss: str = "log"
    warmup_epochs: int = 30

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise ValueError(f"loss: expected one of {LOSSES}, got {self.loss!r}")
        if self.family not in FAMILY_NAMES:
            raise ValueError(f"family: expected one of {FAMILY_NAMES}, got {self.family!r}")
        for name in ("train_solves", "batch", "validation", "validate_every", "checkpoint_every"):
            _check_int(name, getattr(self, name), 1)
        _check_int("seed", self.seed, 0)
        _check_int("warmup_epochs", self.warmup_epochs, 0)
        if self.seed == HELD_OUT_SEED:
            raise ValueError(f"seed: {HELD_OUT_SEED} is the held-out targets' seed")
        if not (_is_real(self.pool_share) and 0 < self.pool_share < 1):
            raise ValueError(f"pool_share: expected a number in (0, 1), got {self.pool_share!r}")
        if not (_is_real(self.learning_rate) and 0 < self.learning_rate <= 1):
            raise ValueError(
                f"learning_rate: expected a number in (0, 1], got {self.learning_rate!r}"
            )
        hidden = tuple(self.hidden)
        if not hidden or any(isinstance(h, bool) or not isinstance(h, int) for h in hidden):
            raise ValueError(f"hidden: expected a tuple of ints, got {self.hidden!r}")
        if not all(1 <= h <= 4096 for h in hidden):
            raise ValueError(f"hidden: each width must be in [1, 4096], got {self.hidden!r}")
        object.__setattr__(self, "hidden", hidden)

    @property
    def pool_size(self) -> int:
        """Training targets drawn (the validation ones among them)."""
        return max(int(self.train_solves * self.pool_share), self.batch + self.validation)

    @property
    def steps(self) -> int:
        """Training steps: the solves left after drawing the pool, less the validation."""
        pool_cost = self.pool_size if self.family == "planted" else 0
        per_step = self.batch + self.validation / self.validate_every
        left = self.train_solves - pool_cost - 2 * self.validation  # the first and last checks
        return max(int(left / per_step), 0)


def _is_real(value: Any) -> bool:
    """A finite int or float, not a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name}: expected an int >= {low}, got {value!r}")


#: :func:`coordinate_kinds`: a coordinate in an interval, an angle, and a magnitude that an
#: angle of the same segment follows.
INTERVAL, ANGLE, MAGNITUDE = 0, 1, 2


class DesignNetwork(torch.nn.Module):
    """Target features (B, n_inputs) -> design vector (B, d) in [-1, 1]: an MLP with SiLU.

    Its last layer gives each coordinate one output, by kind (:func:`coordinate_kinds`). An
    interval coordinate is its output's tanh. A magnitude and the angle after it come from
    their two outputs as a vector (a, b) in polar form, the magnitude's u = 2 tanh|(a, b)| - 1
    and the angle atan2(b, a): a magnetization's Cartesian components, in which the torque
    that bends the beam is linear. An angle on its own takes a second output as its sine.
    Angles never sit at a saturated end (u = -1 and u = 1 are one design).
    """

    magnitude: torch.Tensor  # (k,) int: the magnitudes that an angle follows
    paired: torch.Tensor  # (k,) int: their angles
    lone: torch.Tensor  # (j,) int: the other angles

    def __init__(self, n_inputs: int, kinds: np.ndarray, hidden: tuple[int, ...]):
        super().__init__()
        kinds = np.asarray(kinds, np.int64)
        magnitude = np.flatnonzero(kinds == MAGNITUDE)
        paired = magnitude + 1
        lone = np.setdiff1d(np.flatnonzero(kinds == ANGLE), paired)
        for name, index in (("magnitude", magnitude), ("paired", paired), ("lone", lone)):
            self.register_buffer(name, torch.as_tensor(index))
        widths = (n_inputs, *hidden)
        layers: list[torch.nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:], strict=True):
            layers += [torch.nn.Linear(a, b), torch.nn.SiLU()]
        layers.append(torch.nn.Linear(widths[-1], len(kinds) + len(lone)))
        self.body = torch.nn.Sequential(*layers)
        self.dimension = len(kinds)

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        out = self.body(inputs)
        d = self.dimension
        u = torch.tanh(out[:, :d]).clone()
        a, b = out[:, self.magnitude], out[:, self.paired]
        u[:, self.magnitude] = 2.0 * torch.tanh(torch.sqrt(a * a + b * b + 1e-12)) - 1.0
        u[:, self.paired] = _angle_coordinate(a, b)
        u[:, self.lone] = _angle_coordinate(out[:, self.lone], out[:, d:])
        return u

    def outputs_of(self, u: torch.Tensor) -> torch.Tensor:
        """Last-layer outputs (B, n_outputs) that give the design vectors ``u`` (B, d): the
        inverse of the head (a magnitude's vector of unit norm at u = 0; u within 1e-3 of an
        interval's end taken there)."""
        d = self.dimension
        u = u.clamp(-1.0 + 1e-3, 1.0 - 1e-3)
        out = torch.zeros(u.shape[0], d + len(self.lone), dtype=u.dtype)
        out[:, :d] = torch.atanh(u)
        theta = torch.pi * (u[:, self.paired] + 1.0)
        radius = torch.atanh((u[:, self.magnitude] + 1.0) / 2.0)
        out[:, self.magnitude] = radius * torch.cos(theta)
        out[:, self.paired] = radius * torch.sin(theta)
        lone = torch.pi * (u[:, self.lone] + 1.0)
        out[:, self.lone], out[:, d:] = torch.cos(lone), torch.sin(lone)
        return out


def _angle_coordinate(cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """u = θ / π - 1 of the angle θ = atan2(sin, cos) in [0, 2π) (:mod:`hmenv.spaces`)."""
    return torch.remainder(torch.atan2(sin, cos), 2 * math.pi) / math.pi - 1.0


@dataclass(frozen=True, eq=False)
class AmortizedDesigner:
    """A trained :class:`DesignNetwork` with what it was trained for.

    Attributes:
        network: the network (float32, evaluation mode).
        meta: ``designer.json``: the task's name, dimension, labels, target shape, length and
            elements (for :func:`features`), the settings and the training summary.
    """

    network: DesignNetwork
    meta: dict

    @property
    def dimension(self) -> int:
        return int(self.meta["dimension"])

    @property
    def target_shape(self) -> tuple[int, ...]:
        return tuple(self.meta["target_shape"])

    def propose(self, targets: np.ndarray) -> np.ndarray:
        """Design vectors (B, d) in [-1, 1] for ``targets`` (B, n_steps, n_nodes, 3) m."""
        t = finite_array("targets", targets, (None, *self.target_shape))
        with torch.no_grad():
            u = self.network(features(t, float(self.meta["length"]), self.meta["elements"]))
        return u.double().numpy()

    def check_task(self, task: Task) -> None:
        """ValueError naming ``task`` unless the designer was trained for its design space."""
        if task.dimension != self.dimension or task.targets.shape != self.target_shape:
            raise ValueError(
                f"task: {task.name!r} has d = {task.dimension} and targets "
                f"{task.targets.shape}; the designer was trained for {self.meta['task']!r} "
                f"(d = {self.dimension}, targets {self.target_shape})"
            )


def features(targets: np.ndarray, length: float, elements: np.ndarray) -> torch.Tensor:
    """(B, n_features) float32 network inputs of targets (B, n_steps, n_nodes, 3) m: the
    nodes over the structure's length and each element's unit tangent (``elements``:
    (n_elements, 2) node indices), per step."""
    pairs = np.asarray(elements, np.int64)
    chords = targets[..., pairs[:, 1], :] - targets[..., pairs[:, 0], :]
    tangents = chords / np.linalg.norm(chords, axis=-1, keepdims=True)
    flat = [(targets / length).reshape(len(targets), -1), tangents.reshape(len(targets), -1)]
    return torch.from_numpy(np.concatenate(flat, axis=1).astype(np.float32))


def n_features(target_shape: tuple[int, ...], n_elements: int) -> int:
    """The length of a row of :func:`features`."""
    n_steps, n_nodes, _ = target_shape
    return 3 * n_steps * (n_nodes + n_elements)


def coordinate_kinds(task: Task) -> np.ndarray:
    """(d,) int, each coordinate's kind for :class:`DesignNetwork`: :data:`ANGLE` (labelled
    ``theta`` or ``azimuth``: u = -1 and u = 1 decode to one design), :data:`MAGNITUDE` (an
    ``|M|`` or ``|B|`` that an angle of its segment or field step follows) or
    :data:`INTERVAL`."""
    parts = [label.rsplit(".", 1) for label in task.space.labels]
    kinds = np.full(len(parts), INTERVAL)
    for j, (owner, name) in enumerate(parts):
        if name in ("theta", "azimuth"):
            kinds[j] = ANGLE
            if j and parts[j - 1][0] == owner and parts[j - 1][1] in ("|M|", "|B|"):
                kinds[j - 1] = MAGNITUDE
    return kinds


def held_out_targets(task: Task, n: int = 200) -> np.ndarray:
    """``n`` planted targets (n, n_steps, n_nodes, 3) m from :data:`HELD_OUT_SEED`, a generator
    no training run uses."""
    return planted_targets(task, n, HELD_OUT_SEED).targets


def draw_pool(task: Task, settings: TrainSettings) -> dict[str, np.ndarray]:
    """The training targets of ``settings``' family: ``targets`` (pool_size, n_steps, n_nodes,
    3) m, and for the planted family ``designs`` (pool_size, d), the design of each."""
    n, seed = settings.pool_size, settings.seed
    if settings.family == "planted":
        planted = planted_targets(task, n, seed, force=True)
        return {"targets": planted.targets, "designs": planted.x}
    rng = np.random.default_rng(seed)
    args = (task.n_steps, task.length, task.structure.n_elements, (settings.family,))
    return {"targets": np.stack([sample_targets(rng, *args)[0] for _ in range(n)])}


@dataclass
class _Run:
    """The state of a training run: what a checkpoint holds."""

    network: DesignNetwork
    optimizer: torch.optim.Optimizer
    schedule: torch.optim.lr_scheduler.LRScheduler
    rng: np.random.Generator
    log_loss: bool = True
    step: int = 0
    solves: int = 0
    curve: list[dict] = dataclasses.field(default_factory=list)

    def state(self) -> dict:
        return {
            "network": self.network.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "schedule": self.schedule.state_dict(),
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "step": self.step,
            "solves": self.solves,
            "curve": self.curve,
        }

    def restore(self, state: dict) -> None:
        self.network.load_state_dict(state["network"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.schedule.load_state_dict(state["schedule"])
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.step, self.solves, self.curve = state["step"], state["solves"], state["curve"]


def _save_torch(obj: Any, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic.write_bytes(path, buffer.getvalue())


def _proposal_errors(
    task: Task, network: DesignNetwork, targets: np.ndarray
) -> tuple[torch.Tensor, torch.Tensor]:
    """The network's proposals (B, d) for ``targets`` and their solved errors (B,), both
    differentiable (NaN where a solve did not converge)."""
    u = network(features(targets, task.length, task.structure.elements))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # non-converged rows are NaN: masked
        err = hmtorch.error(task, u, torch.from_numpy(targets).float(), straight_through=True)
    return u, err


def _descend(run: _Run, task: Task, targets: np.ndarray) -> float:
    """One Adam step on the mean solved error of a batch; returns the batch's median error.

    Rows without an error (not converged) or a gradient (a jump, an unstable state) are left
    out of the step."""
    u, err = _proposal_errors(task, run.network, targets)
    ok = torch.isfinite(err)
    run.optimizer.zero_grad()
    if ok.any():
        loss = err[ok].clamp_min(1e-6).log().mean() if run.log_loss else err[ok].mean()
        (grad_u,) = torch.autograd.grad(loss, u, retain_graph=True)
        grad_u = torch.where(torch.isfinite(grad_u), grad_u, torch.zeros_like(grad_u))
        u.backward(grad_u)
        torch.nn.utils.clip_grad_norm_(run.network.parameters(), 1.0)
        run.optimizer.step()
    run.schedule.step()
    return float(torch.nanmedian(err.detach())) if ok.any() else math.nan


def _regress(
    run: _Run, task: Task, targets: np.ndarray, designs: np.ndarray, settings: TrainSettings
) -> None:
    """The warm-up: ``warmup_epochs`` of mean-squared regression of the network's last-layer
    outputs onto those of the designs (:meth:`DesignNetwork.outputs_of`), in batches of 256,
    with an optimizer of its own; no solve."""
    network = run.network
    inputs = features(targets, task.length, task.structure.elements)
    wanted = network.outputs_of(torch.from_numpy(designs).float())
    optimizer = torch.optim.Adam(network.parameters(), lr=settings.learning_rate)
    for _ in range(settings.warmup_epochs):
        for batch in np.array_split(run.rng.permutation(len(targets)), max(len(targets) // 256, 1)):
            optimizer.zero_grad()
            loss = torch.mean((network.body(inputs[batch]) - wanted[batch]) ** 2)
            loss.backward()
            optimizer.step()


def train(
    task: Task,
    out: str | Path,
    settings: TrainSettings | None = None,
    *,
    force: bool = False,
    progress: Callable[[dict], None] | None = None,
) -> AmortizedDesigner:
    """Train a designer for ``task`` into the folder ``out``; returns it (also saved there).

    A folder holding a checkpoint of the same settings resumes from it; one of other settings
    is refused (ValueError naming ``out``). ``force``: train above ``COSTS["train_solves"]`` solves.
    ``progress(point)`` is called with each point of the curve (step, solves, train and
    validation median errors, seconds). The network runs on one torch thread (it is small;
    the solves use every core). Ctrl-C or SIGTERM (as the CLI raises it) saves a
    checkpoint first.
    """
    settings = TrainSettings() if settings is None else settings
    check_cost("train_solves", settings.train_solves, "train_solves", "forward solves", force)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a small network: threads only wait for each other
    try:
        with FolderLock(out):
            return _train_locked(task, out, settings, progress)
    finally:
        torch.set_num_threads(threads)


def _train_locked(task, out: Path, settings: TrainSettings, progress) -> AmortizedDesigner:
    wanted = {"task": task.name, **dataclasses.asdict(settings)}
    settings_path = out / "settings.json"
    if settings_path.exists():
        held = json.loads(settings_path.read_text())
        if held != json.loads(json.dumps(wanted)):
            raise ValueError(f"out: {out} holds a run of other settings ({settings_path})")
    else:
        atomic.write_text(settings_path, json.dumps(wanted, indent=1))
    pool_path = out / "pool.npz"
    if pool_path.exists():
        with np.load(pool_path) as f:
            drawn = dict(f)
    else:
        drawn = draw_pool(task, settings)
        with atomic.replacing(pool_path) as tmp, open(tmp, "wb") as f:
            np.savez(f, **drawn)  # type: ignore[arg-type]  # numpy's stub: **kwds as allow_pickle
    pool = drawn["targets"]
    validation, training = pool[: settings.validation], pool[settings.validation :]
    torch.manual_seed(settings.seed)
    n_in = n_features(task.targets.shape, task.structure.n_elements)
    network = DesignNetwork(n_in, coordinate_kinds(task), settings.hidden)
    optimizer = torch.optim.Adam(network.parameters(), lr=settings.learning_rate)
    total = max(settings.steps, 1)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda k: 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(k, total) / total))
    )
    rng = np.random.default_rng(settings.seed + 1)
    run = _Run(network, optimizer, schedule, rng, settings.loss == "log")
    run.solves = len(pool) if settings.family == "planted" else 0
    checkpoint = out / "checkpoint.pt"
    if "designs" in drawn and not checkpoint.exists():
        _regress(run, task, training, drawn["designs"][settings.validation :], settings)
    if checkpoint.exists():
        run.restore(torch.load(checkpoint, weights_only=False))
        log.info("resumed at step %d of %d", run.step, settings.steps)
    start = time.perf_counter() - (run.curve[-1]["seconds"] if run.curve else 0.0)

    def check(train_median: float | None) -> None:
        """Validate the network (its median error on the validation targets): a point of
        the curve."""
        with torch.no_grad():
            errors = _proposal_errors(task, network, validation)[1].numpy()
        run.solves += len(validation)
        point = {
            "step": run.step,
            "solves": run.solves,
            "train_median": train_median,
            "validation_median": float(np.nanmedian(errors)),
            "seconds": time.perf_counter() - start,
        }
        run.curve.append(point)
        if progress is not None:
            progress(point)

    try:
        if not run.curve:
            check(None)  # where the training starts (after the warm-up)
        while run.step < settings.steps:
            pick = run.rng.choice(len(training), min(settings.batch, len(training)), replace=False)
            train_median = _descend(run, task, training[pick])
            run.step += 1
            run.solves += len(pick)
            if run.step % settings.validate_every == 0 or run.step == settings.steps:
                check(train_median)
            if run.step % settings.checkpoint_every == 0:
                _save_torch(run.state(), checkpoint)
    except BaseException:
        _save_torch(run.state(), checkpoint)
        raise
    _save_torch(run.state(), checkpoint)
    return _finish(task, out, settings, run)


def _finish(task: Task, out: Path, settings: TrainSettings, run: _Run) -> AmortizedDesigner:
    """Write the trained designer and its curve into ``out``."""
    from .plotting import write_training_png
    from .rerun_log import write_training_rrd

    meta = {
        "task": task.name,
        "dimension": task.dimension,
        "labels": list(task.space.labels),
        "kinds": coordinate_kinds(task).tolist(),
        "target_shape": list(task.targets.shape),
        "length": task.length,
        "elements": task.structure.elements.tolist(),
        "settings": dataclasses.asdict(settings),
        "steps": run.step,
        "solves": run.solves,
        "seconds": run.curve[-1]["seconds"] if run.curve else 0.0,
        "validation_median": run.curve[-1]["validation_median"] if run.curve else None,
    }
    atomic.write_text(out / "curve.json", json.dumps(run.curve, indent=1))
    write_training_png(out / "training.png", run.curve, task.name)
    write_training_rrd(out / "training.rrd", run.curve)
    _save_torch(run.network.state_dict(), out / "designer.pt")
    atomic.write_text(out / "designer.json", json.dumps(meta, indent=1))
    run.network.eval()
    return AmortizedDesigner(run.network, meta)


def load(path: str | Path) -> AmortizedDesigner:
    """The designer that :func:`train` wrote into the folder ``path``."""
    path = Path(path)
    meta_path = path / "designer.json"
    if not meta_path.is_file():
        raise ValueError(f"path: {path} holds no trained designer (no designer.json)")
    meta = json.loads(meta_path.read_text())
    settings = meta["settings"]
    shape = meta["target_shape"]
    hidden = tuple(settings["hidden"])
    n_in = n_features(tuple(shape), len(meta["elements"]))
    network = DesignNetwork(n_in, np.asarray(meta["kinds"]), hidden)
    network.load_state_dict(torch.load(path / "designer.pt", weights_only=True))
    network.eval()
    return AmortizedDesigner(network, meta)
