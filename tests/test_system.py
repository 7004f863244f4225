import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from tests.strategies import systems


def recursive_rollout(A, B, C, x0, u, S):
    x = [np.asarray(x0, float)]
    for t in range(len(u)):
        x.append(A @ x[-1] + B @ u[t] + C @ S[t])
    return np.array(x)


@settings(max_examples=30, deadline=None)
@given(systems(), st.integers(1, 25))
def test_rollout_equals_lifted_formula(sys_rng, T):
    system, rng = sys_rng
    x0 = rng.normal(size=system.n)
    u = rng.normal(size=(T, system.m))
    S = rng.normal(size=(T, system.p))
    x = system.rollout(x0, u, S)
    np.testing.assert_allclose(
        x, recursive_rollout(system.A, system.B, system.C, x0, u, S), rtol=1e-12, atol=1e-12
    )
    lifted = system.lift(T)
    stacked = lifted.Phi @ x0 + lifted.M @ u.reshape(-1) + lifted.N @ S.reshape(-1)
    np.testing.assert_allclose(stacked, x[1:].reshape(-1), rtol=1e-9, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(systems(), st.integers(1, 20))
def test_cost_is_quadratic_form_of_eq3(sys_rng, T):
    system, rng = sys_rng
    x0 = rng.normal(size=system.n)
    u = rng.normal(size=(T, system.m))
    S = rng.normal(size=(T, system.p))
    x = recursive_rollout(system.A, system.B, system.C, x0, u, S)
    direct = sum(xt @ system.Q @ xt for xt in x) + sum(ut @ system.R @ ut for ut in u)
    assert system.cost(u, S, x0) == pytest.approx(direct, rel=1e-10, abs=1e-10)
    lifted = system.lift(T)
    free = lifted.Phi @ x0 + lifted.N @ S.reshape(-1)
    const = x0 @ system.Q @ x0 + free @ lifted.Qbar @ free
    uf = u.reshape(-1)
    eq3 = uf @ lifted.K @ uf + 2 * lifted.k(x0, S.reshape(-1)) @ uf + const
    assert eq3 == pytest.approx(direct, rel=1e-8, abs=1e-8)


@settings(max_examples=30, deadline=None)
@given(systems(), st.integers(1, 20))
def test_psi_is_psd_and_dominant_eig_is_largest(sys_rng, T):
    system, _ = sys_rng
    lam1, v1 = system.lift(T).dominant_eig()
    psi = system.lift(T).Psi
    eigs = np.linalg.eigvalsh(psi)
    assert eigs.min() >= -1e-8 * max(1.0, eigs.max())
    assert lam1 == pytest.approx(eigs.max(), rel=1e-10)
    assert np.linalg.norm(v1) == pytest.approx(1.0)
    np.testing.assert_allclose(psi @ v1, lam1 * v1, atol=1e-8 * max(1.0, lam1))


def test_lifted_cached_and_read_only():
    system = InputDrivenSystem.paper()
    assert system.lift(10) is system.lift(10)
    with pytest.raises(ValueError, match="read-only"):
        system.lift(10).K[0, 0] = 5.0
    _, v1 = system.dominant_eig(10)
    v1[:] = 0.0  # a returned copy: the cache must be unaffected
    assert np.linalg.norm(system.dominant_eig(10)[1]) == pytest.approx(1.0)


def test_paper_constants_scalars_accepted():
    system = InputDrivenSystem.paper()
    assert (system.n, system.m, system.p) == (1, 1, 1)
    assert system.B.item() == -1.0
    x = system.rollout(1.0, [2.0, 0.0], [1.0, 3.0])
    np.testing.assert_allclose(x.ravel(), [1.0, 0.0, 3.0])


def test_inputs_not_modified():
    A = np.array([[1.0]])
    u = np.array([1.0, 2.0])
    S = np.array([1.0, 1.0])
    system = InputDrivenSystem(A, -1.0, 1.0, 1.0, 1.0)
    system.rollout(np.array([1.0]), u, S)
    A[0, 0] = 2.0
    assert system.A[0, 0] == 1.0
    np.testing.assert_array_equal(u, [1.0, 2.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"A": np.ones((2, 3))}, "`A` must be square"),
        ({"B": np.ones((2, 1))}, r"`B` must have shape \(1, \*\)"),
        ({"C": [[np.nan]]}, "`C` must be finite"),
        ({"Q": [[-1.0]]}, "`Q` must be positive semidefinite"),
        ({"R": [[0.0]]}, "`R` must be positive definite"),
        ({"A": "abc"}, "`A` must be numeric"),
        ({"A": np.ones((1, 1, 1))}, "`A` must be a scalar or a 2-D matrix"),
    ],
)
def test_bad_construction(kwargs, match):
    args = {"A": 1.0, "B": -1.0, "C": 1.0, "Q": 1.0, "R": 1.0} | kwargs
    with pytest.raises((ValueError, TypeError), match=match):
        InputDrivenSystem(**args)


