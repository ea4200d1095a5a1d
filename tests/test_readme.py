"""The README's Python examples run as written (those that need an optional extra skip
without it, as after the Quick start's ``pip install -e ".[dev]"``)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
RL_MODULES = ("stable_baselines3", "torch")


def test_readme_has_python_examples():
    assert BLOCKS, "the README has no Python example"


@pytest.mark.parametrize("block", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_python_block_runs(block, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        exec(compile(block, str(README), "exec"), {})
    except ImportError:
        missing = [m for m in RL_MODULES if importlib.util.find_spec(m) is None]
        if not missing:
            raise
        pytest.skip(f"needs the rl extra ({', '.join(missing)} not installed)")
