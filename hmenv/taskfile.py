"""Task files: a user's own inverse-design problem as TOML (format ``hmenv-task/1``).

A task file names a beam, a per-segment magnetization domain and one ``[[steps]]`` table per
field step, each with its field spec and its target shape (docs/taskfile.md lists every key).
:func:`read` checks one, :func:`hmenv.tasks.load` builds its :class:`~hmenv.tasks.Task`,
and :func:`dumps` writes a task back.
Numbers are SI, except target coordinates, which are in each target's ``unit`` ("mm" by
default, as the paper's formulas are). Errors raise ValueError naming the file and the key.

A loaded task carries its :class:`TaskSource` (the file's text, and the text of the CSV and SVG
files it reads, with their sha256), so that a design file made from it can be replayed and
exported on a machine that lacks the originals (:func:`read_source`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import math
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from . import spaces
from .formula import Formula
from .makeable import Fabrication
from .targets import MM, Arc, FormulaCurve, Graph, Nodes, Parametric, Points

if TYPE_CHECKING:
    from .tasks import Task

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: The format tag every task file starts with.
FORMAT = "hmenv-task/1"
#: Largest task, CSV or SVG file read, bytes.
MAX_FILE_BYTES = 1_000_000
#: A polyline target may differ in length from the beam by this fraction before a warning.
LENGTH_TOLERANCE = 0.05
#: Target units: metres per unit.
UNITS = {"m": 1.0, "mm": MM}
#: Points sampled along an SVG path.
SVG_SAMPLES = 2001

_Finite = Annotated[float, Field(allow_inf_nan=False)]
_Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
_Vector = Annotated[list[_Finite], Field(min_length=3, max_length=3)]


class _Keys(BaseModel):
    """A table of a task file: unknown keys and loose types are errors."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    def given(self) -> dict[str, Any]:
        """The keys the file sets (None means "not given": the default applies)."""
        return {k: v for k, v in self.__dict__.items() if v is not None}


class BeamKeys(_Keys):
    """``[beam]``: keywords of :meth:`hmenv.tasks.Task.custom` (m, Pa); the paper's by default."""

    length: _Positive | None = None
    width: _Positive | None = None
    thickness: _Positive | None = None
    n_elements: Annotated[int, Field(ge=1)] | None = None
    segments: Annotated[int, Field(ge=1)] | list[Annotated[int, Field(ge=1)]] | None = None
    shear_modulus: _Positive | None = None
    graded: bool | None = None
    torsion: Literal["saint-venant", "polar"] | None = None


#: The keys each magnetization kind takes (those of its class in :mod:`hmenv.spaces`).
MAGNETIZATION_KINDS: dict[str, tuple[type, tuple[str, ...]]] = {
    "continuous": (spaces.Continuous, ("low", "high", "direction")),
    "discrete": (spaces.Discrete, ("values", "direction")),
    "hybrid": (spaces.Hybrid, ("magnitudes",)),
    "polar": (spaces.Polar, ("high",)),
    "free3d": (spaces.Free3D, ("high",)),
}


class MagnetizationKeys(_Keys):
    """``[magnetization]``: the per-segment domain, A/m."""

    kind: Literal["continuous", "discrete", "hybrid", "polar", "free3d"]
    low: _Finite | None = None
    high: _Finite | None = None
    direction: _Vector | None = None
    values: list[_Finite] | None = None
    magnitudes: list[_Finite] | None = None

    @model_validator(mode="after")
    def _keys_of_kind(self) -> MagnetizationKeys:
        allowed = MAGNETIZATION_KINDS[self.kind][1]
        extra = sorted(set(self.given()) - {"kind", *allowed})
        if extra:
            raise ValueError(f"kind {self.kind!r} takes {', '.join(allowed)}; not {extra[0]}")
        return self

    def domain(self) -> spaces.Domain:
        cls, _ = MAGNETIZATION_KINDS[self.kind]
        keys = {k: tuple(v) if isinstance(v, list | tuple) else v for k, v in self.given().items()}
        del keys["kind"]
        return cls(**keys)


