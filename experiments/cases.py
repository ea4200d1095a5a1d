"""The paper's beam and published designs for the experiments: names kept from before
:mod:`hmenv.paper` held them (that module is their one home)."""

from __future__ import annotations

import hmenv
from hmenv import paper
from hmenv.paper import beam as paper_beam

__all__ = ["TABLE3_PSO", "hybrid_design", "paper_beam", "table3_pso"]

#: Table 3, PSO row: |M| (kA/m) and theta_M (deg) per segment; B = 30 mT along +x.
TABLE3_PSO = (
    paper.PUBLISHED_DESIGNS["table3-pso"].magnitudes_ka_m,
    paper.PUBLISHED_DESIGNS["table3-pso"].angles_deg,
)


def hybrid_design(magnitude_ka_m, angle_deg, fields, n_elements: int = 20) -> hmenv.Design:
    """A Design from per-segment |M| (kA/m) and theta_M (deg, +x towards +z), fields in T."""
    return hmenv.Design(paper.hybrid_magnetization(magnitude_ka_m, angle_deg, n_elements), fields)


def table3_pso(n_elements: int = 20) -> tuple[hmenv.Beam, hmenv.Design]:
    """(beam, design) of the Table 3 PSO case at ``n_elements`` (a multiple of 10)."""
    return paper_beam(n_elements), paper.published_design("table3-pso", n_elements)
