"""One writer: every output file replaces the old one atomically, an --out folder has one
writer at a time, and no output path is an input file."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import kill_9_midway
from matplotlib.figure import Figure

import hmenv
from hmenv import atomic, cli, designio, rerun_log
from hmenv.folderlock import LOCK_NAME, FolderLock


def full_disk(monkeypatch):
    """Make every Path.write_bytes write half its data, then fail as a full disk does."""

    def write_half(self, data):
        with open(self, "wb") as fh:
            fh.write(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_bytes", write_half)


def leftovers(folder) -> list[str]:
    return sorted(p.name for p in Path(folder).iterdir() if ".tmp-" in p.name)


def test_a_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("old")
    assert atomic.write_text(path, "new") == path
    assert path.read_text() == "new" and leftovers(tmp_path) == []


def test_a_full_disk_midway_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "a.txt"
    path.write_text("old and good")
    full_disk(monkeypatch)
    with pytest.raises(OSError, match="No space left"):
        atomic.write_text(path, "new " * 10_000)
    assert path.read_text() == "old and good" and leftovers(tmp_path) == []


def test_a_writer_that_fails_inside_the_block_leaves_the_old_file(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("old")
    with pytest.raises(RuntimeError), atomic.replacing(path) as tmp:
        tmp.write_text("half a tab")
        raise RuntimeError("the writer broke")
    assert path.read_text() == "old" and leftovers(tmp_path) == []


#: A writer that blocks halfway through replacing sys.argv[1], having printed its temporary path.
BLOCKED_WRITER = """
import sys, time
from hmenv import atomic
with atomic.replacing(sys.argv[1]) as tmp:
    tmp.write_text("half a new fi")
    print(tmp, flush=True)
    time.sleep(120)
