"""Design files at the edges: text for numbers, unknown keys, deep nesting, oversize tasks."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import hmenv
from hmenv import designio


@pytest.fixture
def design_file(tmp_path):
    task = hmenv.tasks.make("swimmer-parabola")
    design = task.space.decode(np.random.default_rng(0).uniform(-1, 1, task.dimension))
    return designio.save_design(tmp_path / "d.json", task.name, design, error=0.5)


def _edit(path, **changes):
    doc = json.loads(path.read_text())
    doc.update(changes)
    path.write_text(json.dumps(doc))
    return path


def test_a_saved_file_loads_back(design_file):
    task, design, meta = designio.load_task_design(design_file)
    assert task.name == "swimmer-parabola" and meta == {"error": 0.5}
    assert design.magnetization.shape == (20, 3)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"magnetization": [["1000", 0, 0]] * 20}, "magnetization: expected numbers, got text"),
        ({"fields": [["0", 0, "0.01"], [0, 0, -0.01]]}, "fields: expected numbers, got text"),
        ({"shear_modulus": ["303000"] * 20}, "shear_modulus: expected numbers, got text"),
        ({"task_overrides": {"n_elements": "20"}}, "task_overrides: n_elements: expected an int"),
        ({"task_overrides": {"length": "0.0175"}}, "task_overrides: length: expected numbers"),
        ({"task_overrides": {"n_elements": True}}, "task_overrides: n_elements: expected an int"),
        ({"version": "1"}, "version: expected 1, got '1'"),
        ({"version": True}, "version: expected 1, got True"),
    ],
)
def test_strings_are_never_taken_for_numbers(design_file, changes, message):
    _edit(design_file, **changes)
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        designio.load_task_design(design_file)


def test_unknown_or_misspelt_keys_are_named(design_file):
    doc = json.loads(design_file.read_text())
    doc["magnetisation"] = doc.pop("magnetization")
    design_file.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="file: unknown key\\(s\\) 'magnetisation'"):
        designio.load_task_design(design_file)
    _edit(design_file, magnetization=doc["magnetisation"])
    doc = json.loads(design_file.read_text())
    del doc["magnetisation"]
    doc["units"]["field"] = "T"
    design_file.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="units: unknown key\\(s\\) 'field'"):
        designio.load_task_design(design_file)
    _edit(design_file, units={"magnetization": "A/m", "fields": "T"})
    with pytest.raises(ValueError, match="units.shear_modulus: missing"):
        designio.load_task_design(design_file)


def test_deep_nesting_is_a_value_error(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match="file: nested too deeply"):
        designio.load_task_design(path)


def test_an_oversize_task_is_refused_before_it_is_built(design_file):
    _edit(design_file, task_overrides={"n_elements": 20_000_000})
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"task_overrides: n_elements: expected an int in \[1, "):
        designio.load_task_design(design_file)
    assert time.perf_counter() - t0 < 1.0
    # A bounded task whose arrays do not match it is refused before the beam is built.
    _edit(design_file, task_overrides={"n_elements": 40_000})
    t0 = time.perf_counter()
    with pytest.raises(
        ValueError,
        match=r"magnetization: expected a list of 40000 rows \(one per element\), got 20 rows",
    ):
        designio.load_task_design(design_file)
    assert time.perf_counter() - t0 < 1.0


def test_a_name_among_the_task_overrides_is_refused_naming_it(design_file):
    # was a TypeError (make() got the name twice)
    _edit(design_file, task_overrides={"name": "other"})
    with pytest.raises(ValueError, match="^task_overrides.name: the task is named by"):
        designio.load_task_design(design_file)


def test_field_range_errors_print_plain_numbers(design_file):
    _edit(design_file, fields=[[0.0, 0.0, 0.05], [0.0, 0.0, -0.01]])
    with pytest.raises(ValueError) as exc:
        designio.load_task_design(design_file)
    message = str(exc.value)
    assert "np." not in message
    assert "fields: step 1 = (0, 0, 50) mT is outside task 'swimmer-parabola'" in message
    assert "B in [0, 30] mT along (0, 0, 1)" in message
