"""The entry points compiled with constant dimensions (`qp.dims`) against the run-time ones."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController, qp
from battery_adv_env.control.sensitivity.implicit import active_set_jacobian, active_set_jacobian_1
from battery_adv_env.control.sensitivity.plan_active_set import identify_active_set


def test_kernels_for_picks_the_constant_dimension_entry_points_only_for_n_m_1():
    assert qp.kernels_for(1, 1) == (qp.solve_mpc_1, qp.warm_solve_1, qp.record_active_set_1)
    for n, m in ((2, 1), (1, 2), (4, 4)):
        assert qp.kernels_for(n, m) == (qp.solve_mpc, qp.warm_solve, qp.record_active_set)


def _cold_args(ctrl, x0, S):
    return (
        ctrl._A, ctrl._B, ctrl._C, ctrl._Q2, ctrl._R2, ctrl._ulo, ctrl._uhi, ctrl._xlo,
        ctrl._xhi, ctrl._E, np.full(1, x0), S.reshape(-1, 1).copy(), ctrl._kind, ctrl._idx,
        ctrl._sgn, ctrl._h, ctrl._esg, ctrl._fixed, ctrl._ufixv, 1e-10, 60, True, ctrl._trace,
        ctrl._opts, 1, 1,
    )  # fmt: skip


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
    const = qp.solve_mpc_1(*_cold_args(ctrl, x0, S))
    run_time = qp.solve_mpc(*_cold_args(ctrl, x0, S))
    assert const[0] == run_time[0]
    if const[0] == qp.CODE_OPTIMAL:
        np.testing.assert_allclose(const[2], run_time[2], rtol=0, atol=1e-9)
        np.testing.assert_allclose(const[14], run_time[14], rtol=1e-9, atol=1e-9)
        plan = ctrl.plan(x0, S)
        active = identify_active_set(plan, ctrl.bounds, ctrl.system)
        args = (ctrl._A, ctrl._B, ctrl._C, ctrl._Q2, ctrl._R2, active.ucode, active.gsign,
                active.energy_row, active.row_idx)  # fmt: skip
        ok1, j1 = active_set_jacobian_1(*args)
        ok, j = active_set_jacobian(*args)
        assert ok1 == ok
        np.testing.assert_allclose(j1, j, rtol=0, atol=1e-9 * max(1.0, float(np.abs(j).max())))
