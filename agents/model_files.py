"""`ModelFileError` and the reading of a model's metadata file (JSON, never a pickle).

A trained model is a pair of files: the SB3 ``.zip`` (pickles: load only
files you trust) and a ``.json`` of metadata next to it. A file that is there
but cannot be read as what it should be raises `ModelFileError`, which names
the file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["ModelFileError", "check_observation_shape", "metadata_file", "read_json"]


class ModelFileError(ValueError):
    """A model or metadata file exists but is not what it should be.

    Raised for a metadata ``.json`` that does not parse (or is not a JSON
    object) and for a ``.zip`` that SB3 cannot load (no SB3 data in it, a
    broken archive). The message names the file.

    Example:
        >>> err = ModelFileError("`model` file 'm.zip' is not an SB3 model")
        >>> isinstance(err, ValueError)
        True
    """


def read_json(file: Any, what: str = "metadata") -> dict[str, Any]:
    """Return the JSON object in ``file``.

    Args:
        file: the path of the JSON file (it must exist).
        what: what the file is, for the error message.

    Returns:
        The parsed dict.

    Raises:
        ModelFileError: if the file is not UTF-8 JSON or holds no JSON object.

    Example:
        >>> import tempfile, pathlib
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "model.json"
        >>> _ = path.write_text('{"algo": "ppo"}')
        >>> read_json(path)
        {'algo': 'ppo'}
    """
    path = Path(file)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"the {what} file {str(path)!r} is not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise ModelFileError(
            f"the {what} file {str(path)!r} must hold a JSON object, got {type(data).__name__}"
        )
    return data


def check_observation_shape(model: Any, want: tuple[int, ...], path: Any = None) -> None:
    """Refuse a loaded model whose observation shape is not ``want`` (its metadata's env).

    Raises:
        ValueError: naming the model file (when ``path`` is given) and both shapes.
    """
    got = getattr(getattr(model, "observation_space", None), "shape", None)
    if got is not None and tuple(got) != tuple(want):
        where = f" file {str(path)!r}" if path is not None else ""
        raise ValueError(
            f"`model`{where} reads observations of shape {tuple(got)}, but its metadata "
            f"describes {tuple(want)}: a model of another env"
        )


def metadata_file(model_path: Any) -> Path:
    """Return the metadata file ``MODEL.json`` of a model file ``MODEL.zip``.

    Raises:
        FileNotFoundError: naming the zip if it does not exist, else the missing metadata file.
    """
    path = Path(model_path)
    if not path.is_file():
        raise FileNotFoundError(f"`model` file {str(path)!r} does not exist")
    file = path.with_suffix(".json")
    if not file.is_file():
        raise FileNotFoundError(f"`model` has no metadata file {str(file)!r}")
    return file
