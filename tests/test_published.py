"""The paper's published designs reproduce its published errors (docs/model.md, "The paper's
cases"), and the independent exact solver's errors of them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from helpers import PUBLISHED_DESIGNS, paper_beam, paper_targets

import hmenv


@pytest.mark.parametrize("row", sorted(PUBLISHED_DESIGNS))
def test_published_design_reproduces_the_published_error(row, beam):
    published = PUBLISHED_DESIGNS[row]
    res = hmenv.simulate(beam, published.design(), symmetry="planar")  # the paper's idealisation
    # In the plane every step converges without a jump; ``stable`` tells 3-D stability, which
    # some of these designs lack (test_stability.py).
    assert res.all_converged and not res.jumped.any()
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
        res = hmenv.simulate(paper_beam(20 * k), published.design(20 * k), symmetry="planar")
        errors.append(float(hmenv.total_error(res.nodes[:, ::k], targets)))
    assert abs(errors[1] - independent) < 0.0002
    assert abs(errors[1] - independent) < abs(errors[0] - independent) + 1e-5


def test_the_readme_quotes_the_paper_data():
    # README, "Validation": its published and independent columns are hmenv.paper's numbers.
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    names = {
        "Table 3 GA": "table3-ga",
        "Table 3 PSO": "table3-pso",
        "Table 4 parabola PSO": "parabola-pso",
        "Table 4 parabola GA": "parabola-ga",
        "Table 4 sine GA": "sine-ga",
        "Table 4 sine PSO": "sine-pso",
    }
    for label, name in names.items():
        row = re.search(rf"^\| {label} \|(.*)\|$", readme, flags=re.M)
        assert row, label
        cells = [float(c.strip().rstrip("%")) for c in row.group(1).split("|")]
        published = PUBLISHED_DESIGNS[name]
        assert cells[0] == pytest.approx(100 * published.published_error, abs=1e-9)
        assert cells[-1] == pytest.approx(100 * published.independent_error, abs=1e-9)