class FieldKeys(_Keys):
    """A step's ``field``, T: ``{along, low, high}``, ``{fixed}`` or ``{free}``."""

    along: _Vector | None = None
    low: _Finite | None = None
    high: _Finite | None = None
    fixed: _Vector | None = None
    free: _Positive | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> FieldKeys:
        kinds = [k for k in ("along", "fixed", "free") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError("give exactly one of along (with low, high), fixed or free")
        if kinds[0] == "along" and (self.low is None or self.high is None):
            raise ValueError("along needs low and high (T)")
        if kinds[0] != "along" and (self.low is not None or self.high is not None):
            raise ValueError("low and high go with along")
        return self

    def spec(self) -> spaces.FieldSpec:
        if self.along is not None and self.low is not None and self.high is not None:
            return spaces.FieldAlong(self.low, self.high, tuple(self.along))
        if self.fixed is not None:
            return spaces.FixedField(tuple(self.fixed))
        assert self.free is not None  # _one_kind: exactly one of the three
        return spaces.FreeField(self.free)


class ArcKeys(_Keys):
    """An ``arc`` target: :class:`hmenv.targets.Arc` (radius in the target's unit, degrees)."""

    radius: _Finite
    start_angle: _Finite = 0.0


class ParametricKeys(_Keys):
    """A ``parametric`` target: formulas ``x(t)`` and ``z(t)`` for t in [0, t_end]."""

    x: str
    z: str
    t_end: _Positive


#: The target kinds, one per step: the first key of the target's inline table.
TARGET_KINDS = ("points", "svg", "graph", "arc", "parametric", "nodes")


class TargetKeys(_Keys):
    """A step's ``target``: one of :data:`TARGET_KINDS`, with an optional ``unit``."""

    points: str | None = None
    svg: str | None = None
    path_id: str | None = None
    graph: str | None = None
    arc: ArcKeys | None = None
    parametric: ParametricKeys | None = None
    nodes: list[_Vector] | None = None
    unit: Literal["m", "mm"] = "mm"

    @model_validator(mode="after")
    def _one_kind(self) -> TargetKeys:
        kinds = [k for k in TARGET_KINDS if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError(f"give exactly one of {', '.join(TARGET_KINDS)}")
        if self.path_id is not None and self.svg is None:
            raise ValueError("path_id goes with svg")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in TARGET_KINDS if getattr(self, k) is not None)


class StepKeys(_Keys):
    """One ``[[steps]]`` table: the step's field spec and its target."""

    field: FieldKeys
    target: TargetKeys


class FabricationKeys(_Keys):
    """``[fabrication]``: the task is makeable (:class:`hmenv.makeable.Fabrication`: m, T, rad)."""

    process: Literal["template", "bonded"] | None = None
    fillet_length: _Positive | None = None
    strain_limit: _Positive | None = None
    field: _Positive | None = None
    field_angle: _Finite | None = None


class TaskFileKeys(_Keys):
    """A whole task file."""

    format: Literal["hmenv-task/1"]
    name: Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9._-]+$")]
    description: str | None = None
    budget: Annotated[int, Field(ge=1, le=10**9)] | None = None
    symmetry: Literal["auto", "planar", "none"] | None = None
    base: str | None = None
    beam: BeamKeys | None = None
    magnetization: MagnetizationKeys | None = None
    steps: Annotated[list[StepKeys], Field(min_length=1)] | None = None
    fabrication: FabricationKeys | None = None

    @model_validator(mode="after")
    def _steps_or_base(self) -> TaskFileKeys:
        if self.steps is None and self.base is None:
            raise ValueError("steps: a task file needs [[steps]] tables (or a base task)")
        return self


