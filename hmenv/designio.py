"""Design files: one design for a registered task, as JSON in SI units, and its fabrication table.

A design file is a JSON object::

    {
      "format": "hmenv-design",
      "version": 1,
      "task": "table3",                        # a name from hmenv.tasks.names()
      "task_overrides": {"n_elements": 40},    # optional: keywords of hmenv.tasks.make
      "task_file": {"path": ..., "sha256": ..., "text": ..., "files": {...}},
                                               # optional: the task file the task came from
      "fabrication": {"process": "template", "fillet_length": ..., "strain_limit": 0.5,
                      "field": 1.5, "field_angle": 0.0},
                                               # optional: the design was searched as made
                                               # ("bonded": no fillet_length, strain_limit)
      "units": {"magnetization": "A/m", "fields": "T", "shear_modulus": "Pa"},
      "magnetization": [[Mx, My, Mz], ...],   # (n_elements, 3) A/m, reference configuration
      "fields": [[Bx, By, Bz], ...],          # (n_steps, 3) T, applied one after another
      "shear_modulus": [G, ...] | null,       # (n_elements,) Pa (graded designs) or null
      "meta": {...}                            # free-form: error, agent, seed, x, ...
    }

Floats are written with Python's shortest round-trip repr, so :func:`load_design` gives back
exactly the arrays :func:`save_design` wrote. Loading checks the file against its task (shapes,
|M| within the task's domain, each field within its step's range) and raises ValueError naming
the offending field.

A design searched as made (a makeable task, :attr:`hmenv.tasks.Task.fabrication`) records
its fabrication settings (SI: m, T, rad) under ``fabrication``; loading makes the task
makeable again, so that its solve scores the design as made and ``hmenv export`` makes the
template the search scored.

A design for a task loaded from a task file records that file (its text and the CSV and SVG
files it reads, each with its sha256: :class:`hmenv.taskfile.TaskSource`) under
``task_file``, and ``task`` is then the file's ``name``: the design file alone rebuilds the
task, on any machine.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from . import atomic, tasks
from .describe import vector
from .design import Design, as_design
from .makeable import Fabrication
from .materials import graded_shear_modulus
from .taskfile import TaskSource

FORMAT = "hmenv-design"
VERSION = 1
UNITS = {"magnetization": "A/m", "fields": "T", "shear_modulus": "Pa"}
#: Columns of :func:`write_magnetization_table` (elements are 1-based and inclusive).
TABLE_COLUMNS = (
    "segment",
    "elements",
    "M_kA_per_m",
    "theta_M_deg",
    "Mx_A_per_m",
    "My_A_per_m",
    "Mz_A_per_m",
    "G_kPa",
)
#: The keys of a design file, and those it must have.
KEYS = (
    "format",
    "version",
    "task",
    "task_overrides",
    "task_file",
    "fabrication",
    "units",
    "magnetization",
    "fields",
    "shear_modulus",
    "meta",
)
REQUIRED_KEYS = ("format", "version", "task", "units", "magnetization", "fields")
#: Largest number of field steps a design file may hold.
MAX_FIELD_STEPS = 1000
_RELATIVE_TOLERANCE = 1e-9


def _jsonable(value, where: str):
    """``value`` with numpy arrays and scalars turned into JSON types (recursively); a
    non-finite float raises ValueError naming its place ``where`` (e.g. ``meta.error``)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.ndarray | np.generic):
        return _jsonable(value.tolist(), where)
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{where}: {value} is not finite (a design file holds finite numbers)")
    return value


