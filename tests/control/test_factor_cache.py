"""The kept factorisations of the warm start: keys, least-recently-used eviction, exact plans."""

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.control import qp as fc
from tests.control.mpc_reference import constrained_instances


def test_slot_count_caps_the_memory():
    assert fc.slot_count(120, 1, 1) == fc.SLOTS
    assert fc.slot_count(120, 16, 16) == 1
    for T, n in [(24, 1), (120, 4), (2000, 1), (120, 16)]:
        K = fc.slot_count(T, n, n)
        per_slot = (fc.cache_size(T, n, n) - 1) / K - (2 + 2 * T * n)
        assert K == 1 or K * per_slot <= 2**18


def _alternating(T, seed):
    """Forecasts alternating between a few base shapes: the active sets recur."""
    rng = np.random.default_rng(seed)
    bases = [20.0 + a * np.sin(np.arange(T) / 3.0 + a) for a in (2.0, 6.0, 9.0, 4.0, 7.0)]
    return [bases[k % 5] + 0.05 * rng.standard_normal(T) for k in rng.integers(0, 5, 40)]


@pytest.mark.parametrize("energy", [None, 0.9])
def test_plans_on_kept_factorisations_equal_cold_plans(energy):
    """Forecasts revisiting 5 active sets (more than the 4 slots): every plan exact."""
    T = 30
    kw = {"u_min": 10.0, "u_max": 30.0}
    if energy is not None:
        kw["energy_budget"] = energy * 30.0 * T
    warm = MPCController(InputDrivenSystem.paper(), T, constraints=MPCConstraints(**kw))
    cold = MPCController(
        InputDrivenSystem.paper(), T, warm_start=False, constraints=MPCConstraints(**kw)
    )
    used = 0
    for S in _alternating(T, 3):
        a, b = warm.plan(0.0, S), cold.plan(0.0, S)
        assert a.status == b.status == "optimal"
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9 * np.abs(b.u).max())
        assert a.objective == pytest.approx(b.objective, rel=1e-9)
        used += a.info["warm_start"]
    assert used >= 30


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances(), st.integers(0, 2**31 - 1))
def test_revisited_problems_give_the_cold_plan(inst, seed):
    """Random systems and bounds: A, B, C, A, B, C ... warm plans agree with cold ones."""
    system, T, x0, S, kw = inst
    warm = MPCController(system, T, constraints=MPCConstraints(**kw))
    cold = MPCController(system, T, warm_start=False, constraints=MPCConstraints(**kw))
    rng = np.random.default_rng(seed)
    problems = [(x0 + 0.2 * rng.standard_normal(x0.shape), S + rng.standard_normal(S.shape))
                for _ in range(3)]  # fmt: skip
    hits = 0
    for k in range(9):
        xk, Sk = problems[k % 3]
        a, b = warm.plan(xk, Sk), cold.plan(xk, Sk)
        assert a.status == b.status
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9 * max(1.0, np.abs(b.u).max()))
        hits += bool(a.info.get("warm_start", False))
    assume(hits > 0)
