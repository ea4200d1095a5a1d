"""A griffe extension for the docs site: hmenv's docstrings cite code with reST-ish roles
(``:func:`score` ``, ``:class:`~hmenv.tasks.Task` ``); Markdown has no roles, so each becomes
inline code (``~`` keeps the last name, as in Sphinx). A paragraph that ends in reST's ``::``
before its literal block ends in one colon (the indented block is code in Markdown too)."""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc|obj):`(~?)([^`]+)`")
LITERAL_BLOCK_MARK = re.compile(r"(?<=\S)::$", flags=re.M)


def _as_code(match: re.Match[str]) -> str:
    short, name = match.groups()
    return f"`{name.rsplit('.', 1)[-1] if short else name}`"


class ReSTRoles(griffe.Extension):
    """Rewrite every docstring's roles and literal-block marks before it is parsed."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            text = ROLE.sub(_as_code, obj.docstring.value)
            obj.docstring.value = LITERAL_BLOCK_MARK.sub(":", text)