def save_design(
    path: str | Path,
    task_name: str,
    design: Design,
    *,
    task_overrides: dict[str, Any] | None = None,
    task_file: TaskSource | None = None,
    fabrication: Fabrication | None = None,
    **meta: Any,
) -> Path:
    """Write ``design`` for the registered task ``task_name`` to ``path`` (JSON, SI units).

    ``task_overrides``: keywords of :func:`hmenv.tasks.make` that made the task (JSON scalars,
    e.g. ``{"n_elements": 40, "segments": 20}``), so that loading rebuilds the same task.
    ``task_file``: the task file a task came from (``task.source``), recorded whole; the task
    is then rebuilt from it rather than from the registry.
    ``fabrication``: the settings a makeable task was searched with (``task.fabrication``).
    ``meta``: extra JSON-able values (numpy arrays allowed), e.g. ``error=0.004, agent="pso"``.
    The design is checked against the task first (see :func:`check_design`). Returns the path.
    """
    overrides = _overrides(task_overrides)
    check_design(_task(task_name, overrides, task_file), design)
    g = design.shear_modulus
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "task": task_name,
        **({"task_overrides": overrides} if overrides else {}),
        **({"task_file": task_file.to_dict()} if task_file is not None else {}),
        **({"fabrication": fabrication.to_dict()} if fabrication is not None else {}),
        "units": UNITS,
        "magnetization": design.magnetization.tolist(),
        "fields": design.fields.tolist(),
        "shear_modulus": None if g is None else g.tolist(),
        "meta": _jsonable(meta, "meta"),
    }
    return atomic.write_text(path, _dumps(doc))


def _dumps(doc: dict) -> str:
    """``doc`` as JSON with one top-level key per line and each array row on its own line."""

    def value(v):
        if isinstance(v, list) and v and isinstance(v[0], list):
            return (
                "[\n" + ",\n".join(f"    {json.dumps(row, allow_nan=False)}" for row in v) + "\n  ]"
            )
        return json.dumps(v, allow_nan=False)

    items = ",\n".join(f"  {json.dumps(k)}: {value(v)}" for k, v in doc.items())
    return "{\n" + items + "\n}\n"


def load_design(path: str | Path) -> tuple[str, Design, dict[str, Any]]:
    """(task name, Design, meta) from a design file; see :func:`load_task_design`."""
    task, design, meta = load_task_design(path)
    return task.name, design, meta


def load_task_design(path: str | Path) -> tuple[tasks.Task, Design, dict[str, Any]]:
    """(task, Design, meta) from a design file; ValueError naming the field if malformed.

    The task is the registered one with the file's ``task_overrides``. Also raises ValueError
    if the design does not fit it (:func:`check_design`). An unreadable file raises OSError.
    """
    try:
        doc = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"file: not valid JSON ({exc})") from None
    except RecursionError:
        raise ValueError("file: nested too deeply to be a design file") from None
    if not isinstance(doc, dict):
        raise ValueError("file: expected a JSON object")
    _check_keys("file", doc, KEYS, REQUIRED_KEYS)
    if doc["format"] != FORMAT:
        raise ValueError(f"format: expected {FORMAT!r}, got {doc['format']!r}")
    version = doc["version"]
    if isinstance(version, bool) or version != VERSION or not isinstance(version, int):
        raise ValueError(f"version: expected {VERSION}, got {version!r}")
    units = doc["units"]
    if not isinstance(units, dict):
        raise ValueError("units: expected an object")
    _check_keys("units", units, tuple(UNITS), tuple(UNITS))
    for key, unit in UNITS.items():
        if units[key] != unit:
            raise ValueError(f"units.{key}: expected {unit!r}, got {units[key]!r}")
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError("meta: expected an object")
    try:
        _jsonable(meta, "meta")  # NaN or inf refused before any task is built
    except RecursionError:
        raise ValueError("meta: nested too deeply") from None
    name, overrides = doc["task"], _overrides(doc.get("task_overrides"))
    source = None
    if "task_file" in doc:
        try:
            source = TaskSource.from_dict(doc["task_file"])
        except RecursionError:
            raise ValueError("task_file: nested too deeply") from None
        task = _task(name, overrides, source)  # a task file is bounded: cheap to build
        _check_sizes(doc, task.structure.n_elements)
    else:
        _check_sizes(doc, _element_count(name, overrides))  # before anything is built
        task = _task(name, overrides)
    design = Design(doc["magnetization"], doc["fields"], doc.get("shear_modulus"))
    check_design(task, design)
    if "fabrication" in doc:
        try:
            made = Fabrication.from_dict(doc["fabrication"])
            task = dataclasses.replace(task, fabrication=made)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"fabrication: {exc}") from None
    return task, design, meta


