"""Errors raised by the data layer (re-exported by ``battery_adv_env.data``)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["ChecksumError", "DataFormatError", "DataNotFoundError"]


class DataNotFoundError(FileNotFoundError):
    """The data files are not where the lookup order says they should be.

    The message says where the lookup went and how to get the data.
    """


class DataFormatError(ValueError):
    """A data file does not follow the expected layout.

    Attributes:
        path: the offending file.
        line: 1-based line number in the file, or ``None`` for whole-file problems.
    """

    def __init__(self, path: Path | str, line: int | None, reason: str) -> None:
        self.path = Path(path)
        self.line = line
        where = f"{self.path}, line {line}" if line is not None else f"{self.path}"
        super().__init__(f"bad PJM file {where}: {reason}")


class ChecksumError(ValueError):
    """Downloaded files do not match the published sha256 values.

    Attributes:
        mismatches: ``{file name: (expected sha256, actual sha256)}``.
    """

    def __init__(self, mismatches: dict[str, tuple[str, str]]) -> None:
        self.mismatches = dict(mismatches)
        lines = [
            f"{name}: expected sha256 {exp}, got {got}" for name, (exp, got) in mismatches.items()
        ]
        super().__init__("sha256 mismatch for " + "; ".join(lines))
