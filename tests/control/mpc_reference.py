"""The MPC tests' reference: an independent cvxpy model of Eq. (10) and constrained instances.

Built in the tests (not the package's reference): `cvxpy_mpc`, the instances of
`constrained_instances`, `solve_both`, `rel_close` and the active-constraint checks.
"""

import warnings

import cvxpy as cp
import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

from battery_adv_env.control import MPCConstraints, MPCController
from tests.strategies import systems

# --------------------------------------------------------------------------------------
# an independent cvxpy model of Eq. (10), built in the test (not the package's reference)
# --------------------------------------------------------------------------------------


def cvxpy_mpc(system, T, x0, S, u_min=None, u_max=None, x_min=None, x_max=None, energy=None):
    n, m = system.n, system.m
    x = cp.Variable((T + 1, n))
    u = cp.Variable((T, m))
    cons = [x[0] == x0, x[1:] == x[:-1] @ system.A.T + u @ system.B.T + S @ system.C.T]
    for bound, expr, lower in ((u_min, u, True), (u_max, u, False), (x_min, x[1:], True),
                               (x_max, x[1:], False)):  # fmt: skip
        if bound is not None:
            b = np.broadcast_to(np.asarray(bound, float), expr.shape)
            fin = np.isfinite(b)
            if fin.any():
                cons.append(
                    cp.multiply(fin, expr) >= np.where(fin, b, 0)
                    if lower
                    else cp.multiply(fin, expr) <= np.where(fin, b, 0)
                )
    if energy is not None:
        cons.append(cp.sum(cp.abs(u)) <= energy)
    obj = cp.sum_squares(x @ psd_factor(system.Q)) + cp.sum_squares(u @ psd_factor(system.R))
    prob = cp.Problem(cp.Minimize(obj), cons)
    # tight: on long unstable horizons Clarabel at 1e-11 is itself only ~1e-6 accurate in u
    for tol in (1e-14, 1e-12):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
        if prob.status in (cp.OPTIMAL, cp.INFEASIBLE):
            break
    return prob, u.value, x.value


def psd_factor(mat):
    vals, vecs = np.linalg.eigh(mat)
    return vecs * np.sqrt(np.maximum(vals, 0.0))


def unconstrained(system, T, x0, S):
    lifted = system.lift(T)
    return -lifted.solve_K(lifted.k(x0, S.reshape(-1))).reshape(T, system.m)


def rel_close(a, b, tol):
    scale = max(1.0, float(np.max(np.abs(b))))
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) <= tol * scale


@st.composite
def constrained_instances(draw, max_T=30, unstable=None):
    """A random system with a box, an energy budget and/or state bounds that bind."""
    system, rng = draw(systems(unstable=unstable))
    T = draw(st.integers(3, max_T))
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    u_free = unconstrained(system, T, x0, S)
    amp = float(np.max(np.abs(u_free)))
    assume(amp > 1e-3)
    kind = draw(st.sampled_from(["box", "box+energy", "energy", "box+state", "all"]))
    kw = {}
    if "box" in kind or kind == "all":
        frac = draw(st.floats(0.3, 0.9))
        kw["u_min"], kw["u_max"] = -frac * amp, frac * amp * draw(st.floats(0.3, 1.0))
    if "energy" in kind or kind == "all":
        clipped = np.clip(u_free, kw.get("u_min", -np.inf), kw.get("u_max", np.inf))
        kw["energy_budget"] = draw(st.floats(0.3, 0.9)) * float(np.abs(clipped).sum())
    if "state" in kind or kind == "all":
        x_free = system.rollout(x0, u_free, S)
        xa = float(np.max(np.abs(x_free[1:])))
        kw["x_max"] = draw(st.floats(0.5, 0.95)) * xa
        kw["x_min"] = -2.0 * xa
    return system, T, x0, S, kw


def solve_both(system, T, x0, S, kw):
    ctrl = MPCController(system, T, constraints=MPCConstraints(**kw))
    plan = ctrl.plan(x0, S)
    prob, u_ref, _ = cvxpy_mpc(
        system, T, x0, S, kw.get("u_min"), kw.get("u_max"), kw.get("x_min"), kw.get("x_max"),
        kw.get("energy_budget"),
    )  # fmt: skip
    return plan, prob, u_ref


def some_constraint_active(plan, kw, tol=1e-7):
    u, x = plan.u, plan.x[1:]
    act = False
    scale = max(1.0, float(np.max(np.abs(u))))
    if "u_min" in kw:
        act |= bool(np.any(np.abs(u - kw["u_min"]) <= tol * scale))
        act |= bool(np.any(np.abs(u - kw["u_max"]) <= tol * scale))
    if "x_max" in kw:
        act |= bool(np.any(np.abs(x - kw["x_max"]) <= tol * max(1.0, abs(kw["x_max"]))))
    if "energy_budget" in kw:
        act |= abs(np.abs(u).sum() - kw["energy_budget"]) <= tol * max(1.0, kw["energy_budget"])
    return act
