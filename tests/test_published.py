"""The paper's published designs reproduce its published errors (docs/model.md, "The paper's
cases"), and the independent exact solver's errors of them."""

from __future__ import annotations

import pytest
from helpers import PUBLISHED_DESIGNS, paper_beam, paper_targets

import hmenv


@pytest.mark.parametrize("row", sorted(PUBLISHED_DESIGNS))
def test_published_design_reproduces_the_published_error(row, beam):
    published = PUBLISHED_DESIGNS[row]
    res = hmenv.simulate(beam, published.design())
    assert res.all_converged and res.stable.all() and not res.jumped.any()
    error = float(hmenv.total_error(res.nodes, paper_targets(published.task)))
    assert error == pytest.approx(published.published_error, abs=0.0015)
    assert error == pytest.approx(published.independent_error, abs=0.0015)


@pytest.mark.parametrize("row", ["table3-pso", "parabola-pso"])
def test_refined_mesh_converges_to_the_independent_solver(row):
    published = PUBLISHED_DESIGNS[row]
    independent = published.independent_error
    targets = paper_targets(published.task)
    errors = []
    for k in (2, 4):
        res = hmenv.simulate(paper_beam(20 * k), published.design(20 * k))
        errors.append(float(hmenv.total_error(res.nodes[:, ::k], targets)))
    assert abs(errors[1] - independent) < 0.0002
    assert abs(errors[1] - independent) < abs(errors[0] - independent) + 1e-5
