"""`results_dir`: write a command's results folder whole or not at all, with a manifest.

A command that writes a folder of results (``reproduce``, ``robustness``,
``train-* --report``) writes it into a hidden sibling temporary folder
and renames that into place when the work is done; its ``manifest.json``
holds the command, its settings, the code version and ``"complete": true``.
Interrupted, the command leaves the previous folder untouched (and the
temporary one is removed); a folder of two mixed runs cannot arise.
`write_file_atomic` does the same for one file (``evaluate --out``).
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


def _replace_dir(tmp: Path, final: Path) -> None:
    """Move ``tmp`` to ``final``; an existing ``final`` is moved aside first, then removed."""
    old = None
    if final.exists() or final.is_symlink():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".old", dir=final.parent))
        os.replace(final, old / final.name)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextmanager
def results_dir(out: Any, command: str, settings: Mapping[str, Any]) -> Iterator[Path]:
    """Yield a temporary folder to write into; on success it becomes ``out`` with a manifest.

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
        ...     names, json.loads((out / MANIFEST).read_text())["complete"]
        (['a.csv', 'manifest.json'], True)
    """
    final = Path(out)
    if final.is_file():
        raise ValueError(f"`out` {str(final)!r} must be a folder, got an existing file")
    final.parent.mkdir(parents=True, exist_ok=True)
    started = time.time()
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent))
    try:
        yield tmp
        text = json.dumps(manifest(command, settings, started), indent=2) + "\n"
        (tmp / MANIFEST).write_text(text, encoding="utf-8")
        _replace_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
