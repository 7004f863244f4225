"""`update_readme`: write a generated section between two marker lines of a README."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["README_MARKERS", "update_readme"]

#: The README lines between which `update_readme` writes the results section.
README_MARKERS = ("<!-- results:start -->", "<!-- results:end -->")


def update_readme(
    path: str | os.PathLike[str], section: str, markers: tuple[str, str] = README_MARKERS
) -> bool:
    r"""Replace the text between ``markers`` in the file ``path`` with ``section``.

    Args:
        path: the README.
        section: the Markdown to put between the markers.
        markers: the begin and end lines.

    Returns:
        True if the file changed.

    Raises:
        ValueError: if the file lacks either marker.

    Example:
        >>> import pathlib, tempfile
        >>> begin, end = README_MARKERS
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     readme = pathlib.Path(tmp) / "README.md"
        ...     _ = readme.write_text("\n".join(["# A", begin, "old", end, ""]))
        ...     update_readme(readme, "new"), readme.read_text().splitlines()[2]
        (True, 'new')
    """
    file = Path(path)
    text = file.read_text(encoding="utf-8")
    begin, end = markers
    if begin not in text or end not in text:
        raise ValueError(f"`path` {str(file)!r} must contain the lines {begin!r} and {end!r}")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    new = f"{head}{begin}\n{section.rstrip()}\n{end}{tail}"
    if new == text:
        return False
    file.write_text(new, encoding="utf-8")
    return True
