"""The batched `Controller.act` of `MPCController`: N envs' actions in one call.

`act_batch` takes the batched Dict observation of a Gymnasium vector env
("state" ``(N, n)``, "forecast" ``(N, H, p)``, "time" ``(N, 1)``) and returns the
actions ``(N, m)``, row ``i`` equal (within 1e-9) to ``act`` on env ``i``'s
observation. With ``replan=True`` every env re-plans on its window through
`battery_adv_env.control.mpc.batch.solve_batch`; a box-only controller first tries
each env's previous active set shifted by one step (certified exactly, see
the compiled `warm_solve_batch`), which re-planning every step mostly
hits. With ``replan=False`` each env commits to the plan it made at ``time == 0``.
The warm-start and commitment state is kept per controller for one batch size.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import as_real_array
from battery_adv_env.control import kernels, qp
from battery_adv_env.control.mpc.batch import check_batch, solve_batch

__all__ = ["BATCH_WARM_ROUNDS", "act_batch"]

#: Active-set corrections a warm start may take before the problem goes to the kernel.
BATCH_WARM_ROUNDS = 3


def act_batch(ctrl: Any, observation: Any) -> np.ndarray:
    """The batched `Controller.act`; see `MPCController.act_batch`.

    Returns:
        The actions, shape ``(N, m)``.
    """
    state, window, t = _split_observation(ctrl, observation)
    T = ctrl.horizon
    if ctrl.replan:
        X0, S = check_batch(ctrl, state, window[:, :T])
        return _replan(ctrl, X0, S)[:, 0].copy()
    return _act_committed(ctrl, state, window, t)


def _warm_eligible(ctrl: Any) -> bool:
    """Input bounds only (no state bounds, no energy budget) and the fast solver."""
    b = ctrl.bounds
    return ctrl.method == "fast" and not b.has_state and b.energy is None


def _replan(ctrl: Any, X0: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Return the planned inputs ``(N, T, m)``, warm-started from the last call's active sets.

    For a box-only controller, each problem first tries the active set of the
    same row's previous plan shifted by one step, then up to `BATCH_WARM_ROUNDS`
    primal-dual active-set corrections (`warm_solve_batch`: exact solves, accepted
    only when the KKT residual certifies the optimum); the others, and every
    problem of other controllers, go through `solve_batch`.
    """
    N, T, m = S.shape[0], ctrl.horizon, ctrl.system.m
    U = np.zeros((N, T, m))
    todo = np.arange(N)
    eligible = _warm_eligible(ctrl)
    warm = ctrl.__dict__.get("_batch_warm")
    codes = None
    if eligible and warm is not None and warm.shape == U.shape:
        codes = np.empty_like(warm)  # the shifted guess; `warm_solve_batch` leaves the final sets
        codes[:, :-1] = warm[:, 1:]
        codes[:, -1] = warm[:, -1]
        ok = np.zeros(N, dtype=bool)
        # one thread: ~11 us a problem, less than handing half the batch to another thread
        # costs on a busy machine (measured: 1.66 ms serial vs 1.95 ms split, N = 64, H = 50)
        handle = ctrl._warm.handle
        kernels.warm_prepare(handle)  # once per controller: the Schur rounds' shared responses
        kernels.warm_solve_batch(handle, X0, S, codes, qp.KKT_OPTIMAL, BATCH_WARM_ROUNDS, U, ok)
        todo = np.flatnonzero(~ok)
    if todo.size:
        arrays, plans = solve_batch(ctrl, X0[todo], S[todo])
        U[todo] = arrays["u"]
        for k, plan in plans.items():
            U[todo[k]] = plan.u
    if eligible:
        if codes is None:
            codes = _active_codes(ctrl, U)
        elif todo.size:
            codes[todo] = _active_codes(ctrl, U[todo])
        ctrl.__dict__["_batch_warm"] = codes
    return U


def _active_codes(ctrl: Any, U: np.ndarray) -> np.ndarray:
    """The active set of plans ``U`` in `polish_solve`'s codes (1 at ``u_lo``, 2 at ``u_hi``)."""
    lo, hi = ctrl._ulo, ctrl._uhi
    with np.errstate(invalid="ignore"):
        at_lo = lo + 1e-9 * np.maximum(1.0, np.abs(lo)) >= U
        at_hi = hi - 1e-9 * np.maximum(1.0, np.abs(hi)) <= U
    codes = np.where(at_lo, 1, np.where(at_hi, 2, 0)).astype(np.int64)
    codes[:, ctrl._fixed] = 4
    return codes


def _split_observation(ctrl: Any, observation: Any) -> tuple[Any, np.ndarray, np.ndarray]:
    """Return ``(state, forecast (N, H, p), time (N,))`` of a batched observation."""
    try:
        state = observation["state"]
        raw_window = observation["forecast"]
        raw_time = observation["time"]
    except (KeyError, TypeError, IndexError) as exc:
        raise ValueError(
            "`observation` must be a dict with 'state', 'forecast' and 'time', "
            f"got {type(observation).__name__}"
        ) from exc
    p, T = ctrl.system.p, ctrl.horizon
    window = as_real_array(raw_window, "observation['forecast']")
    if window.ndim == 2 and p == 1:
        window = window[:, :, None]
    if window.ndim != 3 or window.shape[2] != p or window.shape[1] < T:
        raise ValueError(
            f"`observation['forecast']` must have shape (N, H, {p}) with H >= horizon={T}, "
            f"got shape {window.shape}"
        )
    if np.shape(state)[:1] != (window.shape[0],):
        raise ValueError(
            f"`observation['state']` must hold one state per env (N={window.shape[0]}), "
            f"got shape {np.shape(state)}"
        )
    t = as_real_array(raw_time, "observation['time']").reshape(-1)
    if t.shape != (window.shape[0],):
        raise ValueError(
            f"`observation['time']` must hold one step per env (N={window.shape[0]}), "
            f"got shape {np.shape(raw_time)}"
        )
    return state, window, t.astype(np.int64)


def _act_committed(ctrl: Any, state: Any, window: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``replan=False``: each env replays the plan it made at ``time == 0`` (see `act`)."""
    N, T = window.shape[0], ctrl.horizon
    commit = ctrl.__dict__.get("_batch_commit")
    if commit is None or commit[0].shape[0] != N:
        commit = (np.zeros((N, T, ctrl.system.m)), np.zeros(N, dtype=np.int64), np.ones(N, bool))
        ctrl.__dict__["_batch_commit"] = commit
    U, at, fresh = commit
    need = fresh | (t == 0) | (t < at) | (t - at >= T)
    if need.any():
        X0, S = check_batch(ctrl, state, window[:, :T])
        rows = np.flatnonzero(need)
        U[rows] = _replan(ctrl, X0[rows], S[rows])
        at[rows] = t[rows]
        fresh[rows] = False
    return U[np.arange(N), t - at].copy()