"""


def test_the_temporary_file_of_a_killed_writer_goes_with_the_next_write(tmp_path):
    path = tmp_path / "design.json"
    path.write_text("old and good")
    left = Path(kill_9_midway(BLOCKED_WRITER, str(path)))
    assert leftovers(tmp_path) == [left.name] and path.read_text() == "old and good"
    live = atomic.temporary_path(path)  # this process's own: a writer still at work
    live.write_text("being written")
    other = tmp_path / left.name.replace("design.json", "other.json")  # another file's
    other.write_text("left by the same kill")
    atomic.write_text(path, "new")
    assert path.read_text() == "new"
    assert leftovers(tmp_path) == sorted([live.name, other.name])


def test_savefig_keeps_the_suffix_for_the_format(tmp_path):
    fig = Figure(figsize=(1, 1))
    fig.add_subplot().plot([0, 1])
    path = atomic.savefig(fig, tmp_path / "f.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and leftovers(tmp_path) == []


@pytest.fixture
def table3_design():
    task = hmenv.tasks.make("table3")
    return task.space.decode(np.random.default_rng(0).uniform(-1, 1, task.dimension))


def test_design_json_survives_a_full_disk(tmp_path, table3_design, monkeypatch):
    path = designio.save_design(tmp_path / "design.json", "table3", table3_design, error=0.5)
    good = path.read_bytes()
    full_disk(monkeypatch)
    with pytest.raises(OSError):
        designio.save_design(path, "table3", table3_design, error=0.1)
    assert path.read_bytes() == good and leftovers(tmp_path) == []
    monkeypatch.undo()
    assert designio.load_design(path)[2]["error"] == 0.5


@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan])
def test_design_json_refuses_non_finite_values_naming_them(tmp_path, table3_design, value):
    path = tmp_path / "design.json"
    hyper = {"pso": {"c1": value}}
    with pytest.raises(ValueError, match=r"meta\.hyperparameters\.pso\.c1: .* not finite"):
        designio.save_design(path, "table3", table3_design, hyperparameters=hyper)
    with pytest.raises(ValueError, match=r"meta\.x\[1\]"):
        designio.save_design(path, "table3", table3_design, x=np.array([0.0, value]))
    assert not path.exists()


def test_a_recording_replaces_its_file_only_when_kept(tmp_path):
    path = tmp_path / "search.rrd"
    path.write_bytes(b"an earlier recording")
    rec = rerun_log.open_recording(path)
    rec.log("x", hmenv.rerun_log.rr.Scalars(1.0))
    assert path.read_bytes() == b"an earlier recording"  # written beside it meanwhile
    rerun_log.close_recording(rec, keep=False)
    assert path.read_bytes() == b"an earlier recording" and leftovers(tmp_path) == []
    rec = rerun_log.open_recording(path)
    rec.log("x", hmenv.rerun_log.rr.Scalars(1.0))
    rerun_log.close_recording(rec)
    assert path.read_bytes()[:4] == b"RRF2" and leftovers(tmp_path) == []


# --- the command line -----------------------------------------------------------------------


def run_cli(argv, capsys) -> tuple[int, str]:
    code = cli.main([str(a) for a in argv])
    return code, capsys.readouterr().err


def assert_one_line_exit_2(code, err, *needles):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err


@pytest.fixture
def design_file(tmp_path, table3_design):
    return designio.save_design(tmp_path / "x.json", "table3", table3_design, error=0.5)


def test_replay_refuses_to_record_over_its_design_file(design_file, capsys):
    before = design_file.read_bytes()
    code, err = run_cli(["replay", design_file, "--rrd", design_file], capsys)
    assert_one_line_exit_2(code, err, "is also the input file")
    assert design_file.read_bytes() == before


def test_replay_refuses_a_default_recording_that_is_its_design_file(tmp_path, design_file, capsys):
    odd = design_file.rename(tmp_path / "x.rrd")
    code, err = run_cli(["replay", odd], capsys)
    assert_one_line_exit_2(code, err, "is also the input file")


def test_export_refuses_to_write_over_its_design_file(tmp_path, design_file, capsys):
    odd = design_file.rename(tmp_path / "summary.json")
    code, err = run_cli(["export", odd, "--out", tmp_path, "--draws", "0"], capsys)
    assert_one_line_exit_2(code, err, "is also the input file")
    assert designio.load_design(odd)[2]["error"] == 0.5


def test_design_refuses_a_recording_over_its_own_design_file(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["design", "table3", "--agent", "random", "--budget", "3", "--out", out]
    code, err = run_cli([*argv, "--rrd", out / "design.json"], capsys)
    assert_one_line_exit_2(code, err, "is also the output")
    assert not out.exists()


def test_design_refuses_a_recording_over_its_task_file(tmp_path, capsys):
    task_file = tmp_path / "t.toml"
    hmenv.tasks.make("table3").to_file(task_file)
    before = task_file.read_bytes()
    argv = ["design", task_file, "--agent", "random", "--budget", "3", "--out", tmp_path / "o"]
    code, err = run_cli([*argv, "--rrd", task_file], capsys)
    assert_one_line_exit_2(code, err, "is also the input file")
    assert task_file.read_bytes() == before


@pytest.fixture
def live_pid():
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield sleeper.pid
    sleeper.kill()
    sleeper.wait()


def test_a_second_design_into_one_out_is_refused(tmp_path, live_pid, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / LOCK_NAME).write_text(f"{live_pid}\n")
    argv = ["design", "table3", "--agent", "random", "--budget", "3", "--out", out]
    code, err = run_cli(argv, capsys)
    assert_one_line_exit_2(code, err, f"pid {live_pid}", str(out))
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written


def test_a_second_export_into_one_out_is_refused(tmp_path, design_file, live_pid, capsys):
    out = tmp_path / "fab"
    out.mkdir()
    (out / LOCK_NAME).write_text(f"{live_pid}\n")
    code, err = run_cli(["export", design_file, "--out", out, "--draws", "0"], capsys)
    assert_one_line_exit_2(code, err, f"pid {live_pid}")
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]


def test_design_writes_atomically_and_releases_its_lock(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["design", "table3", "--agent", "random", "--budget", "3", "--out", out]
    assert run_cli(argv, capsys)[0] == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["design.json", "magnetization.csv", "search.rrd", "shapes.png"]
    assert json.loads((out / "design.json").read_text())["meta"]["n_evaluations"] == 3


def test_design_replaces_its_files_together_or_not_at_all(tmp_path, capsys, monkeypatch):
    # a full disk at the PNG used to leave the new design.json and CSV beside the old PNG
    out = tmp_path / "run"
    argv = ["design", "table3", "--agent", "random", "--budget", "3", "--out", out]
    assert run_cli(argv, capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def disk_full_at_the_png(path, *args):
        Path(path).write_bytes(b"\x89PNG half of it")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cli, "write_shapes_png", disk_full_at_the_png)
    code, err = run_cli([*argv, "--seed", "1"], capsys)
    last = err.strip().splitlines()[-1]
    assert (
        code == 2
        and last == f"hmenv: error: [Errno 28] No space left on device: '{out}/shapes.png'"
    )
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_report_into_a_locked_out_is_refused(tmp_path, live_pid, capsys):
    from hmenv.benchmark import Settings, run_sweep

    sweep = tmp_path / "sweep"
    run_sweep(Settings(agents=["random"], tasks=["table3"], seeds=[0], budget=3, out=str(sweep)))
    capsys.readouterr()
    out = tmp_path / "report"
    out.mkdir()
    (out / LOCK_NAME).write_text(f"{live_pid}\n")
    code, err = run_cli(["report", sweep, "--out", out], capsys)
    assert_one_line_exit_2(code, err, f"pid {live_pid}")
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]


def test_a_lock_naming_an_impossible_pid_is_stale(tmp_path, caplog):
    (tmp_path / LOCK_NAME).write_text(f"{2**70}\n")  # was an OverflowError from os.kill
    with FolderLock(tmp_path):
        assert (tmp_path / LOCK_NAME).read_text() == f"{os.getpid()}\n"
    assert "stale lock" in caplog.text