def _check_keys(where: str, doc: dict, known: tuple[str, ...], required: tuple[str, ...]) -> None:
    """ValueError naming the unknown (misspelt) or missing keys of ``doc``."""
    unknown = [k for k in doc if k not in known]
    if unknown:
        raise ValueError(
            f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; known: {', '.join(known)}"
        )
    missing = [k for k in required if k not in doc]
    if missing:
        prefix = "" if where == "file" else f"{where}."
        raise ValueError(f"{prefix}{missing[0]}: missing")


def _element_count(name: object, overrides: dict) -> int:
    """The element count of the registered task ``name`` with ``overrides``, bounded."""
    try:
        return tasks.element_count(_check_task_name(name), **overrides)
    except ValueError as exc:
        raise ValueError(f"task_overrides: {exc}") from None


def _check_sizes(doc: dict, n_elements: int) -> None:
    """ValueError unless the arrays of ``doc`` have one row per element (magnetization,
    shear_modulus) and at most one per field step."""
    for key in ("magnetization", "shear_modulus"):
        value = doc.get(key)
        if key == "shear_modulus" and value is None:
            continue
        if not isinstance(value, list) or len(value) != n_elements:
            got = f"{len(value)} rows" if isinstance(value, list) else type(value).__name__
            raise ValueError(
                f"{key}: expected a list of {n_elements} rows (one per element), got {got}"
            )
    if not isinstance(doc["fields"], list) or len(doc["fields"]) > MAX_FIELD_STEPS:
        raise ValueError(f"fields: expected a list of at most {MAX_FIELD_STEPS} field steps")


def check_design(task: tasks.Task, design: Design) -> None:
    """Raise ValueError (naming the field) unless ``design`` fits ``task``.

    Fits: one magnetization row per element with |M| at most the domain's largest, one field
    per step, each field within its step's range (what the step's spec can decode to), and
    the task's shear modulus (:func:`check_shear_modulus`).
    """
    as_design("design", design, task.structure)
    space = task.space
    if design.n_steps != space.n_steps:
        raise ValueError(
            f"fields: task {task.name!r} has {space.n_steps} field step(s), got {design.n_steps}"
        )
    magnitude = np.linalg.norm(design.magnetization, axis=1)
    limit = space.magnetization.max_magnitude * (1.0 + _RELATIVE_TOLERANCE)
    if np.any(magnitude > limit):
        i = int(np.argmax(magnitude))
        raise ValueError(
            f"magnetization: element {i + 1} has |M| = {magnitude[i]:.6g} A/m, above the "
            f"largest of task {task.name!r}'s domain ({space.magnetization.max_magnitude:.6g} A/m)"
        )
    check_shear_modulus(task, design)
    for k, (spec, b) in enumerate(zip(space.fields, design.fields, strict=True)):
        scale = max(float(np.linalg.norm(b)), 1.0)
        if not np.allclose(spec.decode(spec.encode(b)), b, rtol=0.0, atol=1e-9 * scale):
            raise ValueError(
                f"fields: step {k + 1} = {vector(b, 1e3)} mT is outside task "
                f"{task.name!r}'s range for that step: {spec.describe()}"
            )


