"""Download the PJM data with kagglehub, check its sha256, and the ``battery-adv data`` commands.

``kagglehub`` is an optional dependency (``pip install battery-adv-env[fetch]``)
and is imported only when a download is needed. ``EXPECTED_SHA256`` is the
source of truth for the file contents: the table published with the data set's
README (the paper's results depend on these exact bytes).

Command line: the lead's CLI calls ``add_data_commands(subparsers)``, which adds
``data fetch [--dest DIR] [--force]``, ``data verify [DIR | FILE]`` and ``data path``;
every leaf sets ``func``, a handler ``func(args) -> int`` (the exit status: 1
when ``verify`` finds a missing or mismatching file). Errors are raised as typed
exceptions, which the CLI prints as one line (exit status 2).
``data_main(argv)`` runs the same commands standalone.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from types import MappingProxyType, ModuleType
from typing import Any

from battery_adv_env.data._errors import ChecksumError, DataNotFoundError
from battery_adv_env.data._paths import (
    ENV_VAR,
    as_path,
    check_not_special,
    data_dir,
    default_source,
)

__all__ = [
    "EXPECTED_SHA256",
    "KAGGLE_DATASET",
    "UNCONFIRMED",
    "add_data_commands",
    "data_main",
    "fetch",
    "sha256_file",
    "verify",
]

KAGGLE_DATASET = "robikscube/hourly-energy-consumption"
"""Kaggle handle of "Hourly Energy Consumption" (Rob Mulla; PJM data; CC0 1.0)."""

EXPECTED_SHA256: MappingProxyType[str, str] = MappingProxyType(
    {
        "AEP_hourly.csv": "109d122f7b485555c609eecdec2cd5a03172e0a08acd358d863acc93eb452585",
        "COMED_hourly.csv": "2e79007e3f1be8765c92ff2b26314c0df0507bdd783110388a1e8d678d13fa1e",
        "DAYTON_hourly.csv": "84d3397231d5819b5cf086ef9e87cadf6dd7954085f2834be7e37257702ec768",
        "DEOK_hourly.csv": "070f9e0ece2fa97d5585f85bbf36122f5b3ab7f7f166db95fd0ebc3958d37600",
        "DOM_hourly.csv": "aa040e6ff42029dbc6698066d1a12765b00c56f993127af22f26aa9b769373a6",
        "DUQ_hourly.csv": "d4e09cca9f50c0c46eeef9feb8e5def5778368081c9af2a45cc0e8a798218071",
        "EKPC_hourly.csv": "2036a4ed539b10d42b9249a662d1e55eda555bba8673745ee1f5586db5cfe6ab",
        "FE_hourly.csv": "f2a4b89417cab06aaba451093f90d237fec911ccc70cd29a34449baaefdb8b3d",
        "NI_hourly.csv": "8de74f28ae6d03bd5d33050b00a2a1a001a8bff37e8e7100bf790003ea61030f",
        "PJME_hourly.csv": "4eb2b16d42bf07ec41ab55cb842191594cb69452725a6d3c0991658a628fde84",
        "PJMW_hourly.csv": "74b9c6c03e74933bfaf1f472eea18a2a09552289317858f6b1931fbc87c3996f",
        "PJM_Load_hourly.csv": "7dc080b7dfa4812c92f609a99cf1900cfbd49656412e744bf977d83500cebda0",
        "est_hourly.paruqet": "edcf1be70ba2fd56ee2d63c0dd6271d72640766b8aaa767641cfc2d1b81c0c6b",
    }
)
"""File name -> sha256 of the Kaggle files (``est_hourly.paruqet`` is the original spelling)."""

UNCONFIRMED = frozenset({"NI_hourly.csv"})
"""Files whose published hash is of a faithful reconstruction, not confirmed against the
Kaggle bytes: a mismatch there is a warning, not an error."""

_CHUNK = 1 << 20


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Return the hex sha256 of the file at ``path``.

    Raises:
        TypeError: if ``path`` is not path-like.
        FileNotFoundError: if the file does not exist.

    Example:
        >>> import pathlib, tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     f = pathlib.Path(tmp) / "x"
        ...     _ = f.write_bytes(b"abc")
        ...     sha256_file(f)[:16]
        'ba7816bf8f01cfea'
    """
    digest = hashlib.sha256()
    with as_path(path, "path").open("rb") as fh:
        for chunk in iter(lambda: fh.read(_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _check_directory(directory: Any, name: str) -> Path:
    path = check_not_special(as_path(directory, name))
    if not path.is_dir():
        raise DataNotFoundError(
            f"`{name}` {str(directory)!r} is not a directory (resolved to {path})"
        )
    return path


def _check_target(directory: Any) -> Path:
    """Return the data directory or data file to verify, rejecting anything else."""
    path = check_not_special(as_path(directory, "directory"))
    if path.is_file():
        if path.name not in EXPECTED_SHA256:
            raise ValueError(
                f"`directory` {str(directory)!r} is a file without a published sha256: "
                f"its name {path.name!r} must be one of {sorted(EXPECTED_SHA256)}"
            )
        return path
    if not path.is_dir():
        raise DataNotFoundError(
            f"`directory` {str(directory)!r} is neither a directory nor a data file "
            f"(resolved to {path})"
        )
    return path


def verify(directory: str | os.PathLike[str]) -> dict[str, bool]:
    """Check the sha256 of every file of ``EXPECTED_SHA256`` in ``directory``, or of one file.

    Args:
        directory: the data directory, or one data file (its name must be a key
            of ``EXPECTED_SHA256``, e.g. ``AEP_hourly.csv``).

    Returns:
        ``{file name: True if the file exists and its sha256 matches}``: for a
        directory, every file of ``EXPECTED_SHA256`` in table order; for a file,
        that file only.

    Raises:
        TypeError: if ``directory`` is not path-like.
        DataNotFoundError: if ``directory`` is neither a directory nor a file.
        DataFormatError: if it is a device, FIFO or socket (e.g. ``/dev/zero``).
        ValueError: if it is a file whose name has no published sha256.

    Example:
        >>> import pathlib, tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     result = verify(tmp)
        ...     csv = pathlib.Path(tmp) / "AEP_hourly.csv"
        ...     _ = csv.write_text("Datetime,AEP_MW")
        ...     one = verify(csv)
        >>> len(result), any(result.values()), one
        (13, False, {'AEP_hourly.csv': False})
    """
    target = _check_target(directory)
    if target.is_file():
        return {target.name: sha256_file(target) == EXPECTED_SHA256[target.name]}
    return {
        name: (target / name).is_file() and sha256_file(target / name) == expected
        for name, expected in EXPECTED_SHA256.items()
    }


def _import_kagglehub() -> ModuleType:
    try:
        return importlib.import_module("kagglehub")
    except ImportError as exc:
        raise ImportError(
            "downloading the PJM data needs kagglehub: `pip install battery-adv-env[fetch]` "
            "(or download the Kaggle data set yourself and set BATTERY_ADV_DATA)"
        ) from exc


def _find(root: Path, name: str) -> Path | None:
    direct = root / name
    if direct.is_file():
        return direct
    matches = sorted(p for p in root.rglob(name) if p.is_file())
    return matches[0] if matches else None


def _copy_hashing(src: Path, dst: Path) -> str:
    """Copy ``src`` to ``dst`` (contents only) and return the sha256 of the bytes copied."""
    digest = hashlib.sha256()
    with src.open("rb") as fin, dst.open("wb") as fout:
        for chunk in iter(lambda: fin.read(_CHUNK), b""):
            digest.update(chunk)
            fout.write(chunk)
    return digest.hexdigest()


def fetch(dest: str | os.PathLike[str] | None = None, *, force: bool = False) -> Path:
    """Download the Kaggle data set into ``dest`` and verify every file's sha256.

    If ``dest`` already holds every file with the right sha256 and ``force`` is
    False, nothing is downloaded. Otherwise kagglehub downloads (or reuses its own
    cache of) ``KAGGLE_DATASET``, the files of ``EXPECTED_SHA256`` are copied into a
    staging directory inside ``dest`` and hashed, and only if all match are they
    moved into ``dest`` (so a bad download never replaces good files). A mismatch
    of a file in ``UNCONFIRMED`` only warns and the file is installed.

    Args:
        dest: target directory; by default ``$BATTERY_ADV_DATA`` if set, else the
            user cache dir, i.e. where ``load_pjm`` looks without a path.
        force: download again (``force_download=True`` for kagglehub) and replace
            the files even if they verify.

    Returns:
        The directory holding the verified files.

    Raises:
        ImportError: if kagglehub is not installed (install the ``fetch`` extra).
        TypeError: if ``dest`` is not path-like or ``force`` is not a bool.
        DataNotFoundError: if ``dest`` exists but is not a directory, or the
            download lacks some of the expected files.
        ChecksumError: if a downloaded file's sha256 differs from ``EXPECTED_SHA256``.

    Example:
        >>> KAGGLE_DATASET
        'robikscube/hourly-energy-consumption'
        >>> path = fetch()  # doctest: +SKIP
    """
    if not isinstance(force, bool):
        raise TypeError(f"`force` must be a bool, got {force!r}")
    target = default_source()[0] if dest is None else as_path(dest, "dest")
    if check_not_special(target).exists() and not target.is_dir():
        raise DataNotFoundError(f"`dest` {str(dest)!r} is not a directory (resolved to {target})")
    if not force and target.is_dir() and all(verify(target).values()):
        return target
    kagglehub = _import_kagglehub()
    source = Path(kagglehub.dataset_download(KAGGLE_DATASET, force_download=force))
    located = {name: _find(source, name) for name in EXPECTED_SHA256}
    missing = [name for name, file in located.items() if file is None]
    if missing:
        raise DataNotFoundError(f"the download of {KAGGLE_DATASET} in {source} lacks {missing}")
    found = {name: file for name, file in located.items() if file is not None}
    target.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".fetch-", dir=target))
    unconfirmed: dict[str, tuple[str, str]] = {}
    try:
        mismatches: dict[str, tuple[str, str]] = {}
        for name, file in found.items():
            got = _copy_hashing(file, staging / name)
            if got != EXPECTED_SHA256[name]:
                bucket = unconfirmed if name in UNCONFIRMED else mismatches
                bucket[name] = (EXPECTED_SHA256[name], got)
        if mismatches:
            raise ChecksumError(mismatches)
        for name in found:
            os.replace(staging / name, target / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    for name, (expected, got) in unconfirmed.items():
        warnings.warn(
            f"{name}: sha256 {got} differs from the published {expected}, which is of a "
            "reconstruction not confirmed against the Kaggle bytes; the downloaded file was kept",
            UserWarning,
            stacklevel=2,
        )
    return target


# ---------------------------------------------------------------- command line


def _cmd_fetch(args: argparse.Namespace) -> int:
    sys.stdout.write(f"{fetch(args.dest, force=args.force)}\n")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    target = data_dir() if args.directory is None else args.directory
    result = verify(target)
    where = as_path(target, "directory")
    directory = where.parent if where.is_file() else where
    for name, ok in result.items():
        status = "ok" if ok else ("MISMATCH" if (directory / name).is_file() else "missing")
        sys.stdout.write(f"{status:<9}{name}\n")
    bad = sum(not ok for ok in result.values())
    if bad:
        sys.stdout.write(f"{where}: {bad} of {len(result)} files missing or with a wrong sha256\n")
        return 1
    what = f"all {len(result)} files" if len(result) > 1 else "sha256"
    sys.stdout.write(f"{where}: {what} verified\n")
    return 0


def _cmd_path(args: argparse.Namespace) -> int:
    directory = data_dir()
    sys.stdout.write(f"{directory}\n")
    if not directory.is_dir():
        sys.stderr.write(f"note: {directory} does not exist yet; run `battery-adv data fetch`\n")
    return 0


def _add_leaves(sub: argparse._SubParsersAction) -> None:
    fetch_p = sub.add_parser(
        "fetch",
        help=f"download the Kaggle data set {KAGGLE_DATASET} and verify it",
        description=(
            f"Download {KAGGLE_DATASET} with kagglehub (pip install battery-adv-env[fetch]), "
            f"copy its {len(EXPECTED_SHA256)} files into DIR and check their sha256."
        ),
    )
    fetch_p.add_argument(
        "--dest",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"target directory (default: ${ENV_VAR} if set, else the user cache dir)",
    )
    fetch_p.add_argument(
        "--force", action="store_true", help="download and copy even if DIR verifies"
    )
    fetch_p.set_defaults(func=_cmd_fetch)

    verify_p = sub.add_parser("verify", help="check the sha256 of every data file (or of one file)")
    verify_p.add_argument(
        "directory",
        nargs="?",
        type=Path,
        default=None,
        metavar="PATH",
        help="data directory, or one data file (default: the directory `data path` prints)",
    )
    verify_p.set_defaults(func=_cmd_verify)

    path_p = sub.add_parser("path", help="print the data directory the loader uses")
    path_p.set_defaults(func=_cmd_path)


def add_data_commands(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``data`` command with ``fetch``, ``verify`` and ``path`` to an argparse CLI.

    Args:
        subparsers: the object returned by ``parser.add_subparsers()``.

    Returns:
        The ``data`` sub-parser. Each leaf sets ``func(args) -> int`` (exit status).

    Example:
        >>> parser = argparse.ArgumentParser(prog="battery-adv")
        >>> _ = add_data_commands(parser.add_subparsers(dest="command", required=True))
        >>> args = parser.parse_args(["data", "fetch", "--force"])
        >>> args.force, args.dest, args.func.__name__
        (True, None, '_cmd_fetch')
    """
    data = subparsers.add_parser(
        "data",
        help="get, check and locate the PJM data",
        description="Get, check and locate the PJM hourly load data (Kaggle).",
    )
    _add_leaves(
        data.add_subparsers(dest="data_command", required=True, metavar="{fetch,verify,path}")
    )
    return data


def data_main(argv: Sequence[str] | None = None) -> int:
    """Run ``battery-adv data ...`` with ``argv`` (the words after ``data``).

    Args:
        argv: e.g. ``["verify", "/path/to/pjm"]``; defaults to ``sys.argv[1:]``.

    Returns:
        The exit status: 0 on success, 1 when ``verify`` finds a missing or
        mismatching file, 2 on an error, printed as one line
        ``battery-adv data CMD: error: ...`` on stderr (as the ``battery-adv`` CLI does).

    Example:
        >>> import contextlib, io
        >>> with contextlib.redirect_stdout(io.StringIO()) as out:
        ...     status = data_main(["path"])
        >>> status, out.getvalue().strip() == str(data_dir())
        (0, True)
    """
    parser = argparse.ArgumentParser(
        prog="battery-adv data", description="Get, check and locate the PJM data."
    )
    _add_leaves(
        parser.add_subparsers(dest="data_command", required=True, metavar="{fetch,verify,path}")
    )
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except Exception as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        sys.stderr.write(f"{parser.prog} {args.data_command}: error: {message}\n")
        return 2
