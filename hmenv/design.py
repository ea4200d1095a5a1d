"""Design: what is programmed into a beam (magnetization) and what is applied to it (fields)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .plotting import millitesla  # noqa: F401  (its home is hmenv.plotting; kept importable)
from .validation import finite_array, positive

if TYPE_CHECKING:
    from .structure import Structure


@dataclass(frozen=True, eq=False)
class Design:
    """Per-element remanent magnetization and the sequence of applied fields.

    Attributes:
        magnetization: (n_elements, 3) A/m, in the reference (undeformed) configuration.
        fields: (n_steps, 3) T, uniform applied fields, applied one after another. Step k is
            reached by ramping from the equilibrium of step k-1 (the unloaded beam for k = 0).
        shear_modulus: optional (n_elements,) Pa, overrides the structure's moduli; used by
            graded designs where stiffness follows the particle fraction (paper Eq. 15).
    """

    magnetization: np.ndarray
    fields: np.ndarray
    shear_modulus: np.ndarray | None = None

    def __post_init__(self):
        mag = finite_array("magnetization", self.magnetization, (None, 3))
        fields = finite_array("fields", self.fields, (None, 3))
        if fields.shape[0] == 0:
            raise ValueError("fields: at least one field step is needed")
        object.__setattr__(self, "magnetization", mag)
        object.__setattr__(self, "fields", fields)
        if self.shear_modulus is not None:
            g = positive("shear_modulus", self.shear_modulus, (mag.shape[0],))
            object.__setattr__(self, "shear_modulus", g)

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
