"""Every interruption saves: SIGTERM and SIGHUP during ``hmenv design`` do what Ctrl-C does
(write the best design so far; exit 143 / 129), and Ctrl-C during start-up is one line."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hmenv import cli, designio

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}

# Each check runs a real hmenv command and signals it: with the slow ones.
pytestmark = pytest.mark.slow


def wait_for_solves(proc, at_least: int, timeout: float = 240.0) -> str:
    """Read the progress bar on ``proc``'s stderr until it shows ``at_least`` solves."""
    os.set_blocking(proc.stderr.fileno(), False)
    seen, deadline = b"", time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, seen.decode(errors="replace")
        seen += proc.stderr.read() or b""
        done = [int(n) for n in re.findall(rb"(\d+)/100000", seen)]
        if done and max(done) >= at_least:
            return seen.decode(errors="replace")
        time.sleep(0.05)
    raise AssertionError(f"no progress: {seen.decode(errors='replace')}")


@pytest.mark.parametrize(
    "signum, code",
    [(signal.SIGTERM, 143), pytest.param(signal.SIGHUP, 129, marks=pytest.mark.slow)],
)
@pytest.mark.slow
def test_a_stop_signal_during_design_saves_the_best_so_far(tmp_path, signum, code):
    out = tmp_path / "run"
    argv = ["design", "table3", "--agent", "random", "--budget", "100000", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "hmenv.cli", *argv],
        cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        wait_for_solves(proc, 200)
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == code, stderr
    last = stderr.decode().strip().splitlines()[-1]
    name = signal.Signals(signum).name
    assert last.startswith(f"hmenv: interrupted ({name}) after "), last
    assert b"Traceback" not in stderr and b"best error" not in stdout
    _, _, meta = designio.load_design(out / "design.json")
    assert meta["interrupted"] is True and meta["n_evaluations"] >= 200
    assert (out / "search.rrd").exists() and not (out / "writer.lock").exists()


def test_the_previous_handlers_are_restored(capsys):
    def mine(signum, frame):
        pass

    before = {s: signal.signal(s, mine) for s in cli.STOP_SIGNALS}
    try:
        assert cli.main(["tasks"]) == 0
        assert all(signal.getsignal(s) is mine for s in cli.STOP_SIGNALS)
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)


def test_a_stop_signal_in_another_command_exits_with_its_code(monkeypatch, capsys):
    def terminated(args):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises before this ends
        return 0

    monkeypatch.setattr(cli, "_tasks", terminated)
    assert cli.main(["tasks"]) == 143
    assert capsys.readouterr().err == "hmenv: interrupted (SIGTERM)\n"


#: Run first by every Python process started with its folder on PYTHONPATH: a real SIGINT
#: (Ctrl-C) arrives when the module $CTRL_C_AT is first imported.
CTRL_C_AT_IMPORT = """
import os, signal, sys

class CtrlC:
    def find_spec(self, name, path=None, target=None):
        if name == os.environ["CTRL_C_AT"]:
            os.kill(os.getpid(), signal.SIGINT)

sys.meta_path.insert(0, CtrlC())
"""

#: What pip writes as the ``hmenv`` console script.
CONSOLE_SCRIPT = """
import re
import sys
from hmenv.cli import main

if __name__ == "__main__":
    sys.argv[0] = re.sub(r"(-script\\.pyw|\\.exe)?$", "", sys.argv[0])
    sys.exit(main())
"""


def interrupted_at(tmp_path, module: str, command: list[str]) -> subprocess.CompletedProcess:
    """``command`` (a Python process) with a Ctrl-C when ``module`` is first imported."""
    (tmp_path / "sitecustomize.py").write_text(CTRL_C_AT_IMPORT)
    env = {**ENV, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ENV['PYTHONPATH']}", "CTRL_C_AT": module}
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "entry, module",
    [
        ("script", "gymnasium"),  # while `import hmenv` registers the environment
        ("script", "hmenv.physics.warmup"),  # while hmenv.cli imports the solver
        ("-m hmenv", "gymnasium"),
        ("-m hmenv.cli", "hmenv.physics.warmup"),
    ],
)
def test_ctrl_c_during_start_up_is_one_line(tmp_path, entry, module):
    if entry == "script":
        script = tmp_path / "bin" / "hmenv"
        script.parent.mkdir()
        script.write_text(CONSOLE_SCRIPT)
        command = [sys.executable, str(script), "tasks"]
    else:
        command = [sys.executable, *entry.split(), "tasks"]
    done = interrupted_at(tmp_path, module, command)
    assert (done.returncode, done.stderr, done.stdout) == (130, "hmenv: interrupted\n", "")


def test_ctrl_c_while_a_program_imports_hmenv_is_its_own(tmp_path):
    done = interrupted_at(tmp_path, "gymnasium", [sys.executable, "-c", "import hmenv"])
    assert done.returncode == -signal.SIGINT  # Python's own exit for an uncaught Ctrl-C
    assert "KeyboardInterrupt" in done.stderr and "hmenv: interrupted" not in done.stderr
