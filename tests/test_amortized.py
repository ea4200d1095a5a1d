"""hmenv.amortized: a designer trained through the solver; saved, resumed and loaded."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

import hmenv.tasks
from hmenv.cli import main

torch = pytest.importorskip("torch", reason="needs the torch (or rl) extra")
amortized = pytest.importorskip("hmenv.amortized")

#: One training target, every step: the solver's error alone must fit it.
TINY = amortized.TrainSettings(
    train_solves=120, batch=1, validation=1, pool_share=0.01, validate_every=10,
    hidden=(32, 32), learning_rate=1e-2, checkpoint_every=10, warmup_epochs=0,
)  # fmt: skip


@pytest.fixture(scope="module")
def table1():
    return hmenv.tasks.make("table1")


@pytest.fixture(scope="module")
def trained(table1, tmp_path_factory):
    out = tmp_path_factory.mktemp("designer")
    return out, amortized.train(table1, out, TINY)


@pytest.mark.slow
def test_training_lowers_the_solved_error(trained):
    out, designer = trained
    curve = json.loads((out / "curve.json").read_text())
    assert curve[-1]["solves"] <= TINY.train_solves
    assert curve[-1]["train_median"] < 0.3 * curve[1]["train_median"]
    for name in ("designer.json", "designer.pt", "training.png", "training.rrd", "pool.npz"):
        assert (out / name).stat().st_size > 0


@pytest.mark.slow
def test_the_warm_up_on_the_planted_designs_starts_lower(table1, tmp_path):
    """Regression onto the pool's own designs (no solve) before any solver step: the
    validation error where training starts is below that of the untrained network."""
    start = dataclasses.replace(TINY, train_solves=600, validation=16, pool_share=0.9)
    first = []
    for name, epochs in (("cold", 0), ("warm", 100)):
        settings = dataclasses.replace(start, warmup_epochs=epochs)
        if name == "warm":  # the same pool (the same seed draws it): no need to solve it again
            (tmp_path / name).mkdir()
            shutil.copy(tmp_path / "cold" / "pool.npz", tmp_path / name)
        amortized.train(table1, tmp_path / name, settings)
        first.append(json.loads((tmp_path / name / "curve.json").read_text())[0])
    assert first[0]["step"] == first[1]["step"] == 0
    assert first[1]["validation_median"] < 0.8 * first[0]["validation_median"]


@pytest.mark.slow
def test_load_proposes_what_was_trained(trained, table1):
    out, designer = trained
    targets = amortized.held_out_targets(table1, 5)
    x = amortized.load(out).propose(targets)
    assert x.shape == (5, table1.dimension) and np.all(np.abs(x) <= 1)
    np.testing.assert_array_equal(x, designer.propose(targets))
    errors = table1.evaluate_detailed(x, targets=targets)[0]
    assert np.all(np.isfinite(errors))


@pytest.mark.slow  # two more training runs
def test_an_interrupted_run_resumes_to_the_same_designer(trained, table1, tmp_path):
    out, designer = trained

    def stop_at_the_second_point(point):
        if point["step"] == 2 * TINY.validate_every:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        amortized.train(table1, tmp_path, TINY, progress=stop_at_the_second_point)
    assert (tmp_path / "checkpoint.pt").exists() and not (tmp_path / "designer.pt").exists()
    resumed = amortized.train(table1, tmp_path, TINY)
    for a, b in zip(resumed.network.parameters(), designer.network.parameters(), strict=True):
        assert torch.equal(a, b)


def test_other_settings_into_the_same_folder_are_refused(trained, table1):
    out, _ = trained
    other = dataclasses.replace(TINY, train_solves=900)
    with pytest.raises(ValueError, match="out: .* holds a run of other settings"):
        amortized.train(table1, out, other)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"family": "zigzag"}, "family"),
        ({"seed": amortized.HELD_OUT_SEED}, "seed"),
        ({"batch": 0}, "batch"),
        ({"learning_rate": float("nan")}, "learning_rate"),
        ({"learning_rate": "fast"}, "learning_rate"),
        ({"pool_share": True}, "pool_share"),
        ({"hidden": (32, 0)}, "hidden"),
    ],
)
def test_bad_settings_name_the_setting(kwargs, match):
    with pytest.raises(ValueError, match=match):
        amortized.TrainSettings(**kwargs)


def test_magnitudes_and_angles_come_out_in_polar_form():
    """Table 3's segments are (|M|, theta) pairs: the network's two outputs of a segment are
    a vector whose norm gives |M| and whose direction gives theta."""
    task = hmenv.tasks.make("table3")
    kinds = amortized.coordinate_kinds(task)
    assert kinds.tolist() == [amortized.MAGNITUDE, amortized.ANGLE] * 10
    net = amortized.DesignNetwork(7, kinds, (8,))
    z = torch.randn(100, 7) * 10
    u = net(z)
    assert u.shape == (100, task.dimension) and torch.all(u.abs() <= 1)
    a, b = net.body(z)[:, 0], net.body(z)[:, 1]
    theta = torch.pi * (u[:, 1] + 1)
    torch.testing.assert_close(torch.cos(theta), a / torch.hypot(a, b))
    torch.testing.assert_close(u[:, 0], 2 * torch.tanh(torch.hypot(a, b)) - 1)


@pytest.mark.slow  # a training run through the command
def test_the_command_trains_and_reports(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["amortize", "table1", "--train-solves", "400", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "validation median error" in printed and (out / "designer.json").exists()
    assert main(["amortize", "table1", "--family", "zigzag", "--out", str(out)]) == 2


@pytest.mark.slow  # a search through the command
def test_a_search_starts_from_the_designer(trained, tmp_path):
    """hmenv design --init FOLDER: the agent's first design is the designer's proposal for
    the task's own targets."""
    out, designer = trained
    result = tmp_path / "search"
    argv = ["design", "table1", "--agent", "lbfgs", "--budget", "5", "--init", str(out),
            "--out", str(result)]  # fmt: skip
    assert main(argv) == 0
    saved = json.loads((result / "design.json").read_text())
    proposal = designer.propose(hmenv.tasks.make("table1").targets[None])[0]
    np.testing.assert_allclose(saved["meta"]["hyperparameters"]["x0"], proposal)
