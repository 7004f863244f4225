import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks.targets import (
    controller_bounds,
    evaluate_target,
    forecast_gradient,
    make_target,
)
from battery_adv_env.control import LQRController
from tests.strategies import systems


class BoundedLQR(LQRController):
    """An LQR that reports state bounds (it does not enforce them)."""

    def __init__(self, system, horizon, x_min, x_max):
        super().__init__(system, horizon)
        self.x_min, self.x_max = x_min, x_max


def fd_grad(f, z, h=1e-6):
    g = np.zeros_like(z)
    for idx in np.ndindex(z.shape):
        e = np.zeros_like(z)
        e[idx] = h
        g[idx] = (f(z + e) - f(z - e)) / (2 * h)
    return g


def test_values_against_direct_evaluation():
    system = InputDrivenSystem(np.eye(2), np.eye(2), np.ones((2, 1)), np.eye(2), 2 * np.eye(2))
    u = np.array([[1.0, -4.0], [3.0, 0.5]])
    x = np.array([[0.0, 1.0], [2.0, -1.0], [0.5, 3.0]])
    ctrl = BoundedLQR(system, 2, x_min=[-0.5, -0.5], x_max=[1.0, 2.0])
    assert make_target("max_u", system=system).value(u, x) == 3.0
    assert make_target("min_u", system=system).value(u, x) == 4.0
    assert make_target("l1_u", system=system).value(u, x) == 8.5
    assert make_target("cost", system=system).value(u, x) == pytest.approx(
        system.cost(u, np.zeros((2, 1)), x[0]) * 0 + (x**2).sum() + 2 * (u**2).sum()
    )
    # x_1 = (2, -1): 1.0 above, 0.5 below; x_2 = (0.5, 3): 1.0 above; x_0 is not scored
    assert make_target("state_violation", system=system, controller=ctrl).value(u, x) == 2.5


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["max_u", "min_u", "l1_u", "cost"]))
def test_gradients_match_finite_differences(seed, name):
    rng = np.random.default_rng(seed)
    system = InputDrivenSystem(
        rng.normal(size=(2, 2)) * 0.5,
        rng.normal(size=(2, 2)),
        rng.normal(size=(2, 1)),
        np.eye(2),
        np.eye(2),
    )
    u = rng.normal(size=(5, 2))
    x = rng.normal(size=(6, 2))
    target = make_target(name, system=system)
    gu, gx = target.grad(u, x)
    np.testing.assert_allclose(gu, fd_grad(lambda v: target.value(v, x), u), atol=1e-6)
    np.testing.assert_allclose(gx, fd_grad(lambda v: target.value(u, v), x), atol=1e-6)


@pytest.mark.parametrize("name", ["max_u", "min_u", "l1_u"])
def test_smooth_surrogates_gradients(name):
    rng = np.random.default_rng(1)
    system = InputDrivenSystem.paper()
    u = rng.normal(size=(6, 1))
    tau = 0.3
    surrogate = {
        "max_u": lambda v: tau * np.log(np.exp(v / tau).sum()),
        "min_u": lambda v: tau * np.log(np.exp(-v / tau).sum()),
        "l1_u": lambda v: np.sqrt(v**2 + tau**2).sum(),
    }[name]
    gu, _ = make_target(name, system=system, smooth=tau).grad(u, np.zeros((7, 1)))
    np.testing.assert_allclose(gu, fd_grad(surrogate, u), atol=1e-7)


def test_state_violation_smooth_gradient():
    system = InputDrivenSystem.paper()
    ctrl = BoundedLQR(system, 3, x_min=-1.0, x_max=1.0)
    tau = 0.2
    x = np.array([[0.0], [1.3], [-1.5], [0.2]])

    def surrogate(v):
        z_up, z_down = v[1:] - 1.0, -1.0 - v[1:]
        pos = lambda z: 0.5 * (z + np.sqrt(z**2 + tau**2))  # noqa: E731
        return float(pos(z_up).sum() + pos(z_down).sum())

    _, gx = make_target("state_violation", system=system, controller=ctrl, smooth=tau).grad(
        np.zeros((3, 1)), x
    )
    np.testing.assert_allclose(gx, fd_grad(surrogate, x), atol=1e-7)


@settings(max_examples=25, deadline=None)
@given(
    systems(max_dim=2),
    st.integers(2, 6),
    st.sampled_from(["cost", "state_violation", "max_u", "l1_u"]),
)
def test_forecast_gradient_matches_finite_differences_through_the_lqr(sys_rng, T, name):
    system, rng = sys_rng
    ctrl = BoundedLQR(system, T, x_min=-0.3, x_max=0.3)
    target = make_target(name, system=system, controller=ctrl)
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    S_hat = S + 0.3 * rng.normal(size=S.shape)
    h, plan, x = evaluate_target(target, ctrl, x0, S, S_hat)
    assert h == pytest.approx(target.value(plan.u, system.rollout(x0, plan.u, S)))
    grad, _ = forecast_gradient(target, system, ctrl.jacobian(x0, S_hat), plan.u, x)
    fd = fd_grad(lambda z: evaluate_target(target, ctrl, x0, S, z)[0], S_hat, h=1e-7)
    scale = max(1.0, np.abs(fd).max())
    np.testing.assert_allclose(grad, fd, atol=1e-5 * scale)


def test_controller_bounds_broadcast():
    ctrl = BoundedLQR(InputDrivenSystem.paper(), 3, x_min=None, x_max=2.0)
    b = controller_bounds(ctrl, 3, 1, 1)
    assert b["x_max"].shape == (3, 1)
    assert np.all(b["x_max"] == 2.0)
    assert np.all(np.isneginf(b["x_min"]))
    assert np.all(np.isposinf(b["u_max"]))
    assert b["energy_budget"] is None


def test_bad_targets():
    system = InputDrivenSystem.paper()
    with pytest.raises(ValueError, match="`target` must be one of"):
        make_target("max_x", system=system)
    with pytest.raises(TypeError, match="`target` must be a name"):
        make_target(3, system=system)
    with pytest.raises(TypeError, match="`target` pair must be two callables"):
        make_target((max, 1), system=system)
    with pytest.raises(ValueError, match="'state_violation' needs a controller with state bounds"):
        make_target("state_violation", system=system, controller=LQRController(system, 3))
