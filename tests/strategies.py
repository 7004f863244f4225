"""Hypothesis strategies for random input-driven systems, shared by the tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem


@st.composite
def systems(draw, max_dim: int = 3, unstable: bool | None = None):
    """Draw a random InputDrivenSystem (Q PSD, R PD), optionally open-loop unstable."""
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(1, max_dim))
    m = draw(st.integers(1, max_dim))
    p = draw(st.integers(1, max_dim))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    radius = max(abs(np.linalg.eigvals(A)))
    if unstable is None:
        target = rng.uniform(0.3, 1.1)
    else:
        target = rng.uniform(1.02, 1.1) if unstable else rng.uniform(0.3, 0.95)
    A *= target / radius
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(n, p))
    G = rng.normal(size=(n, n))
    Q = G @ G.T + 0.1 * np.eye(n)
    H = rng.normal(size=(m, m))
    R = H @ H.T + 0.1 * np.eye(m)
    return InputDrivenSystem(A, B, C, Q, R), rng
