"""A griffe extension for the docs site: hmenv's docstrings cite code with reST-ish roles
(``:func:`score` ``, ``:class:`~hmenv.tasks.Task` ``); Markdown has no roles, so each becomes
inline code (``~`` keeps the last name, as in Sphinx)."""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc|obj):`(~?)([^`]+)`")


def _as_code(match: re.Match[str]) -> str:
    short, name = match.groups()
    return f"`{name.rsplit('.', 1)[-1] if short else name}`"


class ReSTRoles(griffe.Extension):
    """Rewrite every docstring's roles as inline code before it is parsed."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = ROLE.sub(_as_code, obj.docstring.value)
