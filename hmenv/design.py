"""Design: what is programmed into a beam (magnetization) and what is applied to it (fields)."""

from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .validation import bounded_array, finite_array, row_norms

if TYPE_CHECKING:
    from .structure import Structure


def _ranged(name: str, value, shape: tuple, key: str | None = None) -> np.ndarray:
    """A finite array of ``shape`` whose rows (vectors) have lengths within ``RANGES[key]``."""
    return row_norms(name, finite_array(name, value, shape), name if key is None else key)


def _modulus(value, shape: tuple) -> np.ndarray:
    """Shear moduli, Pa, of ``shape`` within ``RANGES["shear_modulus"]``."""
    return bounded_array("shear_modulus", finite_array("shear_modulus", value, shape))


@dataclass(frozen=True, eq=False)
class Design:
    """Per-element remanent magnetization and the sequence of applied fields.

    Attributes:
        magnetization: (n_elements, 3) A/m, in the reference (undeformed) configuration.
        fields: (n_steps, 3) T, uniform applied fields, applied one after another. Step k is
            reached by ramping from the equilibrium of step k-1 (the unloaded beam for k = 0).
        shear_modulus: optional (n_elements,) Pa, overrides the structure's moduli; used by
            graded designs where stiffness follows the particle fraction (paper Eq. 15).

    |M| of each row, |B| of each step and G lie in their :data:`~hmenv.validation.RANGES`
    (1e7 A/m, 100 T, [1, 1e12] Pa), else ValueError naming the argument.
    """

    magnetization: np.ndarray
    fields: np.ndarray
    shear_modulus: np.ndarray | None = None

    def __post_init__(self):
        mag = _ranged("magnetization", self.magnetization, (None, 3))
        fields = _ranged("fields", self.fields, (None, 3), "field")
        if fields.shape[0] == 0:
            raise ValueError("fields: at least one field step is needed")
        object.__setattr__(self, "magnetization", mag)
        object.__setattr__(self, "fields", fields)
        if self.shear_modulus is not None:
            g = _modulus(self.shear_modulus, (mag.shape[0],))
            object.__setattr__(self, "shear_modulus", g)

    @classmethod
    def _of_checked(
        cls, magnetization: np.ndarray, fields: np.ndarray, shear_modulus: np.ndarray | None
    ) -> Design:
        """The Design of arrays that have passed :meth:`__post_init__`'s checks already (a
        :class:`DesignBatch`'s rows): copies of them, not checked again (the checks take
        about 60 µs, as long as a small planar solve)."""
        design = object.__new__(cls)
        object.__setattr__(design, "magnetization", magnetization.copy())
        object.__setattr__(design, "fields", fields.copy())
        g = None if shear_modulus is None else shear_modulus.copy()
        object.__setattr__(design, "shear_modulus", g)
        return design

    @property
    def n_steps(self) -> int:
        return self.fields.shape[0]

    def check_fits(self, structure: Structure) -> None:
        """Raise ValueError if this design does not fit ``structure``'s element count."""
        if self.magnetization.shape[0] != structure.n_elements:
            raise ValueError(
                f"magnetization: expected shape ({structure.n_elements}, 3) for this structure, "
                f"got {self.magnetization.shape}"
            )


def as_design(name: str, value: object, structure: Structure | None = None) -> Design:
    """``value`` if it is a :class:`Design` (that fits ``structure``, if given); else
    ValueError naming ``name`` (``magnetization`` for the wrong element count)."""
    if not isinstance(value, Design):
        raise ValueError(f"{name}: expected a hmenv.Design, got {type(value).__name__}")
    if structure is not None:
        value.check_fits(structure)
    return value


@dataclass(frozen=True, eq=False)
class DesignBatch:
    """D designs as stacked arrays: what a population decodes to, with no Design objects.

    Attributes:
        magnetization: (D, n_elements, 3) A/m.
        fields: (D, n_steps, 3) T.
        shear_modulus: (D, n_elements) Pa, or None for the structure's moduli.

    ``batch[i]`` is design i as a :class:`Design`; :meth:`of` stacks a list of Designs.
    """

    magnetization: np.ndarray
    fields: np.ndarray
    shear_modulus: np.ndarray | None = None

    def __post_init__(self):
        mag = _ranged("magnetization", self.magnetization, (None, None, 3))  # new arrays
        fields = _ranged("fields", self.fields, (mag.shape[0], None, 3), "field")
        if mag.shape[0] == 0:
            raise ValueError("designs: at least one design is needed")
        if fields.shape[1] == 0:
            raise ValueError("fields: at least one field step is needed")
        object.__setattr__(self, "magnetization", mag)
        object.__setattr__(self, "fields", fields)
        if self.shear_modulus is not None:
            g = _modulus(self.shear_modulus, mag.shape[:2])
            object.__setattr__(self, "shear_modulus", g)

    @classmethod
    def of(cls, designs) -> DesignBatch:
        """The batch of a sequence of :class:`Design` (the same number of field steps)."""
        designs = list(designs)
        if not designs:
            raise ValueError("designs: at least one design is needed")
        for i, d in enumerate(designs):
            if not isinstance(d, Design):
                raise ValueError(f"designs: item {i} is a {type(d).__name__}, not a Design")
            if d.n_steps != designs[0].n_steps:
                raise ValueError(
                    f"designs: design {i} has {d.n_steps} field steps, not {designs[0].n_steps}"
                )
        graded = [d.shear_modulus is not None for d in designs]
        if any(graded) and not all(graded):
            raise ValueError("designs: either every design sets shear_modulus or none does")
        return cls(
            np.stack([d.magnetization for d in designs]),
            np.stack([d.fields for d in designs]),
            np.stack([d.shear_modulus for d in designs]) if all(graded) else None,
        )

    def __len__(self) -> int:
        return self.magnetization.shape[0]

    def __getitem__(self, i: int) -> Design:
        i = operator.index(i)  # one design: a slice or a list of indices is a TypeError
        g = None if self.shear_modulus is None else self.shear_modulus[i]
        return Design._of_checked(self.magnetization[i], self.fields[i], g)

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    @property
    def n_steps(self) -> int:
        return self.fields.shape[1]
