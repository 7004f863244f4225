"""The kernels compiled with constant dimensions (n = m = 1) against the run-time ones."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController, qp


def _cold(ctrl, x0, S, general):
    return qp.solve_mpc(ctrl._fdata, ctrl._idata, np.full(1, x0), S.reshape(-1, 1).copy(),
                        general=general)  # fmt: skip


@settings(max_examples=25, deadline=None)
@given(
    T=st.integers(2, 40),
    x0=st.floats(-5.0, 5.0),
    seed=st.integers(0, 2**31 - 1),
    budget=st.one_of(st.none(), st.floats(0.5, 40.0)),
    state=st.booleans(),
)
def test_constant_and_run_time_dimensions_give_the_same_solve(T, x0, seed, budget, state):
    """The same code compiled twice: the iterates may round differently, the optimum may not."""
    rng = np.random.default_rng(seed)
    S = rng.normal(0.0, 2.0, T)
    kw = {"u_min": -1.0, "u_max": 1.5, "energy_budget": budget}
    if state:
        kw.update(x_min=-4.0, x_max=4.0)
    ctrl = MPCController(InputDrivenSystem.paper(), T, constraints=MPCConstraints(**kw))
    const = _cold(ctrl, x0, S, general=False)
    run_time = _cold(ctrl, x0, S, general=True)
    assert const[0] == run_time[0]
    if const[0] == qp.CODE_OPTIMAL:
        np.testing.assert_allclose(const[2], run_time[2], rtol=0, atol=1e-9)
        np.testing.assert_allclose(const[14], run_time[14], rtol=1e-9, atol=1e-9)


def test_a_packed_problem_with_a_row_out_of_range_is_refused_not_read():
    """The kernels check the rows' entries before reading: a bad index is a ValueError."""
    ctrl = MPCController(
        InputDrivenSystem.paper(), 4, constraints=MPCConstraints(u_min=-1.0, u_max=1.0)
    )
    idata = ctrl._idata.copy()
    nc = int(idata[4])
    idata[5 + nc] = 10**6  # the first row's entry, far past the inputs
    with pytest.raises(ValueError, match="`fdata` and `idata` do not hold one packed problem"):
        qp.solve_mpc(ctrl._fdata, idata, np.zeros(1), np.ones((4, 1)))
    idata = ctrl._idata.copy()
    idata[5] = 7  # no such row kind
    with pytest.raises(ValueError, match="do not hold one packed problem"):
        qp.solve_mpc(ctrl._fdata, idata, np.zeros(1), np.ones((4, 1)))