@dataclasses.dataclass(frozen=True)
class TaskSource:
    """Where a task came from: the task file's text and the files it reads.

    ``path``: the file as given (for messages); ``text``: its content; ``files``: each CSV or
    SVG file it names (relative to the task file) with its content. ``sha256`` of ``text``.
    """

    path: str
    text: str
    files: Mapping[str, str] = dataclasses.field(default_factory=dict)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the path, text and files, each with its sha256."""
        return {
            "path": self.path,
            "sha256": self.sha256,
            "text": self.text,
            "files": {
                name: {"sha256": hashlib.sha256(text.encode()).hexdigest(), "text": text}
                for name, text in self.files.items()
            },
        }

    @classmethod
    def from_dict(cls, doc: Any) -> TaskSource:
        """The source :meth:`to_dict` wrote; ValueError if a sha256 does not match."""
        if not isinstance(doc, dict) or not isinstance(doc.get("text"), str):
            raise ValueError("task_file: expected an object with the task file's text")
        files = doc.get("files", {})
        if not isinstance(files, dict):
            raise ValueError("task_file.files: expected an object")
        source = cls(str(doc.get("path", "task.toml")), doc["text"], {})
        if doc.get("sha256") != source.sha256:
            raise ValueError("task_file.sha256: does not match the recorded text")
        texts = {}
        for name, entry in files.items():
            text = entry.get("text") if isinstance(entry, dict) else None
            if not isinstance(text, str):
                raise ValueError(f"task_file.files.{name}: expected an object with its text")
            if entry.get("sha256") != hashlib.sha256(text.encode()).hexdigest():
                raise ValueError(f"task_file.files.{name}.sha256: does not match its text")
            texts[name] = text
        return dataclasses.replace(source, files=texts)


# --- reading ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TaskFile:
    """A checked task file: what :func:`hmenv.tasks.load` builds the task from.

    ``keywords``: those of :meth:`hmenv.tasks.Task.custom` (or of :func:`hmenv.tasks.make` for
    ``base``) that the file sets, its targets and field specs built; ``polylines``: the length
    (m) of each step's polyline target (CSV or SVG), by step.
    """

    name: str
    base: str | None
    keywords: dict[str, Any]
    polylines: dict[int, float]
    source: TaskSource

    def warn_lengths(self, beam_length: float) -> None:
        """Warn of each polyline target whose length differs from the beam's by more than
        :data:`LENGTH_TOLERANCE` (the beam is inextensible: the error cannot reach 0)."""
        for i, length in self.polylines.items():
            if abs(length - beam_length) > LENGTH_TOLERANCE * beam_length:
                warnings.warn(
                    f"{self.source.path}: steps.{i}.target is {length * 1e3:.4g} mm long and "
                    f"the beam {beam_length * 1e3:.4g} mm: the beam is inextensible, so the "
                    "error cannot reach 0",
                    stacklevel=3,
                )


def read(path: str | Path) -> TaskFile:
    """The checked task file at ``path``, with the CSV and SVG files it names (read beside it)."""
    path = Path(path)
    return _checked_file(TaskSource(str(path), _read_text(path, "task file")), path.parent)


def read_source(source: TaskSource) -> TaskFile:
    """A recorded task file, reading its CSV and SVG files from the record alone."""
    return _checked_file(source, None)


def _read_text(path: Path, what: str) -> str:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the {what} ({exc.strerror})") from None
    if size > MAX_FILE_BYTES:
        raise ValueError(f"{path}: the {what} is {size} bytes, over {MAX_FILE_BYTES}")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the {what} ({exc})") from None


def parse(text: str, where: str = "task file") -> TaskFileKeys:
    """The checked keys of a task file's ``text``; ValueError naming ``where`` and the key."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where}: not TOML: {exc}") from None
    try:
        return TaskFileKeys.model_validate(doc)
    except ValidationError as exc:
        first = exc.errors()[0]
        key = ".".join(str(part) for part in first["loc"]) or "(top level)"
        message = first["msg"].removeprefix("Value error, ")
        if first["type"] == "extra_forbidden":
            message = "unknown key"
        elif first["type"] == "missing":
            message = "required key missing"
        raise ValueError(f"{where}: {key}: {message}") from None


class _Files:
    """The CSV and SVG files a task file reads: from disk beside it, or from a record."""

    def __init__(self, folder: Path | None, recorded: Mapping[str, str], where: str):
        self.folder, self.recorded, self.where = folder, recorded, where
        self.read: dict[str, str] = {}

    def text(self, name: str, key: str) -> str:
        if self.folder is None:
            if name not in self.recorded:
                raise ValueError(f"{self.where}: {key}: {name!r} is not in the record")
            text = self.recorded[name]
        else:
            try:
                text = _read_text(self.folder / name, "file")
            except ValueError as exc:
                raise ValueError(f"{self.where}: {key}: {exc}") from None
        self.read[name] = text
        return text


