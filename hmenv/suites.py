"""Named benchmark suites: fixed lists of planted tasks (:mod:`hmenv.planted`), stored, not redrawn.

``make("planted-v1")`` reads the suite's data file in the package (``hmenv/data/<name>.json``),
which holds every instance's draw, planted design vector and target nodes, so a suite's tasks
are bit-identical on every run and machine (``json`` writes floats that read back exactly).
A suite's name carries its version; a changed instance list is a new name.

**planted-v1**: 6 difficulty classes x 5 instances (seeds 0-4 of each class, 100-104 for the
wall, so that it shares no draw with free3d), on the paper's 20-element beams:

========  ==============================================================  ===
class     draw                                                            d
========  ==============================================================  ===
seg5      hybrid |M|, θᴹ, 5 segments, 1 fixed field step, cantilever       10
seg10     hybrid, 10 segments, 1 fixed step, cantilever                    20
seg20     hybrid, 20 segments, 1 fixed step, cantilever                    40
steps2    hybrid, 10 segments, 2 designed field steps, cantilever          22
free3d    free 3-D M, 10 segments, 1 fixed step, cantilever                30
wall      free 3-D M, 10 segments, 1 fixed step, Table 6's 8.75 x 0.875 mm 30
          wall
========  ==============================================================  ===

The wall's magnetization is free in 3-D because in the x-z plane its width cancels: bending
stiffness and magnetic couple both grow with the width, so a planar wall takes the cantilever's
shape (``tests/test_suites.py``); out of the plane it bends about its wide side and twists.

5 instances per class keep the README's sweep (6 agents x 5 seeds x 5000 solves: 900 runs,
4.5 M solves) within an hour on 2 cores: it took 3,386 s of run time on 2 cores shared with
other jobs, two thirds of it in the two free 3-D classes (a 3-D solve costs about 5 planar ones).

planted-v1 was drawn, and is scored, in the planar idealisation (``symmetry="planar"`` in every
instance's spec): it predates the 3-D stability certificate, and its planar instances include
designs a real square beam would not hold in the plane. A later suite drawn with the default
realizable physics is a new name. The data file is written once, by
``hmenv.suites.write("planted-v1")``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from . import atomic
from .planted import PlantedTask, from_dict, planted, to_dict

DATA = Path(__file__).parent / "data"

#: planted-v1 was drawn in the planar idealisation, before the 3-D stability certificate: its
#: instances are solved and scored in it.
_PLANAR = {"symmetry": "planar"}
#: Per suite: (class, keywords of :func:`hmenv.planted.planted`, first seed) and the instances
#: per class.
_SUITES: dict[str, tuple[tuple[tuple[str, dict, int], ...], int]] = {
    "planted-v1": (
        (
            ("seg5", {"segments": 5, **_PLANAR}, 0),
            ("seg10", {"segments": 10, **_PLANAR}, 0),
            ("seg20", {"segments": 20, **_PLANAR}, 0),
            ("steps2", {"segments": 10, "n_steps": 2, "fields": "designed", **_PLANAR}, 0),
            ("free3d", {"segments": 10, "domain": "free3d", **_PLANAR}, 0),
            (
                "wall",
                {"segments": 10, "domain": "free3d", "structure": "network-wall", **_PLANAR},
                100,
            ),  # fmt: skip
        ),
        5,
    ),
}


@dataclass(frozen=True, eq=False)
class Suite:
    """A named, stored list of planted tasks.

    Attributes:
        name: the suite's name and version, e.g. ``"planted-v1"``.
        digest: the first 16 hex digits of the data file's SHA-256 (in every sweep record).
        tasks: instance name -> task, in the suite's order.
        classes: instance name -> its difficulty class.
    """

    name: str
    digest: str
    tasks: dict[str, PlantedTask]
    classes: dict[str, str]

    def class_names(self) -> tuple[str, ...]:
        """The difficulty classes, in order."""
        return tuple(dict.fromkeys(self.classes.values()))


def names() -> tuple[str, ...]:
    """Names of the registered suites."""
    return tuple(_SUITES)


def _check(name: str) -> None:
    if name not in _SUITES:
        raise ValueError(f"suite: unknown suite {name!r}; registered: {', '.join(_SUITES)}")


def path(name: str) -> Path:
    """The data file of suite ``name``."""
    _check(name)
    return DATA / f"{name}.json"


def draw(name: str) -> list[dict]:
    """Draw suite ``name``'s instances anew (solving each draw): one dict per instance, the
    class under ``"class"`` and :func:`hmenv.planted.to_dict`'s keys."""
    _check(name)
    classes, count = _SUITES[name]
    rows = []
    for cls, keywords, first in classes:
        for seed in range(first, first + count):
            task = planted(seed, name=f"{cls}-{seed}", **keywords)
            rows.append({"class": cls, **to_dict(task)})
    return rows


def write(name: str) -> Path:
    """Draw suite ``name`` and write its data file; returns the file's path."""
    out = path(name)
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic.write_text(out, json.dumps({"suite": name, "instances": draw(name)}) + "\n")


def make(name: str) -> Suite:
    """Suite ``name`` from its stored data file (nothing is solved)."""
    data = path(name).read_bytes()
    stored = json.loads(data)
    if stored.get("suite") != name:
        raise ValueError(f"suite: {path(name)} holds suite {stored.get('suite')!r}, not {name!r}")
    rows = stored["instances"]
    return Suite(
        name,
        hashlib.sha256(data).hexdigest()[:16],
        {r["name"]: from_dict(r) for r in rows},
        {r["name"]: r["class"] for r in rows},
    )
