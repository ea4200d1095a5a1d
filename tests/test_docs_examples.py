"""The README and the docs site as a user meets them: every Python example runs as written, the
README stays short, its test command is what CI runs, and every public module has an API page.

Each page's ```python blocks run in order in one namespace (a tutorial builds on its earlier
blocks), in a fresh working folder. A page whose examples need an optional extra that is not
installed (``rl``: stable-baselines3 and torch; ``dist``: Ray) skips, as after
``pip install -e ".[dev]"``.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
import re
import shutil
import types
from pathlib import Path

import pytest

import hmenv
from hmenv.extras import RL, TORCH

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]
PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```", flags=re.S | re.M)
EXTRAS = {"stable_baselines3": "rl", "torch": "rl", "ray": "dist"}
README_TEST_COMMAND = 'pip install -e ".[dev,rl,dist]" && python -m pytest'
README_MAX_LINES = 200


def python_blocks(page: Path) -> list[str]:
    return PYTHON_BLOCK.findall(page.read_text())


PAGES_WITH_CODE = [page for page in PAGES if python_blocks(page)]


def test_the_readme_and_the_tutorials_have_python_examples():
    names = {page.relative_to(ROOT).as_posix() for page in PAGES_WITH_CODE}
    assert "README.md" in names
    assert {f"docs/tutorials/{t}.md" for t in ("first-design", "own-agent", "robot")} <= names


#: Pages whose examples train a policy or a designer, or take over 4 s (a benchmark, an
#: export): run with the slow tests.
SLOW_PAGES = {
    "docs/tutorials/stable-baselines3.md",
    "docs/tutorials/one-pass.md",
    "docs/how-to/benchmarking.md",
    "docs/how-to/fabrication.md",
}


@pytest.mark.parametrize(
    "page",
    [
        pytest.param(
            page,
            id=page.relative_to(ROOT).as_posix(),
            marks=[pytest.mark.slow] if page.relative_to(ROOT).as_posix() in SLOW_PAGES else [],
        )
        for page in PAGES_WITH_CODE
    ],
)
def test_python_examples_run(page, tmp_path, monkeypatch):
    # As a reader runs them from the repository's root, in a scratch folder: the examples'
    # task files are there, the files the blocks write land in tmp_path.
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__main__"}
    for i, block in enumerate(python_blocks(page)):
        try:
            exec(compile(block, f"{page.name}, block {i}", "exec"), namespace)
        except ImportError as error:
            missing = [m for m in EXTRAS if importlib.util.find_spec(m) is None]
            if not any(m in str(error) for m in missing):
                raise
            extras = sorted({EXTRAS[m] for m in missing})
            pytest.skip(f"needs the {', '.join(extras)} extra ({', '.join(missing)} missing)")


def test_the_readme_is_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


def test_ci_runs_what_the_readme_says():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert README_TEST_COMMAND in readme
    commands = [line.strip() for line in ci.splitlines() if not line.lstrip().startswith("#")]
    assert 'python -m pip install --quiet -e ".[dev,rl,dist,docs]"' in commands
    assert "python -m pytest" in commands
    assert "mkdocs build --strict" in commands
    assert "mkdocs build --strict" in readme and '".[dev,rl,dist,docs]"' in readme


def test_readme_links_point_at_files():
    readme = (ROOT / "README.md").read_text()
    targets = re.findall(r"\]\((?!https?://|#)([^)#\s]+)", readme)
    assert targets
    missing = [t for t in targets if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"


def public_modules() -> set[str]:
    """Every module named in a public ``__all__`` of hmenv or its subpackages, the modules
    ``import hmenv`` reaches lazily, and the subpackages themselves."""
    found = {"hmenv"}
    found |= {f"hmenv.{name}" for name in getattr(hmenv, "_LAZY_SUBMODULES", ())}
    packages = [hmenv] + [
        importlib.import_module(info.name)
        for info in pkgutil.walk_packages(hmenv.__path__, "hmenv.")
        if info.ispkg and not info.name.rsplit(".", 1)[-1].startswith("_")
    ]
    for package in packages:
        found.add(package.__name__)
        for name in getattr(package, "__all__", ()):
            value = getattr(package, name)
            if isinstance(value, types.ModuleType):
                found.add(value.__name__)
    return found


def api_pages() -> dict[str, Path]:
    """Module name -> the API page that renders it with mkdocstrings (``::: module``)."""
    pages = {}
    for page in (DOCS / "api").glob("*.md"):
        for name in re.findall(r"^::: ([\w.]+)\s*$", page.read_text(), flags=re.M):
            pages[name] = page
    return pages


def test_every_public_module_has_an_api_page():
    documented = api_pages()
    missing = sorted(public_modules() - set(documented))
    assert not missing, f"no page in docs/api renders {missing}"


def test_every_api_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in api_pages().values():
        assert f"api/{page.name}" in nav, page.name


def test_the_api_pages_render_rest_roles_as_code():
    griffe = pytest.importorskip("griffe", reason="needs the docs extra")
    spec = importlib.util.spec_from_file_location("roles", DOCS / "_griffe" / "roles.py")
    roles = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(roles)
    docstring = griffe.Docstring(
        "Scores with :func:`score`, see :class:`~hmenv.tasks.Task` and :mod:`.runner`.\n\n"
        "A design file is a JSON object::\n\n    {}\n\nSlices stay: ``x[::2]``."
    )
    obj = types.SimpleNamespace(docstring=docstring)
    roles.ReSTRoles().on_instance(node=None, obj=obj, agent=None)
    assert obj.docstring.value == (
        "Scores with `score`, see `Task` and `.runner`.\n\n"
        "A design file is a JSON object:\n\n    {}\n\nSlices stay: ``x[::2]``."
    )


DOTTED_NAME = re.compile(r"\bhmenv(?:\.[A-Za-z_]\w*)+")
LINK_TARGET = re.compile(r"\]\([^)]*\)")


def resolves(dotted: str) -> bool:
    """Whether ``hmenv.a.b.c`` names a module or an attribute reached from one (True, as
    unchecked, under a module of an optional extra that is not installed: hmenv.torch without
    torch)."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for name in parts[i:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        except ImportError as exc:  # a lazy submodule whose optional extra is missing
            return any(message in str(exc) for message in (TORCH, RL))
        return True
    return False


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(ROOT).as_posix() for p in PAGES])
def test_the_names_a_page_cites_exist(page):
    # The changelog cites old names on purpose; every other page must follow the renames.
    if page.name == "changelog.md":
        return
    text = LINK_TARGET.sub("]", page.read_text())  # link targets are files, not names
    cited = sorted(set(DOTTED_NAME.findall(text)))
    missing = [name for name in cited if not resolves(name)]
    assert not missing, f"{page.name} cites names that do not exist: {missing}"
