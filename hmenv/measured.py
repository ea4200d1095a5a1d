"""Measured beams: the digitised experiments of Zhao et al. (2019) shipped in ``hmenv/data``.

A series is a set of (applied field, tip deflection) points measured on one specimen whose
geometry and material are known. :func:`read_points` reads and checks a CSV file of such
points; :func:`zhao2019` returns one of the shipped series with its specimen, ready to simulate.

File format: lines starting with ``#`` are comments, the first other line is the header, and
every row holds numbers. Columns ``B_mT`` (applied field, mT) and ``deflection_over_L`` (tip
deflection across the beam over its length) are required; others are ignored. A missing
column, a short row or an entry that is not a finite number raises a ValueError whose
one-line message names the file and the line.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .design import Design
from .materials import DEFAULT_POISSON_RATIO
from .structure import Beam
from .validation import finite_array

#: The folder of the shipped measurements (package data).
DATA_DIR = Path(__file__).parent / "data"
#: Columns a measured series must have: applied field (mT), tip deflection over L.
COLUMNS = ("B_mT", "deflection_over_L")


@dataclass(frozen=True)
class Specimen:
    """A uniformly magnetized rectangular cantilever (SI units).

    Attributes:
        length, width, thickness: m (thickness is the bending direction, along z).
        shear_modulus: Pa. poisson_ratio: dimensionless (E = 2 (1 + nu) G).
        magnetization: A/m, |M|, along the beam axis (+x).
    """

    length: float
    width: float
    thickness: float
    shear_modulus: float
    magnetization: float
    poisson_ratio: float = DEFAULT_POISSON_RATIO

    def beam(self, n_elements: int, shear_modulus: float | None = None) -> Beam:
        """The specimen as a cantilever of ``n_elements``; ``shear_modulus`` (Pa) overrides."""
        g = self.shear_modulus if shear_modulus is None else shear_modulus
        return Beam.cantilever(
            self.length, self.width, self.thickness, n_elements, g, self.poisson_ratio
        )


#: The beam of Zhao, Kim, Chester, Sharma, Zhao (2019), J. Mech. Phys. Solids 124, 244-263.
ZHAO2019_SPECIMEN = Specimen(
    length=17.2e-3, width=5e-3, thickness=0.84e-3, shear_modulus=303e3, magnetization=114e3
)

#: Shipped series: name -> (file in hmenv/data, nominal field angle in degrees from +x to +z).
ZHAO2019_SERIES = {
    "bending": ("zhao2019_bending.csv", 90.0),
    "reversal": ("zhao2019_reversal.csv", 180.0),
}


@dataclass(frozen=True, eq=False)
class MeasuredSeries:
    """Measured tip deflections of a specimen under a field of one direction, n points.

    Attributes:
        name: the series' name. source: the path of the file it was read from.
        specimen: the beam's geometry and material.
        field: (n,) T, magnitude of the applied field at each point.
        deflection: (n,) tip deflection across the beam (along z) over L, measured.
        field_angle: deg, the nominal field direction in the x-z plane, from +x towards +z
            (the magnetization is along +x: 90 is across the thickness, 180 antiparallel).
    """

    name: str
    source: str
    specimen: Specimen
    field: np.ndarray
    deflection: np.ndarray
    field_angle: float

    def field_vectors(self, magnitudes, tilt: float = 0.0) -> np.ndarray:
        """(k, 3) T: fields of ``magnitudes`` (k,) T at ``field_angle - tilt`` degrees.

        For the reversal (180 degrees) a positive tilt turns the field from antiparallel
        towards +z, the side the beam then bends to.
        """
        b = finite_array("magnitudes", magnitudes, (None,))
        if not math.isfinite(tilt):
            raise ValueError(f"tilt: must be finite, got {tilt}")
        angle = math.radians(self.field_angle - tilt)
        return np.stack([b * math.cos(angle), 0.0 * b, b * math.sin(angle)], axis=1)

    def design(self, magnitudes, n_elements: int, tilt: float = 0.0) -> Design:
        """A Design sweeping the field through ``magnitudes`` (k,) T, one step each, on the
        specimen's uniform axial magnetization over ``n_elements`` elements."""
        mag = np.tile([self.specimen.magnetization, 0.0, 0.0], (n_elements, 1))
        return Design(magnetization=mag, fields=self.field_vectors(magnitudes, tilt))

    def tip_deflection(self, nodes) -> np.ndarray:
        """(n_steps,) tip deflection over L from solver nodes (n_steps, n_nodes, 3) m."""
        return np.asarray(nodes)[:, -1, 2] / self.specimen.length


def read_points(path) -> tuple[np.ndarray, np.ndarray]:
    """(field (n,) mT, deflection (n,)) from a CSV file of measured points (module docstring).

    Raises ValueError naming the file and the line on a missing column or a bad entry.
    """
    path = Path(path)
    with path.open(newline="") as handle:
        rows = [
            (number, row)
            for number, row in enumerate(csv.reader(handle), start=1)
            if row and "".join(row).strip() and not row[0].lstrip().startswith("#")
        ]
    if not rows:
        raise ValueError(f"{path}: no header line (expected columns {', '.join(COLUMNS)})")
    header_line, header = rows[0]
    names = [name.strip() for name in header]
    for column in COLUMNS:
        if column not in names:
            raise ValueError(
                f"{path}, line {header_line}: missing column {column!r} (header: {','.join(names)})"
            )
    where = [names.index(column) for column in COLUMNS]
    values = []
    for number, row in rows[1:]:
        if len(row) != len(names):
            raise ValueError(
                f"{path}, line {number}: {len(row)} entries, the header has {len(names)}"
            )
        values.append(
            [
                _number(path, number, column, row[i])
                for column, i in zip(COLUMNS, where, strict=True)
            ]
        )
    if not values:
        raise ValueError(f"{path}, line {header_line}: a header but no data rows")
    field, deflection = np.array(values).T
    return field, deflection


def _number(path, line, column, text) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ValueError(
            f"{path}, line {line}: column {column!r}: {text.strip()!r} is not a finite number"
        )
    return value


def zhao2019(name: str) -> MeasuredSeries:
    """One of the shipped series of Zhao et al. (2019): "bending" or "reversal"."""
    if name not in ZHAO2019_SERIES:
        raise ValueError(f"name: expected one of {sorted(ZHAO2019_SERIES)}, got {name!r}")
    filename, angle = ZHAO2019_SERIES[name]
    path = DATA_DIR / filename
    field_mt, deflection = read_points(path)
    return MeasuredSeries(
        name=name,
        source=str(path),
        specimen=ZHAO2019_SPECIMEN,
        field=field_mt * 1e-3,
        deflection=deflection,
        field_angle=angle,
    )
