"""Status codes, row kinds and tuning options of the MPC solver (`battery_adv_env.control.qp`)."""

from __future__ import annotations

import numpy as np

__all__ = [
    "KKT_OPTIMAL",
    "default_options",
]

#: Kinds of the flat inequality rows: an input entry, a state entry, an epigraph row.
KIND_U, KIND_X, KIND_EPI = 0, 1, 2
#: KKT residual (`battery_adv_env.control.qp.kkt.kkt_measure`) at or below which a plan is optimal.
KKT_OPTIMAL = 1e-8
#: Result codes of the kernels.
CODE_OPTIMAL, CODE_INACCURATE, CODE_FAILED, CODE_BAD_INPUT = 0, 1, 2, 3


def default_options() -> np.ndarray:
    """Return the interior point method's tuning vector.

    Entries: ``[mu0, theta, step, polish_gap]`` - the centred start's
    complementarity ``mu0 * |grad| * |entry|`` and slack floor ``theta * |entry|``,
    the fraction of the step to the boundary, and the relative duality gap below
    which polishing is tried. Tuned on PJM-like and random instances.

    Example:
        >>> default_options().shape
        (4,)
    """
    return np.array([1.0, 0.03, 0.99, 0.03])
