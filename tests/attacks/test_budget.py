"""The budget is never exceeded, for every attack, over random systems, forecasts and norms."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env.attacks import (
    NORMS,
    CostAttack,
    GradientAttack,
    InfeasibilityAttack,
    RandomAttack,
)
from battery_adv_env.control import LQRController
from tests.strategies import systems

ORD = {"l2": 2, "linf": np.inf, "l1": 1}


class Bounded(LQRController):
    def __init__(self, system, horizon):
        super().__init__(system, horizon)
        self.u_min, self.u_max, self.x_min, self.x_max = -1.0, 1.0, -0.5, 0.5


def build(kind, system, T, delta, norm, seed):
    if kind == "cost":
        return CostAttack(system, delta, norm=norm)
    if kind == "random":
        return RandomAttack(delta, norm=norm, seed=seed)
    if kind == "paper":
        return RandomAttack(delta, norm=norm, seed=seed, kind="paper")
    if kind == "fgsm":
        return GradientAttack(LQRController(system, T), "max_u", delta, norm=norm)
    if kind == "pgd":
        return GradientAttack(
            LQRController(system, T), "l1_u", delta, norm=norm, method="pgd", steps=3, seed=seed
        )
    if kind == "adam":
        return GradientAttack(
            Bounded(system, T),
            "state_violation",
            delta,
            norm=norm,
            method="adam",
            steps=3,
            seed=seed,
        )
    return InfeasibilityAttack(Bounded(system, T), delta, norm=norm)


@settings(max_examples=50, deadline=None)
@given(
    systems(max_dim=2),
    st.integers(1, 8),
    st.sampled_from(NORMS),
    st.sampled_from(["cost", "random", "paper", "fgsm", "pgd", "adam", "infeasibility"]),
    st.one_of(st.just(0.0), st.floats(1e-6, 1e3)),
    st.floats(1e-3, 1e3),
    st.integers(0, 1000),
)
def test_budget_never_exceeded(sys_rng, T, norm, kind, delta, scale, seed):
    system, rng = sys_rng
    x0 = rng.normal(size=system.n)
    S = scale * rng.normal(size=(T, system.p))
    keep = S.copy()
    res = build(kind, system, T, delta, norm, seed).perturb(x0, S)
    np.testing.assert_array_equal(S, keep)  # inputs untouched
    assert res.forecast.shape == S.shape
    assert res.forecast is not S
    size = np.linalg.norm((res.forecast - S).ravel(), ORD[norm])
    assert size <= delta * (1 + 1e-12)
    assert res.size == size
    assert res.delta == delta
    assert res.norm == norm
    assert np.all(np.isfinite(res.forecast))
