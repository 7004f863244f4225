"""Lazy access to the optional "rl" extra: Stable-Baselines3 and torch.

Nothing here imports torch or SB3 at module import time: `require_rl` does, on
first use, and turns a missing package into an `ImportError` that names the
extra to install.
"""

from __future__ import annotations

import importlib
import pickle
import zipfile
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from agents.model_files import ModelFileError

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = [
    "ALGOS",
    "RL_EXTRA_HINT",
    "algo_class",
    "load_model",
    "require_rl",
    "require_sb3",
    "require_torch",
]

#: How to install the extra (torch first: the extra does not pin it).
RL_EXTRA_HINT = 'pip install torch==2.13.0 && pip install "battery-adv-env[rl]"'


def _missing(package: str, exc: BaseException) -> ImportError:
    return ImportError(
        f"agents needs the optional 'rl' extra ({package} could not be imported: {exc}); "
        f"install it with: {RL_EXTRA_HINT}"
    )


def require_torch() -> ModuleType:
    """Return the ``torch`` module.

    Raises:
        ImportError: if torch is missing; the message names the "rl" extra.
    """
    try:
        return importlib.import_module("torch")
    except ImportError as exc:
        raise _missing("torch", exc) from exc


def require_sb3() -> ModuleType:
    """Return the ``stable_baselines3`` module (importing torch first).

    Raises:
        ImportError: if SB3 or torch is missing; the message names the "rl" extra.
    """
    require_torch()
    try:
        return importlib.import_module("stable_baselines3")
    except ImportError as exc:
        raise _missing("stable-baselines3", exc) from exc


def require_rl() -> tuple[ModuleType, ModuleType]:
    """Return ``(stable_baselines3, torch)``.

    Raises:
        ImportError: if either is missing; the message names the "rl" extra
            (``pip install "battery-adv-env[rl]"``, after torch==2.13.0).

    Example:
        >>> sb3, torch = require_rl()
        >>> hasattr(sb3, "PPO") and hasattr(torch, "nn")
        True
    """
    return require_sb3(), require_torch()


#: The algorithms the agents train and load, by their lower-case name.
ALGOS = ("ppo", "sac", "td3")


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """Return the SB3 class of ``algo`` ("ppo", "sac" or "td3").

    Raises:
        ValueError: on an unknown name.
        ImportError: if the "rl" extra is missing.
    """
    if algo not in ALGOS:
        raise ValueError(f"`algo` must be one of {ALGOS}, got {algo!r}")
    return getattr(require_sb3(), algo.upper())


def load_model(path: Any, algo: str) -> Any:
    """Load an SB3 model saved by ``model.save(path)``, on the CPU.

    An SB3 ``.zip`` holds pickled Python objects: loading one runs code from
    the file. Load only files you trust (your own trainings): this function
    reads exactly the path given and nothing else.

    Args:
        path: the ``.zip`` file (a path-like).
        algo: "ppo", "sac" or "td3".

    Returns:
        The loaded model.

    Raises:
        FileNotFoundError: if ``path`` is not a file.
        ModelFileError: if the file is not an SB3 model (not a zip, or no SB3
            data in it); the message names the file.
        ValueError: on an unknown ``algo``.
        ImportError: if the "rl" extra is missing.
    """
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"`model` file {str(file)!r} does not exist")
    cls = algo_class(algo)
    try:
        return cls.load(str(file), device="cpu")
    except (KeyError, AssertionError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise _not_a_model(file, algo, exc) from exc
    except pickle.UnpicklingError as exc:  # not a ValueError subclass
        raise _not_a_model(file, algo, exc) from exc


def _not_a_model(file: Path, algo: str, exc: BaseException) -> ModelFileError:
    detail = " ".join(str(exc).split()) or type(exc).__name__
    return ModelFileError(
        f"`model` file {str(file)!r} is not an SB3 {algo.upper()} model saved by "
        f"model.save() ({type(exc).__name__}: {detail})"
    )
