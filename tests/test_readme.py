"""The README's Python examples run as written (those that need an optional extra skip
without it, as after the Quick start's ``pip install -e ".[dev]"``)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
#: An optional package, and the text by which a README block shows that it needs it.
EXTRAS = {"stable_baselines3": re.compile(r"""agents\.make\(["'](sac|ppo)["']\)""")}


def test_the_readme_has_python_examples():
    assert BLOCKS, "the README has no Python example"


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index):
    block = BLOCKS[index]
    for package, pattern in EXTRAS.items():
        if pattern.search(block) and importlib.util.find_spec(package) is None:
            pytest.skip(f"README block {index + 1} needs {package} (an optional extra)")
    exec(compile(block, f"{README}, Python block {index + 1}", "exec"), {})
