"""The ``hmenv`` command end to end on tiny budgets, and the design-file format."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import threading
import types

import numpy as np
import pytest
from rerun.chunk import RrdReader

import hmenv
from hmenv import cli, designio
from hmenv.physics import compilecache, warmup


def rows(path) -> dict:
    """entity path -> temporal rows in a recording."""
    out = {}
    for chunk in RrdReader(path).stream():
        if not chunk.is_static:
            out[chunk.entity_path] = out.get(chunk.entity_path, 0) + chunk.num_rows
    return out


@pytest.fixture
def design_file(tmp_path):
    task = hmenv.tasks.make("swimmer-parabola")
    design = task.space.decode(np.random.default_rng(0).uniform(-1, 1, task.dimension))
    return designio.save_design(tmp_path / "d.json", task.name, design, error=0.5)


class FakeAgent:
    """Stand-in with the agents contract: generations of 10 random designs."""

    uses_gradient = False

    def run(self, task, budget, seed, callback=None):
        rng = np.random.default_rng(seed)
        best_error, best_x, used, history = np.inf, None, 0, []
        while used < budget:
            X = rng.uniform(-1, 1, (min(10, budget - used), task.dimension))
            errors = task.evaluate(X)
            used += len(X)
            if errors.min() < best_error:
                best_error, best_x = float(errors.min()), X[errors.argmin()].copy()
            history.append({"best_error": best_error, "mean_error": errors.mean()})
            if callback is not None and callback(len(history) - 1, X, errors, None):
                break
        return types.SimpleNamespace(
            best_error=best_error,
            best_x=best_x,
            best_design=task.space.decode(best_x),
            n_evaluations=used,
            history=history,
        )


@pytest.fixture
def fake_agents(monkeypatch):
    module = types.ModuleType("agents")
    module.make = lambda name, **kwargs: FakeAgent()
    monkeypatch.setitem(sys.modules, "hmenv.agents", module)


@pytest.mark.slow
def test_help_of_every_subcommand(capsys):
    out = subprocess.run(
        [sys.executable, "-m", "hmenv.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for command in ("tasks", "design", "replay", "simulate", "benchmark"):
        assert command in out
    for command in ("tasks", "design", "replay", "simulate", "benchmark"):
        with pytest.raises(SystemExit) as exc:
            cli.main([command, "--help"])
        assert exc.value.code == 0
        assert "usage" in capsys.readouterr().out


def test_tasks_lists_domains_and_fields(capsys):
    assert cli.main(["tasks"]) == 0
    out = capsys.readouterr().out
    for name in hmenv.tasks.names():
        assert f"{name}:" in out
    assert "hybrid |M| in {0, 38, 76, 114} kA/m" in out
    assert "B in [-30, 0] mT along (0, 0, 1)" in out  # swimmer step 2
    assert "fixed (30, 0, 0) mT" in out  # table3


def test_design_writes_everything(tmp_path, fake_agents, capsys):
    out = tmp_path / "run"
    code = cli.main(
        ["design", "table3", "--agent", "fake", "--budget", "30", "--seed", "1", "--out", str(out)]
    )
    assert code == 0
    assert "best error" in capsys.readouterr().out
    name, design, meta = designio.load_design(out / "design.json")
    assert name == "table3" and meta["agent"] == "fake" and meta["n_evaluations"] == 30
    task = hmenv.tasks.make("table3")
    assert meta["error"] == pytest.approx(task.evaluate(np.array([meta["x"]]))[0])
    with (out / "magnetization.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == task.space.n_segments and table[0]["elements"] == "1-2"
    assert (out / "shapes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    got = rows(out / "search.rrd")
    assert got["/search/best_error"] == 3  # one row per generation
    assert got["/morph/beam"] > 1 and got["/search/best/beam"] >= 1


def test_design_with_a_real_agent(tmp_path):
    pytest.importorskip("hmenv.agents")
    rrd = tmp_path / "rec" / "s.rrd"
    args = ["design", "table3", "--agent", "random", "--budget", "20", "--out", str(tmp_path)]
    assert cli.main([*args, "--rrd", str(rrd)]) == 0
    assert designio.load_design(tmp_path / "design.json")[0] == "table3"
    assert rows(rrd)["/search/best_error"] >= 1


def test_design_without_agents(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "hmenv.agents", None)  # import agents raises ImportError
    assert cli.main(["design", "table3", "--agent", "pso", "--out", str(tmp_path)]) == 1
    assert "agents package is not available" in capsys.readouterr().err


@pytest.mark.parametrize(
    "solver, timelines", [("static", 2), pytest.param("explicit", 3, marks=pytest.mark.slow)]
)
def test_replay(design_file, tmp_path, solver, timelines, capsys):
    rrd = tmp_path / f"{solver}.rrd"
    assert cli.main(["replay", str(design_file), "--solver", solver, "--rrd", str(rrd)]) == 0
    assert "frames" in capsys.readouterr().out
    chunks = [c for c in RrdReader(rrd).stream() if c.entity_path == "/morph/beam"]
    assert len(set(chunks[0].timeline_names) - {"log_time"}) == timelines
    assert rows(rrd)["/morph/target"] == 2


def test_replay_spawn_without_display_saves(design_file, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    rrd = tmp_path / "s.rrd"
    assert cli.main(["replay", str(design_file), "--spawn", "--rrd", str(rrd)]) == 0
    assert "no display" in capsys.readouterr().err
    assert rows(rrd)["/morph/beam"] > 1


def test_simulate_prints_errors(design_file, capsys):
    assert cli.main(["simulate", str(design_file)]) == 0
    out = capsys.readouterr().out
    task, design = hmenv.tasks.make("swimmer-parabola"), designio.load_design(design_file)[1]
    res = hmenv.simulate(task.structure, design)
    for k in range(2):
        assert f"{100 * hmenv.relative_error(res.nodes[k], task.targets[k]):.3f}" in out
    assert "total error" in out


def test_design_file_round_trips_exactly(tmp_path):
    task = hmenv.tasks.make("table1")  # graded: has a shear modulus per element
    design = task.space.decode(np.random.default_rng(1).uniform(-1, 1, task.dimension))
    meta = {"error": 0.1 / 3, "x": np.linspace(-1, 1, 3), "agent": "ga"}
    designio.save_design(tmp_path / "d.json", task.name, design, **meta)
    name, back, back_meta = designio.load_design(tmp_path / "d.json")
    assert name == "table1"
    np.testing.assert_array_equal(back.magnetization, design.magnetization)
    np.testing.assert_array_equal(back.fields, design.fields)
    np.testing.assert_array_equal(back.shear_modulus, design.shear_modulus)
    assert back_meta == {"error": 0.1 / 3, "x": [-1.0, 0.0, 1.0], "agent": "ga"}


def test_magnetization_table(tmp_path):
    task = hmenv.tasks.make("table3")
    theta = np.radians(np.arange(10) * 36.0)
    seg = 76e3 * np.stack([np.cos(theta), 0 * theta, np.sin(theta)], axis=1)
    design = hmenv.Design(np.repeat(seg, 2, axis=0), [[0.03, 0, 0]])
    designio.write_magnetization_table(tmp_path / "t.csv", task, design)
    with (tmp_path / "t.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert tuple(table[0]) == designio.TABLE_COLUMNS
    assert [r["elements"] for r in table[:2]] == ["1-2", "3-4"]
    assert [float(r["theta_M_deg"]) for r in table] == pytest.approx(np.arange(10) * 36.0)
    assert {float(r["M_kA_per_m"]) for r in table} == {76.0}
    assert float(table[2]["Mz_A_per_m"]) == pytest.approx(76e3 * np.sin(theta[2]), rel=1e-6)
    assert {float(r["G_kPa"]) for r in table} == {303.0}


def _edit(path, **changes):
    doc = json.loads(path.read_text())
    doc.update(changes)
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"magnetization": [[0.0, 0.0]] * 20}, "magnetization"),  # wrong shape
        ({"magnetization": [[200e3, 0.0, 0.0]] * 20}, "magnetization"),  # above 114 kA/m
        ({"fields": [[0.0, 0.0, 0.05], [0.0, 0.0, -0.01]]}, "fields"),  # above 30 mT
        ({"fields": [[0.0, 0.0, 0.01]]}, "fields"),  # one step short
        ({"task": "table9"}, "task"),
        ({"format": "other"}, "format"),
        ({"units": {"magnetization": "kA/m", "fields": "T", "shear_modulus": "Pa"}}, "units"),
        ({"shear_modulus": [-1.0] * 20}, "shear_modulus"),
    ],
)
def test_bad_design_file_exits_2_naming_the_field(design_file, changes, field, capsys):
    _edit(design_file, **changes)
    for command in ("simulate", "replay"):
        assert cli.main([command, str(design_file)]) == 2
        err = capsys.readouterr().err
        assert f"{design_file}: {field}" in err, err


def test_a_design_for_an_overridden_task_replays_on_that_task(tmp_path, capsys):
    overrides = {"n_elements": 40, "segments": 20}
    task = hmenv.tasks.make("table3", **overrides)
    design = task.space.decode(np.random.default_rng(2).uniform(-1, 1, task.dimension))
    path = designio.save_design(tmp_path / "d.json", "table3", design, task_overrides=overrides)
    back_task, back, _ = designio.load_task_design(path)
    assert back_task.structure.n_elements == 40 and back_task.space.dimension == task.dimension
    np.testing.assert_array_equal(back.magnetization, design.magnetization)
    with pytest.raises(ValueError, match="magnetization|elements"):
        designio.save_design(tmp_path / "e.json", "table3", design)  # 40 rows, 20 elements
    with pytest.raises(ValueError, match="task_overrides"):
        designio.save_design(tmp_path / "e.json", "table3", design, task_overrides={"bad": 1})
    assert cli.main(["simulate", str(path)]) == 0
    assert "total error" in capsys.readouterr().out
    _edit(path, task_overrides={"n_elements": [40]})
    assert cli.main(["simulate", str(path)]) == 2
    assert f"{path}: task_overrides" in capsys.readouterr().err


def test_unreadable_design_files_exit_2(tmp_path, capsys):
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "list.json").write_text("[]")
    for name, field in (("bad.json", "file"), ("list.json", "file"), ("missing.json", "")):
        assert cli.main(["simulate", str(tmp_path / name)]) == 2
        assert f"{tmp_path / name}: {field}" in capsys.readouterr().err


def test_an_rl_agent_without_its_extra_exits_with_the_install_command(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import now raises
    argv = ["design", "table3", "--agent", "sac", "--budget", "3", "--out", str(tmp_path)]
    assert cli.main(argv) == 1  # an optional package is missing (docs/how-to/cli.md)
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "pip install" in err


# --- the edges: every mistake is one line and exit code 2 -----------------------------------


def run_cli(argv, capsys) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``hmenv argv`` run in this process."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_exit_2(code, err, *needles):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["design", "table3", "--agent", "pso", "--budget", "0"], "--budget"),
        (["design", "table3", "--agent", "pso", "--seed", "-1"], "--seed"),
        (["design", "table3", "--agent", "pso", "--budget", "1e3"], "--budget"),
        (["design", "table9", "--agent", "pso"], "TASK"),
        (["design", "table3"], "--agent"),
        (["simulate"], "design"),
        (["simulate", "d.json", "--time-step", "-1"], "--time-step"),
        (["simulate", "d.json", "--time-step", "nan"], "--time-step"),
        (["replay", "d.json", "--solver", "implicit"], "--solver"),
        (["nosuch"], "COMMAND"),
    ],
)
def test_command_line_mistakes_are_one_line_and_exit_2(argv, needle, capsys):
    code, _, err = run_cli(argv, capsys)
    assert_one_line_exit_2(code, err, needle)


def test_time_step_only_with_the_explicit_solver(design_file, capsys):
    code, _, err = run_cli(["simulate", str(design_file), "--time-step", "1e-6"], capsys)
    assert_one_line_exit_2(code, err, "--time-step: applies to --solver explicit only")


@pytest.mark.slow
def test_explicit_on_a_network_beam_picks_or_takes_a_time_step(tmp_path, capsys):
    # Table 6's 8.75 mm wide beams bend fast in their plane: 1e-5 s is above their limit, so
    # the solver takes 0.9 of the limit by itself and says so; a step above it is refused.
    task = hmenv.tasks.make("network-1")
    design = task.space.decode(np.zeros(task.dimension))
    path = designio.save_design(tmp_path / "n1.json", task.name, design)
    code, out, err = run_cli(["simulate", str(path), "--solver", "explicit"], capsys)
    assert code == 0 and "stability limit" in err and "network-1 (explicit solver)" in out
    code, _, err = run_cli(
        ["simulate", str(path), "--solver", "explicit", "--time-step", "1e-5"], capsys
    )
    assert_one_line_exit_2(code, err, "stability limit", "(set --time-step)")
    code, out, err = run_cli(
        ["simulate", str(path), "--solver", "explicit", "--time-step", "4e-6"], capsys
    )
    assert code == 0, err
    assert "network-1 (explicit solver)" in out and "500000" in out  # 2 s at 4e-6 s


def test_deep_nesting_is_one_line(tmp_path, capsys):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    code, _, err = run_cli(["simulate", str(path)], capsys)
    assert_one_line_exit_2(code, err, "nested too deeply")
    deep = "[" * 100_000 + "]" * 100_000
    code, _, err = run_cli(["design", "table3", "--agent", "pso", "-p", f"x={deep}"], capsys)
    assert_one_line_exit_2(code, err, "nested too deeply")


def test_an_oversize_task_override_is_refused_at_once(design_file, capsys):
    _edit(design_file, task_overrides={"n_elements": 20_000_000})
    code, _, err = run_cli(["replay", str(design_file)], capsys)
    assert_one_line_exit_2(code, err, "task_overrides: n_elements")


def test_an_unwritable_out_is_one_line(tmp_path, fake_agents, capsys):
    (tmp_path / "file").write_text("")
    argv = [
        "design",
        "table3",
        "--agent",
        "fake",
        "--budget",
        "10",
        "--out",
        str(tmp_path / "file"),
    ]
    code, _, err = run_cli(argv, capsys)
    assert_one_line_exit_2(code, err)


class InterruptedAgent(FakeAgent):
    """A FakeAgent on which Ctrl-C lands after ``after`` generations."""

    def __init__(self, after):
        self.after = after

    def run(self, task, budget, seed, callback=None):
        def interrupting(generation, X, errors, state):
            if generation >= self.after:
                raise KeyboardInterrupt
            return callback(generation, X, errors, state)

        return super().run(task, budget, seed, interrupting)


def test_ctrl_c_writes_the_best_design_so_far_and_exits_130(tmp_path, monkeypatch, capsys):
    module = types.ModuleType("agents")
    module.make = lambda name, **kwargs: InterruptedAgent(after=2)
    monkeypatch.setitem(sys.modules, "hmenv.agents", module)
    out = tmp_path / "run"
    argv = ["design", "table3", "--agent", "fake", "--budget", "100", "--out", str(out)]
    code, stdout, err = run_cli(argv, capsys)
    assert code == 130
    assert err.strip().splitlines()[-1].startswith("hmenv: interrupted after 20 solves")
    assert "Traceback" not in err and "best error" not in stdout
    name, design, meta = designio.load_design(out / "design.json")
    assert meta["interrupted"] is True and meta["n_evaluations"] == 20
    task = hmenv.tasks.make("table3")
    assert meta["error"] == pytest.approx(task.evaluate(np.array([meta["x"]]))[0])
    assert meta["error"] == pytest.approx(meta["search_best_error"])
    assert (out / "magnetization.csv").exists() and (out / "shapes.png").exists()


def test_ctrl_c_before_the_first_solve_writes_nothing(tmp_path, monkeypatch, capsys):
    module = types.ModuleType("agents")
    module.make = lambda name, **kwargs: InterruptedAgent(after=0)
    monkeypatch.setitem(sys.modules, "hmenv.agents", module)
    out = tmp_path / "run"
    argv = ["design", "table3", "--agent", "fake", "--budget", "100", "--out", str(out)]
    code, _, err = run_cli(argv, capsys)
    assert code == 130 and "before the first solve" in err
    assert not (out / "design.json").exists()


def test_cold_kernels_are_announced_and_compiled_before_the_progress_bar(
    tmp_path, fake_agents, monkeypatch, capsys
):
    import tqdm

    from hmenv import rerun_log

    order = []
    warm_up, bar = rerun_log.warm_up, tqdm.tqdm

    def counted_warm_up(solver="static", gradient=False):
        order.append(f"warm_up {solver} gradient={gradient}")
        warm_up(solver, gradient)

    class CountedBar(bar):
        def __init__(self, *args, **kwargs):
            order.append("bar")
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(rerun_log, "warm_up", counted_warm_up)  # the search recorder's
    monkeypatch.setattr(tqdm, "tqdm", CountedBar)
    monkeypatch.setattr(compilecache, "kernels_cached", lambda names=(): False)
    monkeypatch.setattr(compilecache, "_announced", set())
    argv = ["design", "table3", "--agent", "fake", "--budget", "10", "--out", str(tmp_path)]
    code, _, err = run_cli(argv, capsys)
    assert code == 0
    jobs = compilecache.compile_jobs()
    estimate = compilecache.cold_seconds(compilecache.SOLVER_GROUPS["static"], jobs)
    side_by_side = f" in {jobs} processes side by side" if jobs > 1 else ""
    assert (
        "hmenv: WARNING: compiling the static solver's kernels, once per installation: "
        f"about {estimate:.0f} s{side_by_side} (`hmenv compile`" in err
    )
    groups = [line for line in err.splitlines() if "compiling kernels" in line]
    # This process's lane as it goes, then the other lane's groups (compile_jobs() lanes).
    names = compilecache.SOLVER_GROUPS["static"]
    planned = [g for lane in compilecache.lanes(names, compilecache.compile_jobs()) for g in lane]
    assert groups == [
        f"hmenv: INFO: compiling kernels {i}/{len(names)}: {g.description} (about "
        f"{g.cold_seconds:.0f} s)"
        for i, g in enumerate(planned, 1)
    ]
    assert order == ["warm_up static gradient=False", "bar"]  # the ETA starts after compiling


def test_the_python_api_warns_once_before_it_compiles(monkeypatch, caplog):
    monkeypatch.setattr(compilecache, "kernels_cached", lambda names=(): False)
    monkeypatch.setattr(compilecache, "_announced", set())
    task = hmenv.tasks.make("table3")
    with caplog.at_level("WARNING", logger="hmenv"):
        task.evaluate(np.zeros((2, task.dimension)))
        task.solve(np.zeros(task.dimension))
    warned = [r.getMessage() for r in caplog.records if "kernels" in r.getMessage()]
    assert len(warned) == 1 and "`hmenv compile`" in warned[0]


def test_kernels_cached_after_a_solve():
    task = hmenv.tasks.make("table3")
    task.evaluate(np.zeros((1, task.dimension)))
    assert compilecache.kernels_cached(compilecache.SOLVER_GROUPS["static"])


@pytest.mark.slow
def test_warm_up_leaves_nothing_to_compile_for_a_task():
    # In a fresh process: after warm_up, a task's batch and single solves find every kernel
    # signature they need already compiled (or loaded from the cache); after
    # warm_up(gradient=True) its gradient and the inverse agent's equilibrium gap too.
    code = """
