"""`MPCController`'s bad input: typed errors, and degenerate boxes fixed exactly."""

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from tests.control.mpc_reference import (
    cvxpy_mpc,
    rel_close,
)

# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"u_min": "low"}, TypeError, r"`u_min` must be numeric"),
        ({"u_max": [1.0, 2.0, 3.0]}, ValueError, r"`u_max` must have shape \(1,\) or \(5, 1\)"),
        ({"u_min": np.nan}, ValueError, r"`u_min` must not contain NaN"),
        ({"u_min": np.inf}, ValueError, r"`u_min` must not contain \+inf"),
        ({"u_max": -np.inf}, ValueError, r"`u_max` must not contain -inf"),
        ({"u_min": 2.0, "u_max": 1.0}, ValueError, r"`u_min` must be <= `u_max`"),
        ({"x_min": np.ones((4, 1))}, ValueError, r"`x_min` must have shape \(1,\) or \(5, 1\)"),
        ({"x_min": 1.0, "x_max": 0.0}, ValueError, r"`x_min` must be <= `x_max`"),
        ({"x_max": -np.inf}, ValueError, r"`x_max` must not contain -inf"),
        ({"energy_budget": -1.0}, ValueError, r"`energy_budget` must be >= 0"),
        ({"energy_budget": np.inf}, ValueError, r"`energy_budget` must be finite"),
        ({"energy_budget": "a lot"}, TypeError, r"`energy_budget` must be a real number"),
        ({"energy_budget": True}, TypeError, r"`energy_budget` must be a real number"),
        ({"method": "slow"}, ValueError, r"`method` must be one of"),
        ({"method": 3}, TypeError, r"`method` must be a string"),
        ({"replan": "yes"}, TypeError, r"`replan` must be a bool"),
    ],
)
def test_bad_constructor_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        _mpc(**kwargs)


def _mpc(**kwargs):
    """The MPC of horizon 5: the bound keywords as its `MPCConstraints`, the rest as they are."""
    keys = ("u_min", "u_max", "x_min", "x_max", "energy_budget")
    box = MPCConstraints(**{k: kwargs.pop(k) for k in list(kwargs) if k in keys})
    return MPCController(InputDrivenSystem.paper(), 5, constraints=box, **kwargs)


def test_bad_system_and_horizon():
    with pytest.raises(TypeError, match=r"`system` must be an InputDrivenSystem"):
        MPCController("paper", 5)
    with pytest.raises(ValueError, match=r"`horizon` must be >= 1"):
        MPCController(InputDrivenSystem.paper(), 0)


@pytest.mark.parametrize("method", ["fast", "reference"])
@pytest.mark.parametrize(
    ("x0", "forecast", "match"),
    [
        (np.nan, np.ones(5), r"`x0` must be finite"),
        ([1.0, 2.0], np.ones(5), r"`x0` must have shape \(1,\)"),
        (1.0, np.ones(4), r"`forecast` must have 5 time steps"),
        (1.0, np.array([1, 2, np.inf, 4, 5.0]), r"`forecast` must be finite"),
        (1.0, np.ones((5, 2)), r"`forecast` must have shape \(T, 1\)"),
    ],
)
def test_bad_plan_inputs(method, x0, forecast, match):
    ctrl = MPCController(
        InputDrivenSystem.paper(), 5, constraints=MPCConstraints(u_min=-1.0), method=method
    )
    with pytest.raises(ValueError, match=match):
        ctrl.plan(x0, forecast)
    with pytest.raises(ValueError, match=match):
        ctrl.jacobian(x0, forecast)


@pytest.mark.parametrize("energy", [None, 2.0])
def test_degenerate_box_entries_are_fixed_exactly(energy):
    system = InputDrivenSystem(0.9 * np.eye(2), np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2))
    T = 8
    u_min = np.array([[0.1, -1.0]] * 4 + [[-1.0, -1.0]] * 4)
    u_max = np.array([[0.1, 1.0]] * 4 + [[1.0, 1.0]] * 4)
    S = np.ones((T, 1))
    plan = MPCController(
        system, T, constraints=MPCConstraints(u_min=u_min, u_max=u_max, energy_budget=energy)
    ).plan([0.5, 0.5], S)
    assert plan.status == "optimal"
    assert plan.info["solver"] == "riccati-ipm"
    np.testing.assert_array_equal(plan.u[:4, 0], 0.1)
    _, u_ref, _ = cvxpy_mpc(system, T, [0.5, 0.5], S, u_min, u_max, energy=energy)
    assert rel_close(plan.u, u_ref, 1e-6)
