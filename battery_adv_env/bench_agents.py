"""Deprecated alias of `battery_adv_env.bench.agents` (the benchmarks moved into one package).

Every public name still resolves here, with a `DeprecationWarning`; import
`battery_adv_env.bench.agents` instead.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

_NEW = "battery_adv_env.bench.agents"

__all__ = list(importlib.import_module(_NEW).__all__)


def __getattr__(name: str) -> Any:
    if name in __all__:
        warnings.warn(
            f"battery_adv_env.bench_agents is deprecated; import {name} from {_NEW}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(_NEW), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
