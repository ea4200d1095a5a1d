"""The wheel ships one top-level package, ``hmenv``, and works outside the repository."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The project's wheel, built from the working tree without build isolation (seconds)."""
    out = tmp_path_factory.mktemp("wheel")
    pytest.importorskip("setuptools")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(out), str(ROOT)],
        check=True, capture_output=True, cwd=out,
    )  # fmt: skip
    (path,) = out.glob("hmenv-*.whl")
    return path


@pytest.mark.slow
def test_the_wheel_holds_hmenv_alone(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {name.split("/")[0] for name in names}
    assert tops == {"hmenv", wheel.name.split("-py3")[0] + ".dist-info"}
    assert "hmenv/agents/__init__.py" in names  # the agents ship as hmenv.agents
    assert not any(name.startswith(("experiments/", "tests/", "agents/")) for name in names)
    assert {"hmenv/py.typed", "hmenv/data/planted-v1.json"} <= set(names)


@pytest.mark.slow
def test_the_installed_wheel_works_from_another_folder(wheel, tmp_path):
    """Installed (not editable) into a folder of its own and run from a third one: the package
    found is the installed one, its agents and env are reachable, and the install put no other
    top-level package (``agents``, ``experiments``) beside it."""
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
         str(wheel)],
        check=True, capture_output=True,
    )  # fmt: skip
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = (
        "import importlib.util, gymnasium as gym, hmenv\n"
        "from hmenv import agents\n"
        "print(hmenv.__file__)\n"
        "print(hmenv.__version__, 'pso' in agents.names(), hmenv.suites.__name__)\n"
        "print([importlib.util.find_spec(n) for n in ('experiments', 'agents')])\n"
        "env = gym.make('HardMagBeam-v0', task='table3')\n"
        "print(env.action_space.shape)\n"
    )
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    done = subprocess.run(
        [sys.executable, "-c", probe], cwd=elsewhere, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    where, found, missing, shape = done.stdout.splitlines()
    assert Path(where).is_relative_to(site)
    assert found.endswith("True hmenv.suites")
    assert str(site) not in missing
    assert shape.startswith("(")
    version = subprocess.run(
        [sys.executable, "-m", "hmenv.cli", "--version"],
        cwd=elsewhere, env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert version.returncode == 0, version.stderr
    assert version.stdout.strip() == f"hmenv {found.split()[0]}"
