"""Lazy exports of a package's public names (PEP 562), shared by every layer's ``__init__``.

A layer package lists where each of its public names is defined; the name is
imported from that module on first access, so importing the package stays light
(no cvxpy or torch until a name that needs them is used).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, where: Mapping[str, str], eager: Iterable[str] | None = None
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """Return a package's ``__getattr__`` and ``__dir__`` for the names of ``where``.

    Args:
        package: the package's ``__name__`` (for the error message).
        where: public name -> the module that defines it.
        eager: the other names ``__dir__`` lists (e.g. the package's ``__all__``).

    Example:
        >>> getattr_, dir_ = lazy_exports("pkg", {"sqrt": "math"})
        >>> getattr_("sqrt")(4.0)
        2.0
        >>> getattr_("nope")
        Traceback (most recent call last):
        ...
        AttributeError: module 'pkg' has no attribute 'nope'
    """
    names = sorted(set(where) | set(eager or ()))

    def __getattr__(name: str) -> Any:
        if name in where:
            return getattr(importlib.import_module(where[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return names

    return __getattr__, __dir__
