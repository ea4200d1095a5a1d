"""The side by side with PyElastica (experiments/bench_pyelastica.py), tiny: both codes'
equilibria of the q = 2 magnetic elastica cantilever against the exact elastica, on 10
elements. Needs the bench extra (PyElastica)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("elastica", reason="needs the bench extra (PyElastica)")
bench = pytest.importorskip("experiments.bench_pyelastica")


def test_settled_is_the_first_check_from_which_the_error_stays_within():
    error = np.array([0.5, 0.05, 0.2, 0.05, 0.04])
    assert bench.settled(error, 0.1) == 3
    assert bench.settled(error, 1.0) == 0
    assert bench.settled(np.array([0.05, 0.2]), 0.1) is None
    assert bench.settled(np.array([0.05, np.inf]), 0.1) is None


def test_each_code_is_compared_on_its_fastest_element_count_within_the_accuracy():
    rows = {
        ("a", 10): (2e-3, {1e-3: None}),
        ("a", 20): (5e-4, {1e-3: (5, 0.2)}),
        ("a", 30): (2e-4, {1e-3: (5, 0.1)}),
        ("b", 10): (2e-3, {1e-3: None}),
    }
    assert bench._cheapest(rows, "a", 1e-3) == (30, 5, 0.1)
    assert bench._cheapest(rows, "b", 1e-3) is None


@pytest.mark.slow
def test_both_codes_reach_the_exact_elastica_within_their_discretisation():
    # At 10 elements the tip errors are 1.1e-3 L (hmenv) and 1.7e-3 L (PyElastica); at 20,
    # 2.8e-4 and 4.0e-4 L: both second order in the element length.
    n = 10
    hmenv_error, iterations = bench.hmenv_tip_error(n)
    assert hmenv_error < 1.3e-3 and iterations < 20
    # The tuned settings (one load increment, a looser Newton tolerance) find the same tip.
    tuned_error, tuned_iterations = bench.hmenv_tip_error(n, bench.TUNED)
    assert abs(tuned_error - hmenv_error) < 1e-7 and tuned_iterations < iterations
    time_step = bench.stable_time_step(n)
    _, tips = bench.pyelastica_run(n, bench.TIME_STEP_FRACTION * time_step, duration=0.25)
    error = bench.tip_error(tips)
    assert error[-1] < 2e-3  # the exact elastica (the straight beam is 0.52 L from it)
    assert np.linalg.norm(tips[-20:] - tips[-1], axis=-1).max() < 1e-6  # settled
    assert bench.settled(error, 2e-3) is not None
    # Above the stable step the run blows up.
    _, unstable = bench.pyelastica_run(n, 1.3 * time_step, duration=0.02)
    assert not np.all(bench.tip_error(unstable) < 1.0)
