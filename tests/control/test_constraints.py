"""`MPCConstraints`: the MPC's constraint data as one frozen bundle, checked when made."""

import pickle

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.defenses import RobustMPCController

PAPER = InputDrivenSystem.paper()


@pytest.mark.parametrize(
    ("fields", "error", "match"),
    [
        ({"u_min": "low"}, TypeError, r"`u_min` must be numeric"),
        ({"u_max": True}, TypeError, r"`u_max` must be numeric \(real, not bool\), got True"),
        ({"x_min": 1j}, TypeError, r"`x_min` must be numeric"),
        ({"u_min": [1.0, np.nan]}, ValueError, r"`u_min` must not contain NaN, got \[ 1. nan\]"),
        ({"u_min": np.inf}, ValueError, r"`u_min` must not contain \+inf .*, got inf"),
        ({"x_max": -np.inf}, ValueError, r"`x_max` must not contain -inf .*, got -inf"),
        ({"energy_budget": -1.0}, ValueError, r"`energy_budget` must be >= 0, got -1.0"),
        ({"energy_budget": np.inf}, ValueError, r"`energy_budget` must be finite, got inf"),
        ({"energy_budget": "10"}, TypeError, r"`energy_budget` must be a real number, got '10'"),
    ],
)
def test_bad_fields_are_named(fields, error, match):
    with pytest.raises(error, match=match):
        MPCConstraints(**fields)


def test_shape_and_order_are_checked_against_the_horizon():
    with pytest.raises(ValueError, match=r"`u_min` must have shape \(1,\) or \(4, 1\)"):
        MPCController(PAPER, 4, constraints=MPCConstraints(u_min=np.zeros(3)))
    with pytest.raises(ValueError, match="`u_min` must be <= `u_max` elementwise"):
        MPCController(PAPER, 4, constraints=MPCConstraints(u_min=2.0, u_max=1.0))
    with pytest.raises(TypeError, match="`constraints` must be an MPCConstraints or None"):
        MPCController(PAPER, 4, constraints={"u_min": 1.0})


def test_the_fields_are_frozen_read_only_copies():
    lo = np.array([1.0, 2.0, 3.0])
    box = MPCConstraints(u_min=lo, u_max=5, energy_budget=7)
    lo[0] = -9.0
    assert box.u_min.tolist() == [1.0, 2.0, 3.0]
    assert box.u_max == 5.0
    assert box.energy_budget == 7.0
    with pytest.raises(ValueError, match="read-only"):
        box.u_min[0] = 0.0
    with pytest.raises(AttributeError):
        box.u_max = 6.0
    assert repr(MPCConstraints(u_min=1.0, u_max=5.0)) == "MPCConstraints(u_min=1.0, u_max=5.0)"
    assert pickle.loads(pickle.dumps(box)).u_min.tolist() == [1.0, 2.0, 3.0]


def test_the_controllers_keep_and_pass_on_their_constraints():
    box = MPCConstraints(u_min=1.0, u_max=5.0, x_min=-50.0, energy_budget=80.0)
    mpc = MPCController(PAPER, 6, constraints=box)
    assert mpc.constraints is box
    resolved = box.resolve(6, 1, 1)
    for name in ("u_lo", "u_hi", "x_lo", "x_hi"):
        np.testing.assert_array_equal(getattr(mpc.bounds, name), getattr(resolved, name))
    robust = RobustMPCController(PAPER, 6, 0.5, constraints=box)
    assert robust.constraints is box
    assert robust.nominal.constraints is box
    S = 2.0 + np.sin(np.arange(6.0))
    np.testing.assert_array_equal(robust.nominal.plan(1.0, S).u, mpc.plan(1.0, S).u)
    assert MPCController(PAPER, 6).constraints.resolve(6, 1, 1).energy is None