def test_nonsymmetric_q_rejected():
    with pytest.raises(ValueError, match="`Q` must be symmetric"):
        InputDrivenSystem(
            np.eye(2), np.ones((2, 1)), np.ones((2, 1)), [[1.0, 0.5], [0.0, 1.0]], 1.0
        )


@pytest.mark.parametrize(
    ("call", "match", "exc"),
    [
        (lambda s: s.lift(0), "`horizon` must be >= 1, got 0", ValueError),
        (lambda s: s.lift(2.5), "`horizon` must be an integer", TypeError),
        (lambda s: s.rollout([1.0, 2.0], [1.0], [1.0]), r"`x0` must have shape \(1,\)", ValueError),
        (lambda s: s.rollout(1.0, [1.0, 2.0], [1.0]), r"`S` must have 2 time steps", ValueError),
        (lambda s: s.rollout(1.0, [np.inf], [1.0]), "`u` must be finite", ValueError),
        (lambda s: s.cost([[1.0, 2.0]], [1.0], 1.0), r"`u` must have shape \(T, 1\)", ValueError),
    ],
)
def test_bad_calls(call, match, exc):
    with pytest.raises(exc, match=match):
        call(InputDrivenSystem.paper())


def test_lift_long_unstable_horizon_still_solves():
    """K is PD in exact arithmetic; rounding must not make lift() fail (rho(A)^T ~ 1e8)."""
    system = InputDrivenSystem(
        np.array([[1.1, 0.3], [0.0, 1.05]]), np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2)
    )
    lifted = system.lift(190)
    rng = np.random.default_rng(0)
    rhs = rng.normal(size=lifted.K.shape[0])
    z = lifted.solve_K(lifted.K @ rhs)
    # the solve is backward stable: the residual is small relative to ||K|| ||z||
    resid = np.linalg.norm(lifted.K @ z - lifted.K @ rhs)
    assert resid <= 1e-10 * np.linalg.norm(lifted.K, 2) * np.linalg.norm(z)


# -- hostile inputs: bool and complex numbers, overflow ------------------------------------------


@pytest.mark.parametrize("key", ["A", "B", "C", "Q", "R"])
@pytest.mark.parametrize(
    ("value", "kind"),
    [
        (True, "bool"),
        ([[True]], "bool"),
        (1 + 0j, "complex"),
        (np.ones((1, 1), complex), "complex"),
    ],
)
def test_bool_and_complex_system_matrices_are_type_errors(key, value, kind):
    args = {"A": 1.0, "B": -1.0, "C": 1.0, "Q": 1.0, "R": 1.0} | {key: value}
    with pytest.raises(TypeError, match=rf"`{key}` must be numeric \(real, not {kind}\)"):
        InputDrivenSystem(**args)


def test_integer_matrices_are_accepted():
    system = InputDrivenSystem(
        np.eye(2, dtype=int), [[1], [0]], [[0], [1]], np.eye(2, dtype=int), 2
    )
    assert system.A.dtype == np.float64
    np.testing.assert_array_equal(system.R, [[2.0]])


@pytest.mark.parametrize(
    ("call", "arg", "kind"),
    [
        (lambda s: s.rollout(True, [1.0], [1.0]), "x0", "bool"),
        (lambda s: s.rollout(1j, [1.0], [1.0]), "x0", "complex"),
        (lambda s: s.rollout(1.0, [True], [1.0]), "u", "bool"),
        (lambda s: s.rollout(1.0, [1.0], np.ones(1, dtype=complex)), "S", "complex"),
        (lambda s: s.cost([1.0], [False], 1.0), "S", "bool"),
    ],
)
def test_bool_and_complex_simulation_inputs_are_type_errors(call, arg, kind):
    with pytest.raises(TypeError, match=rf"`{arg}` must be numeric \(real, not {kind}\)"):
        call(InputDrivenSystem.paper())


def test_check_scale_flags_exactly_the_overflowing_uncontrolled_cost():
    system = InputDrivenSystem(1.5, -1.0, 1.0, 1.0, 1.0)
    T = 40
    for scale in (1.0, 1e100, 1e140, 1e145, 1e150, 1e200):
        S = np.full((T, 1), scale)
        # the independent value: x_t = 1.5^t + s (1.5^t - 1) / 0.5, summed in long double
        t = np.arange(T + 1, dtype=np.longdouble)
        x = 1.5**t + np.longdouble(scale) * (1.5**t - 1) / 0.5
        overflow = float(np.sum(x * x)) == np.inf
        if overflow:
            with pytest.raises(ValueError, match=r"`forecast` overflows float64"):
                system.check_scale(np.ones(1), S, "forecast")
        else:
            system.check_scale(np.ones(1), S, "forecast")
    with pytest.raises(ValueError, match=r"`x0` overflows float64"):
        system.check_scale(np.full(1, 1e300), np.zeros((T, 1)), "forecast")
