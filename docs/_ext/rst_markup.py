"""Griffe extension for the API reference: render efuzzy's reST-flavoured docstrings as Markdown.

The docstrings are numpy style, read by humans in a terminal and by mkdocstrings here. Two
reST habits would show up verbatim in Markdown; this extension rewrites them on load:

* cross-reference roles, ``:class:`~efuzzy.plant.Plant``` -> ```Plant``` (with ``~``, the last
  component; otherwise the full target) -- as code, not links, so a target that the site does
  not document cannot break the strict build;
* a paragraph ending in ``::`` before a literal block -> a single ``:`` (the indented block
  is already a Markdown code block).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?[a-z]+:`(~?)([^`]+)`")
LITERAL = re.compile(r"(?<=\S)::$", re.M)


def _role(match: re.Match) -> str:
    tilde, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def markdown(text: str) -> str:
    """The docstring ``text`` with reST roles and ``::`` markers turned into Markdown."""
    return LITERAL.sub(":", ROLE.sub(_role, text))


class RstMarkup(griffe.Extension):
    """Rewrite every loaded docstring with :func:`markdown`."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
