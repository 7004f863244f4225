"""Where the PJM files live: explicit path, then ``$BATTERY_ADV_DATA``, then a user cache dir."""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

from battery_adv_env.data._errors import DataFormatError

__all__ = ["ENV_VAR", "as_path", "cache_dir", "check_not_special", "data_dir", "default_source"]

ENV_VAR = "BATTERY_ADV_DATA"
"""Environment variable naming the directory that holds the Kaggle CSV files."""

_APP = "battery-adv-env"


def cache_dir() -> Path:
    r"""Return the user cache directory for the PJM files (it may not exist yet).

    ``$XDG_CACHE_HOME/battery-adv-env/pjm`` when ``XDG_CACHE_HOME`` is set (on any
    platform); otherwise ``%LOCALAPPDATA%\battery-adv-env\Cache\pjm`` on Windows,
    ``~/Library/Caches/battery-adv-env/pjm`` on macOS and
    ``~/.cache/battery-adv-env/pjm`` elsewhere.

    Returns:
        The directory as an absolute path.

    Example:
        >>> cache_dir().parts[-2:]
        ('battery-adv-env', 'pjm')
    """
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg:
        base = Path(xdg).expanduser()
    elif sys.platform == "win32":
        local = os.environ.get("LOCALAPPDATA")
        base = (Path(local) if local else Path.home() / "AppData" / "Local") / _APP / "Cache"
        return (base / "pjm").absolute()
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path.home() / ".cache"
    return (base / _APP / "pjm").absolute()


def default_source() -> tuple[Path, str]:
    """Return the data directory used when no explicit path is given, and where it came from.

    Returns:
        ``(directory, source)`` with source ``"$BATTERY_ADV_DATA"`` when that variable
        is set and non-empty, else ``"the user cache dir"``.
    """
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser().absolute(), f"${ENV_VAR}"
    return cache_dir(), "the user cache dir"


def data_dir(path: str | os.PathLike[str] | None = None) -> Path:
    """Return the directory the PJM loader reads from (it may not exist).

    Lookup order: the explicit ``path`` (a directory, or a file whose parent is
    returned), then ``$BATTERY_ADV_DATA``, then ``cache_dir()``. The first one
    that is *given* wins: a location that is set but lacks the files is an error
    at load time, never a silent fall-through to the next one.

    Args:
        path: optional explicit directory or file.

    Returns:
        The directory as an absolute path.

    Raises:
        TypeError: if ``path`` is not a string or path-like object.
        DataFormatError: if ``path`` exists but is neither a regular file nor a
            directory (a device such as ``/dev/zero``, a FIFO, a socket).

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     data_dir(tmp) == Path(tmp).absolute()
        True
    """
    if path is None:
        return default_source()[0]
    p = check_not_special(as_path(path, "path"))
    return p.parent if p.is_file() else p


_KINDS = (
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
)


def check_not_special(path: Path) -> Path:
    """Return ``path`` unless it exists and is neither a regular file nor a directory.

    Raises:
        DataFormatError: naming the path and its kind, e.g. for ``/dev/zero``.

    Example:
        >>> check_not_special(Path("/no/such/file")).as_posix()
        '/no/such/file'
        >>> try:
        ...     check_not_special(Path("/dev/null"))
        ... except ValueError as exc:
        ...     print(str(exc)[:50])
        bad PJM file /dev/null: not a regular file (a char
    """
    try:
        mode = path.stat().st_mode
    except OSError:
        return path  # absent (or unreadable): the caller reports it
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return path
    kind = next((name for test, name in _KINDS if test(mode)), "a special file")
    raise DataFormatError(
        path,
        None,
        f"not a regular file ({kind}); expected a CSV file or a directory holding the CSV files",
    )


def as_path(value: object, name: str) -> Path:
    """Return ``value`` as an absolute, user-expanded ``Path``.

    Raises:
        TypeError: if ``value`` is not a string or path-like object.
    """
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"`{name}` must be a path (str or os.PathLike), got {value!r}")
    return Path(value).expanduser().absolute()
