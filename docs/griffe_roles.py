"""Griffe extension for the API reference: Sphinx cross-reference roles become code spans.

usvnav's docstrings are prose with ``literals`` and roles such as :func:`usvnav.maps.load_map`. Markdown has
no roles, so ``:func:`x``` would render as the text ":func:" before the code; this extension rewrites every
role to its target in backticks before mkdocstrings renders the docstring (``~a.b.c`` keeps the last name).
Loaded by mkdocs.yml (``plugins.mkdocstrings.handlers.python.options.extensions``).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(
    r":(?:py:)?(?:func|class|meth|mod|attr|data|obj|exc|const|ref|term|doc):`(~?)([^`<]*?)(?:\s*<([^>]+)>)?`"
)


def _code(match: re.Match[str]) -> str:
    tilde, text, target = match.groups()
    name = (target or text).strip()
    if tilde:
        name = name.rsplit(".", 1)[-1]
    return f"`{name}`"


def rewrite_roles(text: str) -> str:
    """Return ``text`` with every Sphinx role replaced by a Markdown code span of its target."""
    return _ROLE.sub(_code, text)


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx roles in every docstring (see the module docstring)."""

    def on_object(self, *, obj: griffe.Object, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rewrite_roles(obj.docstring.value)