def check_shear_modulus(task: tasks.Task, design: Design) -> None:
    """ValueError unless ``design``'s G is ``task``'s: for a graded task each element's
    Eq. 15 of its |M| (required), else the structure's own (or none given)."""
    g, graded = design.shear_modulus, task.space.graded
    if g is None and not graded:
        return
    if g is None:
        raise ValueError(f"shear_modulus: missing; task {task.name!r} is graded (G from Eq. 15)")
    if graded:
        want = graded_shear_modulus(np.linalg.norm(design.magnetization, axis=1))
    else:
        want = task.structure.shear_modulus
    bad = np.flatnonzero(~np.isclose(g, want, rtol=_RELATIVE_TOLERANCE, atol=0.0))
    if bad.size:
        i = int(bad[0])
        rule = "Eq. 15 of its |M|" if graded else "the structure's"
        raise ValueError(
            f"shear_modulus: element {i + 1} has G = {g[i]:.6g} Pa, but task {task.name!r} "
            f"gives {want[i]:.6g} Pa ({rule})"
        )


def _check_task_name(name: object) -> str:
    if not isinstance(name, str) or name not in tasks.names():
        raise ValueError(f"task: unknown task {name!r}; registered: {', '.join(tasks.names())}")
    return name


def _task(name: str, overrides: dict, source: TaskSource | None = None) -> tasks.Task:
    """The registered task ``name``, or the task of ``source``, with ``overrides``."""
    if source is not None:
        try:
            task = tasks.load(source, **overrides)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"task_file: {exc}") from None
        if task.name != name:
            raise ValueError(f"task: the task file names {task.name!r}, not {name!r}")
        return task
    _check_task_name(name)
    try:
        return tasks.make(name, **overrides)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"task_overrides: {exc}") from None


def _overrides(value) -> dict:
    """``task_overrides`` as a dict of JSON scalars ({} for None); ValueError otherwise."""
    if value is None:
        return {}
    scalars = (bool, int, float, str, type(None))
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and isinstance(v, scalars) for k, v in value.items()
    ):
        raise ValueError(f"task_overrides: expected an object of scalar keywords, got {value!r}")
    if "name" in value:
        raise ValueError("task_overrides.name: the task is named by the file's 'task'")
    return dict(value)


def write_magnetization_table(path: str | Path, task: tasks.Task, design: Design) -> Path:
    """Write the per-segment magnetization of ``design`` as CSV (:data:`TABLE_COLUMNS`).

    One row per segment of ``task.space``: its elements (1-based ranges, inclusive, joined by
    ";" where a mapped segment spans several arms), |M| (kA/m), θᴹ (degrees from +x towards
    +z, in [0, 360)), the components (A/m; in the frame of the beam an arm is a turned copy
    of, for a space with rotations) and the shear modulus (kPa, the design's graded value or
    the structure's), each the mean over the segment.
    """
    g = task.structure.shear_modulus if design.shear_modulus is None else design.shear_modulus
    mag = np.asarray(design.magnetization, float)
    if task.space.rotations is not None:
        mag = np.einsum("eji,ej->ei", np.asarray(task.space.rotations), mag)
    segment = task.space.element_segment()
    path = Path(path)
    with atomic.replacing(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(TABLE_COLUMNS)
        for s in range(task.space.n_segments):
            elements = np.flatnonzero(segment == s)
            m = mag[elements].mean(axis=0)
            theta = np.degrees(np.arctan2(m[2], m[0])) % 360.0
            writer.writerow(
                [
                    s + 1,
                    _ranges(elements + 1),
                    f"{np.linalg.norm(m) / 1e3:.6g}",
                    f"{theta:.6g}",
                    *(f"{c + 0.0:.6g}" for c in m),  # + 0.0: no "-0"
                    f"{g[elements].mean() / 1e3:.6g}",
                ]
            )
    return path


def _ranges(indices: np.ndarray) -> str:
    """Sorted ints as inclusive runs: [1, 2, 21, 22] -> "1-2;21-22"."""
    breaks = np.flatnonzero(np.diff(indices) != 1) + 1
    return ";".join(f"{r[0]}-{r[-1]}" for r in np.split(indices, breaks))
