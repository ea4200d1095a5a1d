"""Planted tasks: a random design's own equilibrium shape is the target, so the optimum is known.

``planted(seed, ...)`` draws a design vector ``planted_x`` uniformly from [-1, 1]^d (and, for
fixed fields, the field of each step), solves it with the static solver, and makes that shape
the target: ``task.evaluate(task.planted_x[None])`` is 0 (the same deterministic solve). The
difficulty is graded by the keyword arguments: the number of segments, of field steps, fixed
or designed fields, a planar (``hybrid``) or free 3-D (``free3d``) magnetization, and the beam.

**Rejection rule.** A draw is rejected, and the next one taken from the same generator, when

- a field step did not converge, or (with the default realizable physics) its equilibrium is
  not stable in 3-D or has left the x-z plane, so that every target is a planar state a real
  beam holds (in the planar idealisation, ``symmetry="planar"``, convergence is enough);
- a step is barely deformed: the straight, undeformed beam scores an Eq. 14 error below
  ``min_deflection`` (default 0.2 = 20 %) against that step's target, so every target of the
  report's ladder (10 % down to 0.1 %) needs a real search;
- with two or more steps, two consecutive steps' shapes are within ``min_deflection / 2`` of
  each other (Eq. 14 of one against the other), so each step asks for its own shape.

Draws come only from ``np.random.default_rng(seed)``: the same seed gives the same draw on every
machine. The solved targets, though, are floating-point results; :mod:`hmenv.suites` stores them
so that a suite's tasks are bit-identical everywhere.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field
from typing import NamedTuple, cast

import numpy as np

from .objective import relative_error
from .spaces import FieldAlong, FixedField, Free3D, Hybrid
from .targets import Graph
from .tasks import Task
from .validation import check_cost, finite_array

#: The beams of the paper a planted task can use: width, thickness (m) and the largest field
#: (T) drawn for it. ``cantilever``: Tables 1-4 (17.5 x 0.875 x 0.875 mm, 30 mT); ``gripper``:
#: Table 5's finger (0.4375 mm square, 100 mT); ``network-wall``: Table 6 (8.75 x 0.875 mm).
STRUCTURES = {
    "cantilever": {"width": 0.875e-3, "thickness": 0.875e-3, "max_field": 0.03},
    "gripper": {"width": 0.4375e-3, "thickness": 0.4375e-3, "max_field": 0.1},
    "network-wall": {"width": 8.75e-3, "thickness": 0.875e-3, "max_field": 0.03},
}
#: ``hybrid``: the paper's |M| in {0, 38, 76, 114} kA/m with θᴹ in the x-z plane (Eq. 16);
#: ``free3d``: |M| in [0, 114] kA/m in any direction.
DOMAINS = {"hybrid": Hybrid, "free3d": Free3D}
FIELDS = ("fixed", "designed")
#: Drawn fixed fields have |B| in [MIN_FIELD_SHARE, 1] x the structure's largest field.
MIN_FIELD_SHARE = 0.3
MAX_DRAWS = 200


@dataclass(frozen=True, eq=False)
class PlantedTask(Task):
    """A :class:`~hmenv.tasks.Task` whose targets are the solved shapes of ``planted_x``.

    Attributes (beyond Task's):
        planted_x: (d,) the planted design vector in [-1, 1]^d; its error is 0.
        spec: JSON-ready description of the draw (seed, keywords, the field specs, draws
            rejected), enough with ``planted_x`` and the targets to rebuild the task
            (:func:`from_dict`).
    """

    planted_x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    spec: dict = field(default_factory=dict)

    def __post_init__(self):
        super().__post_init__()
        x = finite_array("planted_x", self.planted_x, (self.dimension,))
        x.setflags(write=False)
        object.__setattr__(self, "planted_x", x)


def _field_specs(rng, fields, n_steps, max_field) -> list:
    """One spec per step: a fixed field drawn in the x-z plane, or a designed signed field
    along a drawn x-z direction with |B| <= ``max_field``."""
    specs: list[FixedField | FieldAlong] = []
    for _ in range(n_steps):
        angle = rng.uniform(0.0, 2.0 * np.pi)
        direction = (float(np.cos(angle)), 0.0, float(np.sin(angle)))
        if fields == "fixed":
            size = rng.uniform(MIN_FIELD_SHARE, 1.0) * max_field
            specs.append(FixedField(tuple(size * c for c in direction)))
        else:
            specs.append(FieldAlong(-max_field, max_field, direction))
    return specs


def _spec_to_json(spec) -> dict:
    if isinstance(spec, FixedField):
        return {"fixed": list(spec.field)}
    return {"along": [spec.low, spec.high, *spec.direction]}


def _spec_from_json(d: dict):
    if "fixed" in d:
        return FixedField(tuple(d["fixed"]))
    low, high, *direction = d["along"]
    return FieldAlong(low, high, tuple(direction))


def rejection(
    info: dict, straight: np.ndarray, min_deflection: float, planar: bool = False
) -> str | None:
    """Why a solved draw is rejected (see the module docstring), or None to accept it.

    ``info``: a step info of :meth:`~hmenv.tasks.Task.evaluate_detailed`; ``straight``:
    (n_nodes, 3) m, the undeformed beam's nodes; ``planar``: the draw was solved in the planar
    idealisation.
    """
    if not np.all(info["converged"]):
        return "not converged"
    if not planar and not (np.all(info["stable"]) and not np.any(info["left_plane"])):
        return "not stable in 3-D, or out of the plane"
    nodes = info["nodes"]
    if np.any(relative_error(straight, nodes) < min_deflection):
        return "barely deformed"
    if len(nodes) > 1 and np.any(relative_error(nodes[:-1], nodes[1:]) < min_deflection / 2):
        return "two consecutive steps alike"
    return None


def _check_choice(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name}: expected one of {tuple(choices)}, got {value!r}")


def planted(
    seed: int,
    *,
    domain: str = "hybrid",
    segments: int = 10,
    n_steps: int = 1,
    fields: str = "fixed",
    structure: str = "cantilever",
    min_deflection: float = 0.2,
    name: str | None = None,
    force: bool = False,
    **overrides,
) -> PlantedTask:
    """A planted task drawn from ``np.random.default_rng(seed)`` (rules in the module docstring).

    Args:
        seed: int >= 0.
        domain: ``"hybrid"`` (planar) or ``"free3d"`` (:data:`DOMAINS`).
        segments: magnetization segments (at most ``n_elements``, 20 by default).
        n_steps: field steps, >= 1.
        fields: ``"fixed"`` (drawn, not designed) or ``"designed"`` (a signed |B| along a drawn
            x-z direction, up to the structure's largest field).
        structure: a beam of :data:`STRUCTURES`.
        min_deflection: the degeneracy threshold of the rejection rule (Eq. 14, a fraction).
        name: the task's name (default ``planted-<seed>``).
        force: draw even if :data:`MAX_DRAWS` x ``n_steps`` exceeds
            ``COSTS["planted_solves"]`` (800: 4 field steps), where the rejection may solve
            every draw and then fail; otherwise ValueError before any solve.
        overrides: further keywords of :meth:`~hmenv.tasks.Task.custom` (``n_elements``,
            ``length``, ``symmetry`` where the solver takes it, ...).
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: expected an int >= 0, got {seed!r}")
    _check_choice("domain", domain, DOMAINS)
    _check_choice("fields", fields, FIELDS)
    _check_choice("structure", structure, STRUCTURES)
    for key, value in (("segments", segments), ("n_steps", n_steps)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{key}: expected an int >= 1, got {value!r}")
    what = f"field-step solves at most ({MAX_DRAWS} draws x {n_steps} steps)"
    check_cost("n_steps", MAX_DRAWS * n_steps, "planted_solves", what, force)
    if not (np.isfinite(min_deflection) and 0 < min_deflection < 1):
        raise ValueError(f"min_deflection: expected a number in (0, 1), got {min_deflection!r}")
    reserved = {"targets", "fields", "magnetization", "width", "thickness", "segments"}
    allowed = set(inspect.signature(Task.custom).parameters) - reserved - {"name", "description"}
    if set(overrides) - allowed:
        raise ValueError(
            f"overrides: {sorted(set(overrides) - allowed)} are set by planted or unknown; "
            f"allowed: {sorted(allowed)}"
        )
    beam = STRUCTURES[structure]
    keywords = {
        "domain": domain,
        "segments": int(segments),
        "n_steps": int(n_steps),
        "fields": fields,
        "structure": structure,
        "min_deflection": float(min_deflection),
        "overrides": overrides,
    }
    rng = np.random.default_rng(int(seed))
    for draw in range(MAX_DRAWS):
        specs = _field_specs(rng, fields, n_steps, beam["max_field"])
        spec = {"seed": int(seed), **keywords, "fields_specs": [_spec_to_json(s) for s in specs]}
        task = _build(spec, None, None, name or f"planted-{seed}")
        x = rng.uniform(-1.0, 1.0, task.dimension)
        _, (info,) = task.evaluate_detailed(x[None])
        planar = task.symmetry == "planar"
        if rejection(info, task.structure.nodes, min_deflection, planar) is None:
            spec["rejected_draws"] = draw
            return cast(PlantedTask, _build(spec, x, info["nodes"], task.name))
    raise ValueError(f"seed: no acceptable draw in {MAX_DRAWS} for seed {seed}; try another")


class PlantedTargets(NamedTuple):
    """Targets whose optimum is known: the solved shapes of designs of a task's own space.

    Attributes:
        x: (n, d) the design vectors in [-1, 1]^d; each one's error against its own row of
            ``targets`` is 0.
        targets: (n, n_steps, n_nodes, 3) m, their solved nodes (the task's own symmetry).
    """

    x: np.ndarray
    targets: np.ndarray


#: Draws :func:`planted_targets` takes in one batch solve, at most.
TARGET_CHUNK = 256


def planted_targets(task: Task, n: int, seed: int, *, force: bool = False) -> PlantedTargets:
    """``n`` planted targets of ``task``: designs drawn uniformly from [-1, 1]^d with
    ``np.random.default_rng(seed)``, solved with the task's own physics; a draw whose solve did
    not converge at every step is dropped and the next one taken.

    The family of the amortised designer (:mod:`hmenv.amortized`) and of the goal-conditioned
    environment. Costs about ``n x n_steps`` field-step solves; above
    ``COSTS["target_solves"]`` it raises ValueError unless ``force``. ValueError too if fewer
    than one draw in four converges.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n: expected an int >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: expected an int >= 0, got {seed!r}")
    check_cost("n", n * task.n_steps, "target_solves", "field-step solves", force)
    rng = np.random.default_rng(int(seed))
    xs: list[np.ndarray] = []
    shapes: list[np.ndarray] = []
    drawn = 0
    while sum(len(x) for x in xs) < n:
        if drawn >= 4 * n + TARGET_CHUNK:
            raise ValueError(f"task: fewer than one draw in four converges ({drawn} drawn)")
        chunk = min(TARGET_CHUNK, n)  # the same draws in the same order, whatever the chunk
        x = rng.uniform(-1.0, 1.0, (chunk, task.dimension))
        _, info = task.evaluate_detailed(x)
        ok = np.array([np.all(i["converged"]) for i in info])
        xs.append(x[ok])
        shapes.append(np.array([i["nodes"] for i, keep in zip(info, ok, strict=True) if keep]))
        drawn += chunk
    x = np.concatenate(xs)[:n]
    targets = np.concatenate([s.reshape(-1, *task.targets.shape) for s in shapes])[:n]
    return PlantedTargets(x, targets)


def _build(spec: dict, x, targets, name) -> Task:
    """The task of ``spec``: a :class:`PlantedTask` with ``planted_x`` x and target nodes
    ``targets``, or with x None a plain Task whose target is the straight beam, to solve
    draws on."""
    beam = STRUCTURES[spec["structure"]]
    task = Task.custom(
        targets=[Graph(lambda s: 0.0 * s)] * len(spec["fields_specs"]),  # the straight beam
        fields=[_spec_from_json(s) for s in spec["fields_specs"]],
        magnetization=DOMAINS[spec["domain"]](),
        width=beam["width"],
        thickness=beam["thickness"],
        segments=spec["segments"],
        name=name,
        description=_describe(spec),
        **spec["overrides"],
    )
    if x is None:
        return task
    base = {f.name: getattr(task, f.name) for f in dataclasses.fields(Task)}
    return PlantedTask(**{**base, "targets": targets}, planted_x=x, spec=spec)


def _describe(spec: dict) -> str:
    steps = f"{spec['n_steps']} {spec['fields']} field step(s)"
    return (
        f"planted (seed {spec['seed']}): {spec['domain']}, {spec['segments']} segments, "
        f"{steps}, {spec['structure']}"
    )


def to_dict(task: PlantedTask) -> dict:
    """JSON-ready: name, spec, planted_x (d,) and targets (n_steps, n_nodes, 3) m as lists
    (floats written by ``json`` read back bit-identical)."""
    return {
        "name": task.name,
        "spec": task.spec,
        "planted_x": task.planted_x.tolist(),
        "targets": task.targets.tolist(),
    }


def from_dict(d: dict) -> PlantedTask:
    """The task of :func:`to_dict`'s output, with its stored targets (nothing is solved)."""
    x = np.asarray(d["planted_x"], float)
    return cast(PlantedTask, _build(d["spec"], x, np.asarray(d["targets"], float), d["name"]))
