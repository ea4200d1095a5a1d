"""Library arguments at the edges: wrong types name the argument, text and complex values are
never read as numbers, sizes are bounded before anything is allocated."""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers import paper_beam, published_design

import hmenv
from hmenv import tasks
from hmenv.validation import finite_array


def test_simulate_names_an_argument_of_the_wrong_type():
    beam, design = paper_beam(), published_design("table3-pso")
    for args, message in [
        (("beam", design), "structure: expected a hmenv.Structure, got str"),
        ((None, design), "structure: expected a hmenv.Structure, got NoneType"),
        ((beam, None), "design: expected a hmenv.Design, got NoneType"),
        ((beam, np.zeros((20, 3))), "design: expected a hmenv.Design, got ndarray"),
    ]:
        with pytest.raises(ValueError, match=message):
            hmenv.simulate(*args)


def test_simulate_batch_names_an_argument_of_the_wrong_type():
    design = published_design("table3-pso")
    with pytest.raises(ValueError, match="structure: expected a hmenv.Structure, got str"):
        hmenv.simulate_batch("beam", [design])
    with pytest.raises(ValueError, match=r"designs: .*got one Design \(use simulate\)"):
        hmenv.simulate_batch(paper_beam(), design)


@pytest.mark.parametrize(
    "value, message",
    [
        ("1000", "expected numbers, got text"),
        ([1.0, "2"], "expected numbers, got text"),
        ([b"1"], "expected numbers, got text"),
        ([1 + 2j], "expected real numbers, got complex"),
        (np.array([1.0, 2.0], dtype=object) * 1j, "expected real numbers, got complex"),
        ([[1.0, 2.0], [3.0]], "cannot be read as a numeric array"),
    ],
)
def test_text_and_complex_values_are_refused(value, message):
    with pytest.raises(ValueError, match=f"x: {message}"):
        finite_array("x", value)


def test_numbers_still_read():
    np.testing.assert_array_equal(finite_array("x", [1, 2.5, np.float32(3)]), [1.0, 2.5, 3.0])
    assert finite_array("x", 7).shape == ()


def test_text_is_refused_where_a_beam_is_built():
    with pytest.raises(ValueError, match="length: expected numbers, got text"):
        hmenv.Beam.cantilever("0.0175", 1e-3, 1e-3, 20, 303e3)
    with pytest.raises(ValueError, match="magnetization: expected numbers, got text"):
        hmenv.Design([["1000", 0, 0]], [[0, 0, 0.01]])


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"n_elements": 20_000_000}, r"n_elements: expected an int in \[1, 100000\]"),
        ({"n_elements": "40"}, "n_elements: expected an int"),
        ({"n_elements": 40.0}, "n_elements: expected an int"),
        ({"n_elements": 0}, "n_elements: expected an int"),
        ({"segments": 30}, r"segments: expected an int in \[1, 20\]"),
        ({"segments": ["10", "10"]}, "segments: expected an int or a sequence of ints"),
    ],
)
def test_task_sizes_are_checked_before_anything_is_built(overrides, message):
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=message):
        tasks.make("table3", **overrides)
    assert time.perf_counter() - t0 < 0.5
    if "n_elements" in overrides:  # also without building the task
        with pytest.raises(ValueError, match=message):
            tasks.element_count("table3", **overrides)


def test_a_design_of_the_wrong_type_is_named_where_it_is_saved_or_made(tmp_path):
    # was AttributeError: 'str' object has no attribute 'check_fits'
    task = tasks.make("table3")
    with pytest.raises(ValueError, match="design: expected a hmenv.Design, got str"):
        hmenv.designio.save_design(tmp_path / "d.json", "table3", "x")
    with pytest.raises(ValueError, match="design: expected a hmenv.Design, got NoneType"):
        hmenv.fabrication.segment_table(task, None)
    with pytest.raises(ValueError, match="design: expected a hmenv.Design, got list"):
        hmenv.fabrication.make_plan(task, [], draws=0)
    assert not (tmp_path / "d.json").exists()


def test_target_curves_name_a_bad_count_or_function():
    # were a target of no element (n_elements=0), IndexError (-1) and TypeError (None)
    for n in (0, -1, 2.5):
        with pytest.raises(ValueError, match="n_elements: "):
            hmenv.targets.graph(lambda x: 0 * x, 0.0175, n)
    with pytest.raises(ValueError, match="func: expected a function, got NoneType"):
        hmenv.targets.graph(None, 0.0175, 10)
    with pytest.raises(ValueError, match="curve: expected a function, got str"):
        hmenv.targets.parametric("t", 1.0, 0.0175, 10)