import json, sys
import numba
import numpy as np
import hmenv
from hmenv.physics import warm_up

def signatures():  # by kernel: a kernel imported into several modules counts once
    return {
        f"{value.py_func.__module__}.{value.py_func.__qualname__}": len(value.signatures)
        for name, module in list(sys.modules.items()) if name.startswith("hmenv.physics.")
        for attr, value in vars(module).items()
        if isinstance(value, numba.core.dispatcher.Dispatcher)
    }

def changed(before):
    return {k: [before.get(k, 0), n] for k, n in signatures().items() if n != before.get(k, 0)}

warm_up()
before = signatures()
tasks = [hmenv.tasks.make(name) for name in ("table3", "swimmer-robot-sine")]
for task in tasks:
    X = np.random.default_rng(0).uniform(-1, 1, (3, task.dimension))
    task.evaluate(X)
    task.solve(X[0])
solves = changed(before)
warm_up(gradient=True)
before = signatures()
tasks[0].gradient(np.zeros(tasks[0].dimension))
hmenv.agents.make("inverse").run(tasks[0], budget=30, seed=0)
print(json.dumps([solves, changed(before)]))
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(run.stdout) == [{}, {}]


@pytest.mark.slow
def test_kernels_called_from_python_reuse_the_solvers_compiled_assembly():
    # In a fresh process (only the signatures a process uses are loaded from the cache): the
    # tangent, the adjoint and the equilibrium gap build their rod with prepare.kernel_rod, so
    # they call the assembly with the solver's own argument types and compile it no second time.
    code = """
import hmenv
from hmenv.physics import kernels
from hmenv.physics.adjoint import adjoint
from hmenv.physics.gap import EquilibriumGap
from hmenv.physics.static import tangent_stiffness
import numpy as np
beam = hmenv.Beam.cantilever(10e-3, 1e-3, 1e-3, 4, 100e3)
design = hmenv.Design(np.tile([100e3, 0.0, 0.0], (4, 1)), np.array([[0.0, 0.0, 10e-3]]))
from hmenv.physics import newton
result = hmenv.simulate(beam, design, record_path=False)
adjoint(beam, design, result, np.ones_like(result.nodes))
EquilibriumGap(beam, result.nodes)
tangent_stiffness(beam, design, result.nodes[0], result.rotations[0], design.fields[0])
# The solver's rod takes its properties and magnetization from its loads (D, ...) by design.
loads = newton.solve_queue.signatures[0][3]
rods = [sig[2] for sig in kernels.assemble.signatures]
same = [(rod[2].mutable, rod[3].mutable) == (loads[0].mutable, loads[1].mutable) for rod in rods]
print(len(rods), all(same))
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.split() == ["1", "True"]


def test_warm_up_refuses_an_unknown_solver():
    with pytest.raises(ValueError, match="solver: expected one of"):
        warmup.warm_up("implicit")


def test_every_kernel_group_has_its_warm_up_solve():
    assert list(warmup.RUNS) == list(compilecache.KERNEL_GROUPS)


def test_compile_runs_the_continuation_and_the_assembly_it_links_in_side_by_side():
    everything = list(compilecache.KERNEL_GROUPS)
    lanes = compilecache.lanes(everything, 2)
    assert [[g.name for g in lane] for lane in lanes] == [
        ["parts", "static", "batch"],
        ["assembly", "rate", "adjoint", "explicit"],
    ]
    assert compilecache.lanes(everything, 1) == [list(compilecache.KERNEL_GROUPS.values())]
    assert len(compilecache.lanes(everything, 8)) == 4  # a lane per group that needs no other
    # The estimate on two cores is the longer lane's.
    longer = max(sum(g.cold_seconds for g in lane) for lane in lanes)
    assert compilecache.cold_seconds(everything, 2) == longer


def test_a_kernel_another_lane_compiles_is_waited_for_then_loaded(monkeypatch):
    # While the child's group is not done, this lane's compile of one of its entries waits;
    # it goes on once the child reports the group, and the compile it wrapped is back after.
    from hmenv.physics import childlanes, kernels

    calls = []
    monkeypatch.setattr(kernels.assemble, "compile", lambda sig: calls.append(sig) or "loaded")

    class Child:
        lane = [compilecache.KERNEL_GROUPS["assembly"]]
        done = {"assembly": threading.Event()}

    results = []
    with childlanes.waiting_for([Child]):
        caller = threading.Thread(target=lambda: results.append(kernels.assemble.compile("s")))
        caller.start()
        caller.join(0.5)
        assert caller.is_alive() and calls == []  # waiting for the child's group
        Child.done["assembly"].set()
        caller.join(30)
    assert results == ["loaded"] and calls == ["s"]
    assert kernels.assemble.compile("t") == "loaded" and calls == ["s", "t"]


def test_without_child_processes_one_process_compiles_every_lane(monkeypatch):
    ran = []

    def no_process(lane, code):
        raise OSError("no child processes here")

    monkeypatch.setattr(warmup, "ChildLane", no_process)
    for name in ("parts", "static", "assembly", "rate"):
        monkeypatch.setitem(warmup.RUNS, name, lambda name=name: ran.append(name))
    warmup.compile_groups(["parts", "static", "assembly", "rate"], jobs=2)
    assert ran == ["parts", "static", "assembly", "rate"]


def test_an_interrupted_compile_stops_its_child(monkeypatch):
    # Ctrl-C (or an error) in this process's lane ends the child lane too, at once.
    started = []

    class Slow(warmup.ChildLane):
        def __init__(self, lane, code):
            super().__init__(lane, "import time; time.sleep(60)  # {}")
            started.append(self)

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(warmup, "ChildLane", Slow)
    monkeypatch.setitem(warmup.RUNS, "parts", interrupted)
    with pytest.raises(KeyboardInterrupt):
        warmup.compile_groups(["parts", "static", "assembly"], jobs=2)
    assert len(started) == 1 and started[0].process.poll() is not None


@pytest.mark.slow
def test_two_lanes_compile_each_kernel_once(tmp_path):
    # A cold cache, two lanes as a first run has them: the static solver's continuation
    # compiles in this process, linking in the parts it compiled first (one signature each:
    # the warm-up calls them with the solver's own types) and the assembly and the load rate
    # that the child compiled, loaded from the cache (compiled here: none of them). No kernel
    # of hmenv's compiles twice here but copy_into, once per array rank it copies, and
    # arrays.borrowed's compiled form (the lambda of its overload), once per array type it
    # lends (a literal Python int passed as an argument compiles a second signature: int64
    # constants only).
    code = """
