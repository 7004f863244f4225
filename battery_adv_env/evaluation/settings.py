"""The settings both sweeps share: how the attacks run, and how the sweep is executed.

`evaluate` and `closed_loop_evaluate` take the same two bundles and pass them
down to the engine and its workers unchanged:

* `AttackSettings`: the budget's norm, the gradient attacks' method, steps,
  step size, restarts and smoothing, the factories' extra options, whether
  attack names may import code, and the seed every random draw derives from;
* `RunSettings`: joblib workers or a Dask client, series per task, a progress
  bar, and whether the rows keep their arrays.

Both are frozen dataclasses, checked when made: a bad field raises a
`TypeError` or `ValueError` that names it and echoes the value.

Example:
    >>> settings = AttackSettings(method="pgd", steps=10)
    >>> settings.factory_options()["steps"], settings.norm
    (10, 'l2')
    >>> AttackSettings(steps=0)
    Traceback (most recent call last):
    ...
    ValueError: `steps` must be >= 1, got 0
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from battery_adv_env._validation import (
    check_bool,
    check_n_jobs,
    check_nonnegative_int,
    check_positive_int,
    check_positive_real,
)

__all__ = ["METHODS", "AttackSettings", "RunSettings", "bundle_or_default"]

#: The gradient attacks' methods.
METHODS = ("fgsm", "pgd", "adam")


@dataclass(frozen=True)
class AttackSettings:
    """How the attacks of a sweep are run (the same for every attack, budget and series).

    Attributes:
        norm: the budget's norm, "l2" (default, the paper's), "linf" or "l1".
        method: the gradient attacks' method, "fgsm" (default: the paper's one step),
            "pgd" or "adam".
        steps: iterations of "pgd" / "adam", an int >= 1 (default 1).
        step_size: their step, in the forecast's units (None, the default: the attack's own).
        restarts: their random restarts, an int >= 0 (default 0).
        smooth: temperature of smooth surrogate gradients, > 0 (None, the default:
            subgradients).
        options: extra keys for the attack factories (`AttackContext.options`), e.g.
            ``{"learned_model": PATH}``; they override the keys above (default: none).
        allow_import: let the attack names hold ``"module:callable"``, which imports that
            module (runs its code). False by default, so that names taken from a user (a
            config file, a command line) never import code (see `get_attack`).
        seed: the seed every random draw derives from (per row, see `row_seed`), an
            int >= 0 (default 0).

    Raises:
        TypeError: on a field of the wrong type (a non-string ``norm``, a non-integer
            ``steps``, ``restarts`` or ``seed``, a non-mapping ``options``, a non-bool
            ``allow_import``).
        ValueError: on an unknown ``norm`` or ``method``, ``steps < 1``, ``restarts < 0``,
            ``seed < 0`` or a ``step_size`` / ``smooth`` that is not > 0.

    Example:
        >>> AttackSettings(method="newton")
        Traceback (most recent call last):
        ...
        ValueError: `method` must be 'fgsm', 'pgd' or 'adam', got 'newton'
    """

    norm: str = "l2"
    method: str = "fgsm"
    steps: int = 1
    step_size: float | None = None
    restarts: int = 0
    smooth: float | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    allow_import: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        from battery_adv_env.attacks.base import check_norm

        check_norm(self.norm)
        if self.method not in METHODS:
            raise ValueError(f"`method` must be 'fgsm', 'pgd' or 'adam', got {self.method!r}")
        set_ = object.__setattr__
        set_(self, "steps", check_positive_int(self.steps, "steps"))
        if self.step_size is not None:
            set_(self, "step_size", check_positive_real(self.step_size, "step_size"))
        set_(self, "restarts", check_nonnegative_int(self.restarts, "restarts"))
        if self.smooth is not None:
            set_(self, "smooth", check_positive_real(self.smooth, "smooth"))
        if self.options is None:
            set_(self, "options", {})
        elif not isinstance(self.options, Mapping):
            raise TypeError(f"`options` must be a mapping, got {self.options!r}")
        else:
            set_(self, "options", dict(self.options))
        check_bool(self.allow_import, "allow_import")
        set_(self, "seed", check_nonnegative_int(self.seed, "seed"))

    def factory_options(self, setting: str = "open_loop") -> dict[str, Any]:
        """Return the factories' `AttackContext.options`: the gradient settings, then `options`.

        Args:
            setting: "open_loop" or "closed_loop"; the closed loop's options end in
                ``"setting": "closed_loop"`` (the episode attacks need it).
        """
        out = {
            "method": self.method,
            "steps": self.steps,
            "step_size": self.step_size,
            "restarts": self.restarts,
            "smooth": self.smooth,
            **self.options,
        }
        if setting == "closed_loop":
            out["setting"] = "closed_loop"
        return out


@dataclass(frozen=True)
class RunSettings:
    """How a sweep is executed, and what its rows keep (never what they hold).

    Every random draw is seeded per row, so the frame is the same, bit for bit, for any
    ``n_jobs``, backend or cluster at a fixed ``chunk_size``.

    Attributes:
        n_jobs: joblib workers: an int >= 1 (default 1: in this process), -1 (every
            core) or None (joblib's active default, e.g. inside
            ``joblib.parallel_config(backend="dask")``).
        client: a `dask.distributed.Client`; the chunks then run on its cluster
            (default None). It is used by this process only, never sent to a worker.
        chunk_size: series per task, an int >= 1 (None, the default: `CHUNK_SIZE`).
            Another size changes the numbers only by floating-point rounding (BLAS
            blocks a batch of different width differently).
        progress: show a tqdm bar on stderr (a string: the bar's label; default False).
        keep_arrays: add the object columns ``forecast`` and ``u`` to every row
            (default False).

    Raises:
        TypeError: on an ``n_jobs`` or ``chunk_size`` that is not an integer (or None),
            a ``progress`` that is neither a bool nor a string, a non-bool ``keep_arrays``.
        ValueError: on ``n_jobs`` 0 or below -1, or ``chunk_size < 1``.

    Example:
        >>> RunSettings(n_jobs=0)
        Traceback (most recent call last):
        ...
        ValueError: `n_jobs` must be >= 1 or -1 (every core), got 0
    """

    n_jobs: int | None = 1
    client: Any = None
    chunk_size: int | None = None
    progress: bool | str = False
    keep_arrays: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.n_jobs is not None:
            set_(self, "n_jobs", check_n_jobs(self.n_jobs, "n_jobs"))
        if self.chunk_size is not None:
            set_(self, "chunk_size", check_positive_int(self.chunk_size, "chunk_size"))
        if not isinstance(self.progress, (bool, str)):
            raise TypeError(f"`progress` must be a bool or a string, got {self.progress!r}")
        check_bool(self.keep_arrays, "keep_arrays")


def bundle_or_default(value: Any, kind: type, name: str) -> Any:
    """Return ``value`` if it is a ``kind`` (`AttackSettings`, `RunSettings`), ``kind()`` for None.

    Raises:
        TypeError: if ``value`` is neither None nor a ``kind``.

    Example:
        >>> bundle_or_default(None, RunSettings, "run_settings").n_jobs
        1
    """
    if value is None:
        return kind()
    if not isinstance(value, kind):
        raise TypeError(f"`{name}` must be a {kind.__name__} or None, got {value!r}")
    return value
