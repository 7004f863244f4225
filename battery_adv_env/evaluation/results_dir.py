"""`results_dir`: write a command's results into a folder whole or not at all, with a manifest.

A command that writes a folder of results (``reproduce``, ``robustness``,
``train-* --report``) writes into a hidden sibling temporary folder; when the
work is done its files replace those of the same names in the results folder,
the folder's other files are left alone (``docs/results`` holds several
commands' outputs), and ``manifest.json`` comes last: the command, its
settings, the code version, the files the run wrote and ``"complete": true``.
The previous manifest is removed before the first file moves, so a folder
whose manifest is missing was interrupted while it was being replaced, and one
whose manifest is there holds, under the names it lists, one run's files.
Interrupted before that, the folder is untouched (the temporary one is
removed). `write_file_atomic` does the same for one file (``evaluate --out``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = [
    "MANIFEST",
    "code_version",
    "flag_settings",
    "manifest",
    "relocate",
    "results_dir",
    "write_file_atomic",
]

#: The manifest's file name inside a results folder.
MANIFEST = "manifest.json"


def code_version() -> str:
    """``git describe --always --dirty`` of the package's checkout, else the package version."""
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
        if out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("battery-adv-env")
    except PackageNotFoundError:
        return "unknown"


def manifest(command: str, settings: Mapping[str, Any], started: float) -> dict[str, Any]:
    """The manifest of a finished run (settings made JSON-safe with ``str``)."""
    return {
        "command": command,
        "settings": json.loads(json.dumps(dict(settings), default=str)),
        "code_version": code_version(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "complete": True,
    }


def flag_settings(args: Any) -> dict[str, Any]:
    """A command's parsed flags (an ``argparse.Namespace``) without its callables."""
    return {k: v for k, v in vars(args).items() if not callable(v)}


def relocate(paths: Mapping[str, Any], work: Path, final: Any) -> dict[str, Path]:
    """Map paths written under the temporary folder ``work`` to the same ones under ``final``."""
    out = {}
    for key, path in paths.items():
        p = Path(path)
        try:
            out[key] = Path(final) / p.relative_to(work)
        except ValueError:  # written elsewhere
            out[key] = p
    return out


def _move_into(tmp: Path, final: Path) -> list[str]:
    """Move ``tmp``'s entries into ``final`` (same names replaced, the manifest last).

    Returns:
        The moved entries' names, the manifest's excepted, sorted.
    """
    final.mkdir(parents=True, exist_ok=True)
    (final / MANIFEST).unlink(missing_ok=True)  # from here until the end: no manifest
    names = sorted(p.name for p in tmp.iterdir() if p.name != MANIFEST)
    for name in names:
        target = final / name
        if target.is_dir() and not target.is_symlink():
            aside = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".old", dir=final))
            os.replace(target, aside / name)
            shutil.rmtree(aside, ignore_errors=True)
        os.replace(tmp / name, target)
    return names


@contextmanager
def results_dir(out: Any, command: str, settings: Mapping[str, Any]) -> Iterator[Path]:
    """Yield a temporary folder to write into; on success its files move into ``out``.

    Files of ``out`` that the run did not write stay; ``manifest.json`` lists those it did.

    Args:
        out: the results folder.
        command: the command's name for the manifest, e.g. "battery-adv robustness".
        settings: the run's settings (flags), recorded in ``manifest.json``.

    Raises:
        ValueError: if ``out`` is an existing file.

    Example:
        >>> import pathlib, tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     out = pathlib.Path(tmp) / "res"
        ...     with results_dir(out, "demo", {"seed": 0}) as work:
        ...         _ = (work / "a.csv").write_text("x")
        ...     names = sorted(p.name for p in out.iterdir())
        ...     meta = json.loads((out / MANIFEST).read_text())
        ...     names, meta["complete"], meta["files"]
        (['a.csv', 'manifest.json'], True, ['a.csv'])
    """
    final = Path(out)
    if final.is_file():
        raise ValueError(f"`out` {str(final)!r} must be a folder, got an existing file")
    final.parent.mkdir(parents=True, exist_ok=True)
    started = time.time()
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent))
    try:
        yield tmp
        written = sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file())
        meta = {**manifest(command, settings, started), "files": written}
        _move_into(tmp, final)
        text = json.dumps(meta, indent=2) + "\n"
        (tmp / MANIFEST).write_text(text, encoding="utf-8")
        os.replace(tmp / MANIFEST, final / MANIFEST)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_file_atomic(path: Any, write: Any, command: str, settings: Mapping[str, Any]) -> Path:
    """Write one file through ``write(tmp_path)`` and rename it into place, with a manifest.

    The manifest is ``PATH.manifest.json`` next to the file (written after it).

    Returns:
        The file's path.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    started = time.time()
    fd, name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent)
    os.close(fd)
    try:
        write(Path(name))
        os.replace(name, final)
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise
    side = final.with_name(final.name + ".manifest.json")
    text = json.dumps(manifest(command, settings, started), indent=2) + "\n"
    side.write_text(text, encoding="utf-8")
    return final