import collections, json
from numba.core import event
from hmenv.physics import compilecache, childlanes
from hmenv.physics.warmup import compile_groups
names = compilecache.SOLVER_GROUPS["static"]
with event.install_recorder("numba:compile") as rec:
    compile_groups(names, jobs=2)
here = collections.Counter(
    f"{e.data['dispatcher'].py_func.__module__}.{e.data['dispatcher'].py_func.__name__}"
    .removeprefix("hmenv.physics.")
    for _, e in rec.buffer if e.is_start and isinstance(e.data, dict)
    and e.data.get("dispatcher") is not None
)
lanes = compilecache.lanes(names, 2)
mine = [p for g in lanes[0] for p in g.entries]
theirs = [p for g in lanes[1] for p in g.entries]
twice = sorted(p for p, n in here.items() if n > 1 and not p.startswith("numba."))
print(json.dumps({"mine": {p: here[p] for p in mine}, "theirs": {p: here[p] for p in theirs},
                  "twice": twice}))
"""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    counts = json.loads(run.stdout.strip().splitlines()[-1])
    assert set(counts["mine"].values()) == {1}, counts["mine"]
    assert set(counts["theirs"].values()) == {0}, counts["theirs"]
    assert counts["twice"] == ["arrays.<lambda>", "arrays.copy_into"], counts["twice"]


def test_compile_fills_the_cache_group_by_group(capsys):
    code, out, _ = run_cli(["compile", "static", "adjoint", "--jobs", "1"], capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("compiling 2 kernel groups into ")
    assert lines[1].startswith("[1/2] the static solver's continuation, planar and 3-D ... ")
    assert lines[2].startswith("[2/2] the adjoint gradient and the equilibrium gap ... ")
    assert lines[2].endswith(" s")


def test_compile_refuses_an_unknown_group(capsys):
    code, _, err = run_cli(["compile", "static", "implicit"], capsys)
    assert_one_line_exit_2(code, err, "groups:", "implicit")


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"hmenv {hmenv._version.__version__}\n"


def test_design_solves_the_winner_once(tmp_path, fake_agents, monkeypatch, capsys):
    solved = []
    solve = hmenv.tasks.Task.solve

    def counted_solve(self, x, *args, **kwargs):
        solved.append(x)
        return solve(self, x, *args, **kwargs)

    monkeypatch.setattr(hmenv.tasks.Task, "solve", counted_solve)
    argv = ["design", "table3", "--agent", "fake", "--budget", "30", "--out", str(tmp_path)]
    code, _, _ = run_cli(argv, capsys)
    assert code == 0
    _, design, _ = designio.load_design(tmp_path / "design.json")
    winner = [
        d for d in solved
        if isinstance(d, hmenv.Design) and np.array_equal(d.magnetization, design.magnetization)
        and np.array_equal(d.fields, design.fields)
    ]  # fmt: skip
    assert len(winner) == 1


@pytest.mark.slow
def test_a_closed_pipe_is_no_traceback():
    proc = subprocess.Popen(
        [sys.executable, "-m", "hmenv.cli", "tasks", "-v"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # the reader is gone before anything is written (`hmenv tasks | head`)
    err = proc.stderr.read().decode()
    assert proc.wait() == cli.EXIT_BROKEN_PIPE
    assert "Traceback" not in err and "BrokenPipeError" not in err, err


def test_design_records_its_symmetry_and_replay_honours_it(tmp_path):
    from hmenv.designio import load_task_design

    out = tmp_path / "planar"
    code = cli.main(["design", "table3", "--agent", "random", "--budget", "3", "--symmetry",
                     "planar", "--out", str(out)])  # fmt: skip
    assert code == 0
    task, _, _ = load_task_design(out / "design.json")
    assert task.symmetry == "planar"