def _checked_file(source: TaskSource, folder: Path | None) -> TaskFile:
    if len(source.text.encode()) > MAX_FILE_BYTES:
        raise ValueError(f"{source.path}: the task file is over {MAX_FILE_BYTES} bytes")
    keys = parse(source.text, source.path)
    files = _Files(folder, source.files, source.path)
    kwargs: dict[str, Any] = {
        k: v for k in ("budget", "symmetry", "description") if (v := getattr(keys, k)) is not None
    }
    if keys.beam is not None:
        kwargs.update(keys.beam.given())
    if keys.magnetization is not None:
        kwargs["magnetization"] = _checked(keys.magnetization.domain, source.path, "magnetization")
    if keys.fabrication is not None:
        given = keys.fabrication.given()
        kwargs["fabrication"] = _checked(lambda: Fabrication(**given), source.path, "fabrication")
    polylines: dict[int, float] = {}
    if keys.steps is not None:
        kwargs["fields"] = [
            _checked(step.field.spec, source.path, f"steps.{i}.field")
            for i, step in enumerate(keys.steps)
        ]
        curves = []
        for i, step in enumerate(keys.steps):
            curve = _curve(step.target, files, f"steps.{i}.target")
            if isinstance(curve, Points):
                polylines[i] = _polyline_length(curve)
            curves.append(curve)
        kwargs["targets"] = curves
    recorded = dataclasses.replace(source, files=dict(files.read))
    return TaskFile(keys.name, keys.base, kwargs, polylines, recorded)


def _checked(build, where: str, key: str):
    """``build()``, with its ValueError prefixed by the file and the key."""
    try:
        return build()
    except ValueError as exc:
        raise ValueError(f"{where}: {key}: {exc}") from None


def _curve(target: TargetKeys, files: _Files, key: str):
    """The target's curve spec (a :mod:`hmenv.targets` curve, or exact nodes in m)."""
    unit = UNITS[target.unit]
    where = f"{files.where}: {key}"
    if target.graph is not None:
        return Graph(Formula(target.graph, "x", f"{where}.graph"), unit=unit)
    if target.arc is not None:
        return Arc(target.arc.radius, target.arc.start_angle, unit=unit)
    if target.parametric is not None:
        p = target.parametric
        curve = _checked(lambda: FormulaCurve(p.x, p.z), where, "parametric")
        return Parametric(curve, p.t_end, unit=unit)
    if target.nodes is not None:
        return Nodes(np.asarray(target.nodes, dtype=float) * unit)
    if target.points is not None:
        return Points(_csv_points(files.text(target.points, f"{key}.points"), f"{where}.points"),
                      unit=unit)  # fmt: skip
    assert target.svg is not None  # TargetKeys holds exactly one kind
    text = files.text(target.svg, f"{key}.svg")
    return Points(_svg_points(text, target.path_id, f"{where}.svg"), unit=unit)


