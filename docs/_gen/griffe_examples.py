"""A griffe extension: read a google-style ``Example:`` section as ``Examples:``.

The package's docstrings head their doctests ``Example:`` (Gymnasium's habit);
griffe reads that title as an admonition of prose, so the ``>>>`` lines would be
rendered as Markdown text. Renamed before parsing, they become a code example.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_EXAMPLE = re.compile(r"^(\s*)Example:[ \t]*$", flags=re.M)


class ExampleSections(griffe.Extension):
    """Rename each ``Example:`` section title of a docstring to ``Examples:``."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        """Rewrite the docstring of every object griffe loads."""
        if obj.docstring is not None:
            obj.docstring.value = _EXAMPLE.sub(r"\1Examples:", obj.docstring.value)
