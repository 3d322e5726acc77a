"""A griffe extension for the API reference (mkdocs.yml): the packages' reST docstrings read well as Markdown.

mkdocstrings parses the ``:param:`` fields (``docstring_style: sphinx``) and renders the rest as Markdown. This
extension rewrites the three reST constructs that Markdown would garble, before that:

- doctest examples (``>>>`` lines and their output) become fenced ``pycon`` blocks;
- roles (``:func:`~a.b.c```) become code spans (the last component where reST's ``~`` asks for it);
- a paragraph ending in ``::`` (a reST literal block follows, indented) ends in ``:``.

``tests/test_scripts.py`` checks the rewrite.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:func|class|meth|mod|attr|data|exc|obj|ref|py:\w+):`(~?)([^`]+)`")


def _role(match: re.Match[str]) -> str:
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"


def rst_to_markdown(text: str) -> str:
    """The docstring ``text`` with its doctests fenced, its roles as code spans and its ``::`` as ``:``."""
    out: list[str] = []
    in_example = False
    for line in text.split("\n"):
        if not in_example and line.lstrip().startswith(">>>"):
            out.append("```pycon")
            in_example = True
        elif in_example and not line.strip():
            out.append("```")
            in_example = False
        out.append(line if in_example else re.sub(r"::$", ":", ROLE.sub(_role, line)))
    if in_example:
        out.append("```")
    return "\n".join(out)


class ReSTDocstrings(griffe.Extension):
    """Rewrites every loaded object's docstring with :func:`rst_to_markdown`."""

    def on_instance(self, *, node: Any, obj: griffe.Object, agent: Any, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rst_to_markdown(obj.docstring.value)
