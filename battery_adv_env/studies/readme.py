"""`update_readme`: write a generated section between two marker lines of a README."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["README_MARKERS", "check_readme", "update_readme"]

#: The README lines between which `update_readme` writes the results section.
README_MARKERS = ("<!-- results:start -->", "<!-- results:end -->")


def check_readme(
    path: str | os.PathLike[str], markers: tuple[str, str] = README_MARKERS, flag: str = "--readme"
) -> Path:
    """Check, before a long run, that `update_readme` will be able to write into ``path``.

    Raises:
        ValueError: naming ``flag`` if the file is missing or lacks either marker.

    Example:
        >>> check_readme("no/such/README.md")
        Traceback (most recent call last):
        ...
        ValueError: --readme no/such/README.md: the file does not exist
    """
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"{flag} {path}: the file does not exist")
    text = file.read_text(encoding="utf-8")
    begin, end = markers
    if begin not in text or end not in text:
        raise ValueError(f"{flag} {path}: the file must contain the lines {begin!r} and {end!r}")
    return file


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
    tmp = file.with_name(f".{file.name}.tmp")  # a whole file or the old one, never half
    tmp.write_text(new, encoding="utf-8")
    os.replace(tmp, file)
    return True