def _csv_points(text: str, where: str) -> np.ndarray:
    """(K, 2) x, z or (K, 3) x, y, z points of a CSV text (a header line allowed)."""
    lines = [line for line in text.splitlines() if line.strip()]
    if lines and not _numeric(lines[0]):
        lines = lines[1:]
    try:
        pts = np.loadtxt(io.StringIO("\n".join(lines)), delimiter=",", ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{where}: not a CSV of numbers ({exc})") from None
    if pts.shape[0] < 2 or pts.shape[1] not in (2, 3):
        raise ValueError(
            f"{where}: expected at least 2 rows of x,z or x,y,z, got shape {pts.shape}"
        )
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{where}: holds a non-finite number")
    return pts


def _numeric(line: str) -> bool:
    try:
        [float(v) for v in line.split(",")]
    except ValueError:
        return False
    return True


def _svg_points(text: str, path_id: str | None, where: str) -> np.ndarray:
    """(SVG_SAMPLES, 2) x, z points along an SVG path from its start, in user units; SVG's y
    points down, so the beam's z is -y."""
    from svgpathtools import Document

    try:
        document = Document.from_svg_string(text)
    except Exception as exc:  # the XML parser's own errors have no common base
        raise ValueError(f"{where}: not an SVG ({exc})") from None
    # Open curves only: a rectangle, circle or polygon is no beam's shape.
    paths = [p for p in document.paths() if _tag(p) in ("path", "line", "polyline")]
    if path_id is not None:
        paths = [p for p in paths if p.element.get("id") == path_id]
    if not paths:
        what = f"no path with id {path_id!r}" if path_id else "no path"
        raise ValueError(f"{where}: the SVG has {what}")
    if path_id is None and len(paths) > 1:
        raise ValueError(f"{where}: the SVG has {len(paths)} paths: name one with path_id")
    path = paths[0]
    if path.length() == 0:
        raise ValueError(f"{where}: the path has zero length")
    z = np.array([path.point(t) for t in np.linspace(0.0, 1.0, SVG_SAMPLES)])
    z = z - z[0]
    pts = np.stack([z.real, -z.imag], axis=1)
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{where}: the path has a non-finite point")
    return pts


def _tag(path) -> str:
    """The SVG element name a parsed path came from (without its namespace)."""
    element = getattr(path, "element", None)
    return "" if element is None else str(element.tag).rsplit("}", 1)[-1]


def _polyline_length(curve: Points) -> float:
    pts = np.asarray(curve.points, dtype=float) * curve.unit
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


# --- writing ---------------------------------------------------------------------------------


#: The [beam] keys, in the order a written file gives them.
BEAM_KEYS = tuple(BeamKeys.model_fields)


def dumps(task: Task, base: str | None = None) -> str:
    """The task file of ``task``, which loads back to the same task.

    A task made by :meth:`hmenv.tasks.Task.custom` (every registered cantilever) is written in
    full: its beam, domain and field specs, and each target as its formula or arc where it has
    one, else as its exact nodes. Any other task (a robot, a network) is written as its
    registered ``base`` (default: its name) with its task keywords.
    """
    lines = [f'format = "{FORMAT}"', f"name = {_toml(task.name)}"]
    if task.description:
        lines.append(f"description = {_toml(task.description)}")
    lines += [f"budget = {task.budget}", f"symmetry = {_toml(task.symmetry)}"]
    recipe = task.recipe
    if recipe is None:
        return "\n".join([*lines, f"base = {_toml(base or task.name)}"]) + "\n"
    lines += ["", "[beam]", *(f"{k} = {_toml(recipe[k])}" for k in BEAM_KEYS)]
    lines += ["", "[magnetization]"]
    lines += [f"{k} = {_toml(v)}" for k, v in _domain_keys(task.space.magnetization).items()]
    curves = _step_curves(recipe["targets"], task.n_steps)
    for k, spec in enumerate(task.space.fields):
        lines += ["", "[[steps]]", f"field = {_inline(_field_keys(spec))}"]
        lines.append(f"target = {_inline(_target_keys(curves[k], task.targets[k]))}")
    if task.fabrication is not None:
        lines += ["", "[fabrication]"]
        lines += [f"{k} = {_toml(v)}" for k, v in task.fabrication.to_dict().items()]
    return "\n".join(lines) + "\n"


def _step_curves(targets: Any, n_steps: int) -> list[Any]:
    """One curve spec per step from a recipe's targets (None where they were an array)."""
    if isinstance(targets, list | tuple):
        return list(targets)
    return [targets if callable(targets) or hasattr(targets, "nodes") else None] * n_steps


def _domain_keys(domain) -> dict[str, Any]:
    for kind, (cls, keys) in MAGNETIZATION_KINDS.items():
        if type(domain) is cls:
            return {"kind": kind, **{k: getattr(domain, k) for k in keys}}
    raise ValueError(f"magnetization: no task-file kind for {type(domain).__name__}")


def _field_keys(spec) -> dict[str, Any]:
    if isinstance(spec, spaces.FieldAlong):
        return {"along": spec.direction, "low": spec.low, "high": spec.high}
    if isinstance(spec, spaces.FixedField):
        return {"fixed": spec.field}
    return {"free": spec.high}


def _target_keys(curve: Any, nodes: np.ndarray) -> dict[str, Any]:
    """A step's target table: the curve's formula or arc, else the exact nodes (m)."""
    unit = next((name for name, size in UNITS.items() if getattr(curve, "unit", None) == size),
                None)  # fmt: skip
    if unit is not None:
        if isinstance(curve, Graph) and isinstance(curve.func, Formula) and curve.axis == "x":
            return {"graph": curve.func.text, "unit": unit}
        if isinstance(curve, Arc):
            arc = {"radius": float(curve.radius), "start_angle": float(curve.start_angle)}
            return {"arc": arc, "unit": unit}
        if isinstance(curve, Parametric) and isinstance(curve.curve, FormulaCurve):
            p = {"x": curve.curve.x.text, "z": curve.curve.z.text, "t_end": float(curve.t_end)}
            return {"parametric": p, "unit": unit}
    return {"nodes": [[float(c) for c in node] for node in nodes], "unit": "m"}


def _inline(table: dict[str, Any]) -> str:
    return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in table.items()) + " }"


def _toml(value: Any) -> str:
    """One TOML value: floats exactly (``repr``), so a file reads back to the same bits."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        if not math.isfinite(value):
            raise ValueError(f"a task file holds finite numbers only, got {value}")
        return repr(float(value))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, dict):
        return _inline(value)
    return "[" + ", ".join(_toml(v) for v in value) + "]"
