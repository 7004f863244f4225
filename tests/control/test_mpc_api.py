"""`MPCController`'s API details: the reference method, time-varying bounds, `act`."""

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from tests.control.mpc_reference import (
    rel_close,
)

# --------------------------------------------------------------------------------------
# API details
# --------------------------------------------------------------------------------------


def test_reference_method_agrees_and_shapes():
    system = InputDrivenSystem(
        np.diag([0.9, 1.05]), np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2)
    )
    T = 15
    S = np.random.default_rng(1).normal(size=(T, 1))
    kw = {"u_min": -0.3, "u_max": [0.4, 0.2], "x_max": 1.0, "energy_budget": 3.0}
    fast = MPCController(system, T, constraints=MPCConstraints(**kw)).plan([0.2, -0.1], S)
    ref = MPCController(system, T, method="reference", constraints=MPCConstraints(**kw)).plan(
        [0.2, -0.1], S
    )
    assert fast.status == ref.status == "optimal"
    assert fast.u.shape == (T, 2)
    assert fast.x.shape == (T + 1, 2)
    assert rel_close(fast.u, ref.u, 1e-6)
    assert fast.objective == pytest.approx(ref.objective, rel=1e-7)
    for key in ("u_lower", "u_upper", "energy_subgradient"):
        assert fast.info["multipliers"][key].shape == (T, 2)
    for key in ("x_lower", "x_upper", "costate"):
        assert fast.info["multipliers"][key].shape == (T, 2)
    for key in ("iterations", "kkt_residual", "violation", "solver"):
        assert key in fast.info


def test_time_varying_bounds_and_inputs_unchanged():
    system, T = InputDrivenSystem.paper(), 20
    u_max = np.linspace(1.0, 3.0, T).reshape(T, 1)
    S = np.linspace(0.0, 4.0, T)
    S_copy, u_max_copy = S.copy(), u_max.copy()
    lifted = system.lift(T)
    K_copy = lifted.K.copy()
    ctrl = MPCController(
        system, T, constraints=MPCConstraints(u_max=u_max, u_min=-np.inf, energy_budget=40.0)
    )
    plan = ctrl.plan(np.array([0.5]), S)
    ctrl.jacobian(np.array([0.5]), S)
    np.testing.assert_array_equal(S, S_copy)
    np.testing.assert_array_equal(u_max, u_max_copy)
    np.testing.assert_array_equal(lifted.K, K_copy)
    assert not lifted.K.flags.writeable
    assert np.all(plan.u <= u_max + 1e-12)
    assert np.any(np.abs(plan.u - u_max) < 1e-12)


def test_act_receding_horizon_uses_first_planned_action():
    system, T = InputDrivenSystem.paper(), 10
    ctrl = MPCController(system, T, constraints=MPCConstraints(u_min=0.0, u_max=2.0))
    window = np.linspace(1.0, 3.0, 15).reshape(-1, 1)
    obs = {"state": np.array([0.3]), "forecast": window, "time": 0}
    action = ctrl.act(obs)
    np.testing.assert_allclose(action, ctrl.plan(0.3, window[:T]).u[0])
